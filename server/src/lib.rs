//! The Arena server: the simulated world ([`sim`], re-exported from `arena-sim`) served over Zenoh
//! ([`net`]), its records on disk ([`records`], and the ROS 2 bag [`mod@mcap`]), the
//! one-command experiment runner ([`run`]) and the browser viewer ([`view`]).

#![warn(missing_docs)]

pub use arena_sim as sim;

pub mod certs;
pub mod config;
pub mod mcap;
pub mod metrics;
pub mod net;
pub mod observe;
pub mod overrides;
pub mod records;
pub mod report;
pub mod run;
pub mod secure;
pub mod study;
pub mod view;
