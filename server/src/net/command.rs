//! Validation of the commands agents send: nothing from the network is trusted.

use arena_protocol::cdr::{CdrMessage, DecodeError};
use arena_protocol::msg::{Time, TwistStamped};
use arena_sim::{Command, SimConfig};

/// Why a command was not applied.
#[derive(Debug, thiserror::Error)]
pub enum Reject {
    /// The bytes are not a `TwistStamped`.
    #[error("undecodable: {0}")]
    Undecodable(DecodeError),
    /// A NaN or infinite value.
    #[error("non-finite value: {0}")]
    NonFinite(DecodeError),
    /// Beyond the robot's limits.
    #[error("out of range: linear {linear_mps} m/s, angular {angular_radps} rad/s")]
    OutOfRange {
        /// Commanded linear speed.
        linear_mps: f64,
        /// Commanded angular speed.
        angular_radps: f64,
    },
    /// Stamped for another tick than the one being decided.
    #[error("stamp {got:?} does not answer the current tick (stamp {expected:?})")]
    WrongStamp {
        /// The stamp received.
        got: Time,
        /// The current tick's stamp.
        expected: Time,
    },
}

/// Decodes and checks one command against the current tick's `stamp` and the robot's limits.
pub fn check_command(payload: &[u8], stamp: Time, sim: &SimConfig) -> Result<Command, Reject> {
    let msg = TwistStamped::decode(payload).map_err(|e| match e {
        DecodeError::NonFinite { .. } => Reject::NonFinite(e),
        other => Reject::Undecodable(other),
    })?;
    let linear_mps = msg.twist.linear.x;
    let angular_radps = msg.twist.angular.z;
    let command = Command {
        linear_mps,
        angular_radps,
    };
    if !arena_step::within_limits(&command, sim) {
        return Err(Reject::OutOfRange {
            linear_mps,
            angular_radps,
        });
    }
    if msg.header.stamp != stamp {
        return Err(Reject::WrongStamp {
            got: msg.header.stamp,
            expected: stamp,
        });
    }
    Ok(command)
}
