//! The Arena server: the tick loop ([`net`]) that serves the simulated world (`arena-sim`) over
//! Zenoh, its configuration ([`config`], [`overrides`]), its records on disk ([`records`],
//! [`metrics`]; the ROS 2 bag through `arena-bag`) and the secure profile ([`secure`],
//! [`certs`]).
//!
//! **Rule:** it serves one run and records it; it never starts agents, never reads another
//! run's records and knows nothing of studies or the viewer (`arena-runner` and `arena-view`
//! are built on it and on what it publishes, never the other way round).

#![warn(missing_docs)]

pub use arena_sim as sim;

pub mod build;
pub mod certs;
pub mod config;
pub mod metrics;
pub mod net;
pub mod overrides;
pub mod records;
pub mod secure;
