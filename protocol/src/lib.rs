//! Arena wire protocol.
//!
//! This crate is the only place that knows the byte layout of what travels between the Arena
//! server and its agents (docs/design.md §4):
//!
//! * [`msg`]: the ROS 2 Jazzy message types we use (`TwistStamped`, `PoseArray`, `LaserScan`,
//!   `Odometry`; `TFMessage` and `Clock` for the recording) and our one custom type,
//!   [`msg::Observation`] (`arena_msgs/msg/Observation`, whose `.msg` definition is
//!   [`OBSERVATION_MSG`]);
//! * [`cdr`]: their CDR encoding (little-endian, XCDR1 alignment) and a decoder that never
//!   panics and validates what it reads ([`cdr::DecodeError`]);
//! * [`schema`]: the `ros2msg` definitions of the types recorded in `run.mcap` (with their
//!   dependencies, as rosbag2 writes them);
//! * [`keys`]: every Zenoh key expression of the protocol;
//! * [`telemetry`]: the agents' JSON telemetry;
//! * [`truth`]: the server's JSON ground truth, for viewers and recorders.
//!
//! It does no I/O and knows nothing of Zenoh itself.
//!
//! ```
//! use arena_protocol::msg::{Header, Time, TwistStamped};
//! use arena_protocol::{keys, CdrMessage, DEFAULT_PREFIX};
//!
//! let mut cmd = TwistStamped {
//!     header: Header::new(Time::from_secs_f64(0.5), "robot_3"),
//!     ..Default::default()
//! };
//! cmd.twist.linear.x = 0.2;
//! let key = keys::cmd_vel(DEFAULT_PREFIX, 3); // "arena/robot_3/cmd_vel"
//! let bytes = cmd.encode();
//! assert_eq!(keys::robot_of(DEFAULT_PREFIX, &key), Some(3));
//! assert_eq!(TwistStamped::decode(&bytes), Ok(cmd));
//! ```
#![warn(missing_docs)]

pub mod cdr;
pub mod control;
pub mod keys;
pub mod msg;
pub mod schema;
pub mod telemetry;
pub mod truth;

pub use cdr::{CdrMessage, DecodeError};
pub use keys::{ControlOp, KeyError, DEFAULT_PREFIX};

/// Version of the Arena protocol (message layouts, keys, control-plane JSON).
///
/// Reported by the server on `<prefix>/control/info`; bump it on any incompatible change
/// (2: `Observation` gained `episode` and `truncated`, and `control/reset` works).
pub const PROTOCOL_VERSION: u32 = 2;

/// The ROS 2 `.msg` definition of `arena_msgs/msg/Observation`, exactly as shipped in
/// `protocol/msg/Observation.msg` (register it with a ROS 2 type store, e.g. `rosbags`, to
/// decode our observations with standard tooling).
pub const OBSERVATION_MSG: &str = include_str!("../msg/Observation.msg");
