//! Planar poses in a named frame.

use nalgebra::{Isometry2, Vector2};

/// A planar pose: position and heading (CCW from +x, radians, wrapped to (−π, π]).
///
/// In the arena frame the origin is a corner of the square, x right, y up. Converts to and from
/// nalgebra's [`Isometry2<f64>`] (`world_from_robot`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose2 {
    /// Position along x.
    pub x_m: f64,
    /// Position along y.
    pub y_m: f64,
    /// Heading, counter-clockwise from +x.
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
}

impl From<Pose2> for Isometry2<f64> {
    fn from(pose: Pose2) -> Self {
        Isometry2::new(Vector2::new(pose.x_m, pose.y_m), pose.heading_rad)
    }
}

impl From<Isometry2<f64>> for Pose2 {
    fn from(iso: Isometry2<f64>) -> Self {
        Pose2::new(
            iso.translation.vector.x,
            iso.translation.vector.y,
            iso.rotation.angle(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isometry_round_trip() {
        let pose = Pose2::new(1.0, -2.0, 0.75);
        let iso: Isometry2<f64> = pose.into();
        let back = Pose2::from(iso);
        assert!((back.x_m - 1.0).abs() < 1e-12);
        assert!((back.y_m + 2.0).abs() < 1e-12);
        assert!((back.heading_rad - 0.75).abs() < 1e-12);
        let p = iso * nalgebra::Point2::new(1.0, 0.0);
        assert!((p.x - (1.0 + 0.75f64.cos())).abs() < 1e-12);
    }
}
