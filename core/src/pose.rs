//! Planar poses and angle wrapping.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry2, Vector2};
use serde::{Deserialize, Serialize};

/// A planar pose: position and heading (counter-clockwise from +x, radians).
///
/// Used in two frames: the arena frame (origin at a corner of the `[0, side]²` square, x right,
/// y up) for the server's pose list, and a robot's odom frame (origin = its spawn pose) for its
/// odometry. Converts to and from nalgebra's [`Isometry2<f64>`] (`frame_from_robot`).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// Position along x.
    pub x_m: f64,
    /// Position along y.
    pub y_m: f64,
    /// Heading, counter-clockwise from +x (not necessarily wrapped).
    pub heading_rad: f64,
}

impl Pose2 {
    /// A pose from its parts (the heading is stored as given).
    pub const fn new(x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        Self {
            x_m,
            y_m,
            heading_rad,
        }
    }

    /// Euclidean distance between the positions of two poses.
    pub fn distance_m(&self, other: &Pose2) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }

    /// Absolute heading difference, wrapped to `[0, π]`.
    pub fn heading_gap_rad(&self, other: &Pose2) -> f64 {
        wrap_angle_rad(self.heading_rad - other.heading_rad).abs()
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite() && self.heading_rad.is_finite()
    }

    /// As an isometry `frame_from_robot`.
    pub fn to_isometry(&self) -> Isometry2<f64> {
        Isometry2::new(Vector2::new(self.x_m, self.y_m), self.heading_rad)
    }

    /// From an isometry `frame_from_robot` (heading in `(−π, π]`).
    pub fn from_isometry(iso: &Isometry2<f64>) -> Self {
        Self::new(
            iso.translation.vector.x,
            iso.translation.vector.y,
            wrap_angle_rad(iso.rotation.angle()),
        )
    }
}

impl From<Pose2> for Isometry2<f64> {
    fn from(pose: Pose2) -> Self {
        pose.to_isometry()
    }
}

impl From<Isometry2<f64>> for Pose2 {
    fn from(iso: Isometry2<f64>) -> Self {
        Pose2::from_isometry(&iso)
    }
}

/// Wraps an angle to `(−π, π]` (π maps to π, −π maps to π). Non-finite input is returned as is.
pub fn wrap_angle_rad(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let mut a = angle_rad.rem_euclid(TAU); // [0, 2π)
    if a > PI {
        a -= TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_bounds() {
        assert_eq!(wrap_angle_rad(PI), PI);
        assert_eq!(wrap_angle_rad(-PI), PI);
        assert_eq!(wrap_angle_rad(0.0), 0.0);
        assert!((wrap_angle_rad(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(-0.5 - TAU) + 0.5).abs() < 1e-12);
        assert!((wrap_angle_rad(PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        for k in -20..20 {
            let a = wrap_angle_rad(0.37 * k as f64);
            assert!(a > -PI && a <= PI);
        }
    }

    #[test]
    fn isometry_round_trip() {
        let pose = Pose2::new(1.0, -2.0, 0.75);
        let back = Pose2::from(Isometry2::from(pose));
        assert!(back.distance_m(&pose) < 1e-12);
        assert!(back.heading_gap_rad(&pose) < 1e-12);
    }

    #[test]
    fn heading_gap_wraps() {
        let a = Pose2::new(0.0, 0.0, PI - 0.05);
        let b = Pose2::new(0.0, 0.0, -PI + 0.05);
        assert!((a.heading_gap_rad(&b) - 0.1).abs() < 1e-12);
    }
}
