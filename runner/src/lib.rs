//! Arena's experiment runner: [`run`] (`arena run`: the server of `arena-server` in this
//! process and one agent process per robot) and [`study`] (`arena study`, `arena paper`: a
//! graph of runs and LSTM trainings per seed, resumable, then the report of `arena-report`).
//!
//! It drives the server and the agents as a user would, through their public interfaces; it
//! never reaches into the tick loop, and nothing in the server depends on it.

#![warn(missing_docs)]

pub mod log;
pub mod run;
pub mod study;
