//! The Rust robot agent: policies that turn an observation into a velocity command
//! ([`policy`]) and the Zenoh client loop that connects one of them to robot k of an arena
//! ([`link`], feature `link`).
//!
//! An agent only ever sees what its own robot senses (its `Observation`): the pose list in it is
//! anonymous, and agents never talk to each other.

#![warn(missing_docs)]

pub use arena_core as core;
#[cfg(feature = "nn")]
pub use arena_nn as nn;

pub mod agent_record;
#[cfg(feature = "nn")]
pub mod learner;
#[cfg(feature = "link")]
pub mod link;
#[cfg(feature = "cli")]
pub mod options;
pub mod policy;
#[cfg(feature = "nn")]
pub mod train;
pub mod twin;
