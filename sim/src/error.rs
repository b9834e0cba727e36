//! The one error type of the simulator.

use crate::velocity::Command;

/// Everything that can go wrong when building or stepping a [`World`](crate::World).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of its allowed range.
    #[error("invalid simulation config: `{field}` {reason}")]
    InvalidConfig {
        /// Name of the offending [`SimConfig`](crate::SimConfig) field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// Rejection sampling could not place every robot without overlap.
    #[error(
        "cannot spawn robot {robot} of {robot_count}: no free pose found in {attempts} attempts \
         (arena too small for the robot count and spawn clearance)"
    )]
    SpawnFailed {
        /// Index of the robot that could not be placed.
        robot: usize,
        /// How many robots were requested.
        robot_count: usize,
        /// Attempts made for that robot.
        attempts: usize,
    },
    /// `step` got a number of commands different from the number of robots.
    #[error("expected one command per robot ({expected}), got {got}")]
    CommandCount {
        /// Number of robots.
        expected: usize,
        /// Number of commands given.
        got: usize,
    },
    /// A command holds a NaN or an infinite value.
    #[error("command for robot {robot} is not finite: {command:?}")]
    NonFiniteCommand {
        /// Index of the robot.
        robot: usize,
        /// The rejected command.
        command: Command,
    },
}
