//! The arena on the ROS 2 graph (`--ros2`): what rmw_zenoh, the Zenoh middleware of ROS 2
//! (Jazzy ≥ 0.2.4, Kilted, Rolling), expects of a node, so that `ros2 topic echo`, RViz and a
//! user's own nodes see a running arena and can drive a robot, with no bridge between.
//!
//! | module | concern |
//! |---|---|
//! | [`rihs`] | RIHS01 type hashes, computed from the schema texts `arena-protocol` ships |
//! | [`names`] | data key expressions, liveliness tokens, QoS strings, the attachment of every put |
//! | [`node`] | [`Ros2Node`]: `/arena` declared on the server's session, its publishers and `cmd_vel` subscriptions |
//!
//! The messages are those of `run.mcap` (`arena-bag`), encoded by `arena-protocol`; this crate
//! only knows how rmw_zenoh names and frames them. The tick loop (`arena-server`) decides what
//! is published when.

#![warn(missing_docs)]

pub mod names;
pub mod node;
pub mod rihs;

pub use node::{CommandType, Ros2Config, Ros2Event, Ros2Node, Ros2Topic};
