//! Validation of the commands agents send: nothing from the network is trusted.

use arena_protocol::cdr::{CdrMessage, DecodeError};
use arena_protocol::msg::{Time, Twist, TwistStamped};
use arena_ros2::CommandType;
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

/// Decodes and checks one command from the ROS 2 graph (`/robot_<k>/cmd_vel`, a `Twist` or a
/// `TwistStamped` as `ty` says) against the robot's limits. It answers the current tick by
/// arriving while it is current: a `Twist` has no stamp, and a `TwistStamped`'s is the
/// sender's clock, not checked.
pub fn check_ros2_command(
    payload: &[u8],
    ty: CommandType,
    sim: &SimConfig,
) -> Result<Command, Reject> {
    let reject = |e| match e {
        DecodeError::NonFinite { .. } => Reject::NonFinite(e),
        other => Reject::Undecodable(other),
    };
    let twist = match ty {
        CommandType::Twist => Twist::decode(payload).map_err(reject)?,
        CommandType::TwistStamped => TwistStamped::decode(payload).map_err(reject)?.twist,
    };
    let linear_mps = twist.linear.x;
    let angular_radps = twist.angular.z;
    if linear_mps.abs() > sim.max_linear_mps || angular_radps.abs() > sim.max_angular_radps {
        return Err(Reject::OutOfRange {
            linear_mps,
            angular_radps,
        });
    }
    Ok(Command {
        linear_mps,
        angular_radps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_protocol::msg::Header;

    #[test]
    fn ros2_commands_are_checked_like_arena_ones_but_for_the_stamp() {
        let sim = SimConfig::default();
        let ok = check_ros2_command(&Twist::planar(0.1, -0.2).encode(), CommandType::Twist, &sim)
            .unwrap();
        assert_eq!((ok.linear_mps, ok.angular_radps), (0.1, -0.2));
        let stamped = TwistStamped {
            header: Header::new(Time::new(99, 0), "anything"),
            twist: Twist::planar(0.05, 0.0),
        };
        let ok = check_ros2_command(&stamped.encode(), CommandType::TwistStamped, &sim).unwrap();
        assert_eq!(ok.linear_mps, 0.05);
        let mut nan = Twist::planar(0.0, 0.0).encode();
        nan[4..12].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(matches!(
            check_ros2_command(&nan, CommandType::Twist, &sim),
            Err(Reject::NonFinite(_))
        ));
        assert!(matches!(
            check_ros2_command(&[0, 1, 0, 0, 1], CommandType::Twist, &sim),
            Err(Reject::Undecodable(_))
        ));
        assert!(matches!(
            check_ros2_command(
                &Twist::planar(0.0, 0.0).encode(),
                CommandType::TwistStamped,
                &sim
            ),
            Err(Reject::Undecodable(_))
        ));
        let fast = Twist::planar(10.0 * sim.max_linear_mps, 0.0).encode();
        assert!(matches!(
            check_ros2_command(&fast, CommandType::Twist, &sim),
            Err(Reject::OutOfRange { .. })
        ));
    }
}
