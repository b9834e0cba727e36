//! `arena-sim`: the deterministic world of the Arena simulator (docs/design.md §5).
//!
//! A walled square, N differential-drive robots as rapier2d dynamic bodies driven by the
//! unicycle model, a simulated 360-ray lidar, the robots' firmware reflex (stop 5 s, turn until
//! clear), wheel odometry, an anonymous shuffled pose list, and ground-truth events.
//!
//! *Architecture invariant:* this crate knows nothing of Zenoh, I/O, threads, the wall clock or
//! unseeded randomness. Every random draw comes from one `ChaCha8Rng` owned by the [`World`];
//! the same config and commands give a bit-identical run ([`World::state_fingerprint`]).
//!
//! Frames and units: the arena frame has its origin at a wall corner, x right, y up, headings CCW
//! from +x in radians; each robot's odometry is in its own frame anchored at its spawn pose.
//! Names carry their units (`_m`, `_secs`, `_mps`, `_radps`).
#![warn(missing_docs)]

mod config;
mod distance;
mod error;
mod events;
mod lidar;
mod odometry;
mod physics;
mod pose;
mod reflex;
mod spawn;
mod velocity;
mod world;

#[cfg(test)]
mod tests;

pub use config::{SimConfig, MAX_ROBOT_COUNT};
pub use error::SimError;
pub use events::{Body, Contact, ReflexTrigger, StepEvents};
pub use odometry::Odometry;
pub use physics::SubstepCounts;
pub use pose::Pose2;
pub use reflex::ReflexState;
pub use velocity::{Command, Twist2};
pub use world::{RobotTruth, World};
