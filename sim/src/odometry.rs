//! Wheel odometry in each robot's own odom frame.
//!
//! The odom frame is the robot's spawn pose (x ahead, y left). Every substep the measured body
//! twist — forward speed along the heading the wheels drove, and yaw rate, both read from the
//! body's velocity after the physics step — is integrated with the same explicit scheme rapier
//! integrates the body with (translate along the current heading, then rotate). In free motion the
//! odometry therefore equals `spawn⁻¹ · pose` up to f32 rounding; a sideways push from a contact
//! is not seen, as wheel encoders would not see it.

use std::f64::consts::{PI, TAU};

use crate::pose::Pose2;
use crate::velocity::Twist2;

/// Odometry of one robot: pose in its odom frame and the last measured twist.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Odometry {
    /// Pose relative to the spawn pose (heading wrapped to (−π, π]).
    pub pose: Pose2,
    /// Measured body twist over the last substep.
    pub twist: Twist2,
}

impl Odometry {
    /// Integrates `twist` over `dt_secs`.
    pub(crate) fn integrate(&mut self, twist: Twist2, dt_secs: f64) {
        let (sin, cos) = self.pose.heading_rad.sin_cos();
        self.pose.x_m += twist.linear_mps * cos * dt_secs;
        self.pose.y_m += twist.linear_mps * sin * dt_secs;
        let mut heading = self.pose.heading_rad + twist.angular_radps * dt_secs;
        if heading > PI {
            heading -= TAU;
        } else if heading <= -PI {
            heading += TAU;
        }
        self.pose.heading_rad = heading;
        self.twist = twist;
    }
}
