//! Velocity commands and measured velocities of a differential-drive robot.

/// A velocity command from an agent (ROS `cmd_vel`: linear.x, angular.z).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Command {
    /// Forward speed (negative drives backwards).
    pub linear_mps: f64,
    /// Yaw rate, counter-clockwise positive.
    pub angular_radps: f64,
}

impl Command {
    /// A command from its parts.
    pub const fn new(linear_mps: f64, angular_radps: f64) -> Self {
        Self {
            linear_mps,
            angular_radps,
        }
    }

    /// Both values finite.
    pub fn is_finite(&self) -> bool {
        self.linear_mps.is_finite() && self.angular_radps.is_finite()
    }

    /// Each axis clamped to ±its limit.
    pub(crate) fn clamped(self, max_linear_mps: f64, max_angular_radps: f64) -> Self {
        Self {
            linear_mps: self.linear_mps.clamp(-max_linear_mps, max_linear_mps),
            angular_radps: self
                .angular_radps
                .clamp(-max_angular_radps, max_angular_radps),
        }
    }
}

/// A measured body twist in the robot's own frame: forward speed and yaw rate.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Twist2 {
    /// Speed along the robot's heading.
    pub linear_mps: f64,
    /// Yaw rate, counter-clockwise positive.
    pub angular_radps: f64,
}

impl From<Command> for Twist2 {
    fn from(command: Command) -> Self {
        Self {
            linear_mps: command.linear_mps,
            angular_radps: command.angular_radps,
        }
    }
}
