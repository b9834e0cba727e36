//! The scan a robot would see from a hypothesised pose: rays against the four walls of the
//! square and the circles of the other robots.
//!
//! Used by the self-identification bootstrap. It mirrors the server's analytic lidar (sensor at
//! the robot's centre, nearest hit of walls and other robots' circles, clamped to the range
//! limits) but knows nothing of the server: walls, radius and limits come from the caller.

use crate::pose::Pose2;

/// The world as a lidar sees it, for the purpose of predicting scans.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanModel {
    /// Side of the `[0, side]²` arena.
    pub arena_side_m: f64,
    /// Radius of every robot's circle.
    pub robot_radius_m: f64,
    /// Shortest reported range (closer hits read this).
    pub range_min_m: f64,
    /// Longest reported range (farther hits read this).
    pub range_max_m: f64,
}

impl Default for ScanModel {
    /// The paper's arena (2.5 m) and TurtleBot3 Burgers (radius 0.105 m, LDS 0.12–3.5 m).
    fn default() -> Self {
        Self {
            arena_side_m: 2.5,
            robot_radius_m: 0.105,
            range_min_m: 0.12,
            range_max_m: 3.5,
        }
    }
}

impl ScanModel {
    /// Unclamped distance along the unit vector `dir` from `origin` to the nearest wall or circle
    /// centred on one of `obstacles`.
    pub fn ray_distance_m(&self, origin: [f64; 2], dir: [f64; 2], obstacles: &[Pose2]) -> f64 {
        let side = self.arena_side_m;
        let axis = |p: f64, d: f64| {
            if d > 0.0 {
                (side - p) / d
            } else if d < 0.0 {
                -p / d
            } else {
                f64::INFINITY
            }
        };
        let mut best = axis(origin[0], dir[0])
            .min(axis(origin[1], dir[1]))
            .max(0.0);
        let r2 = self.robot_radius_m * self.robot_radius_m;
        for obstacle in obstacles {
            let ox = obstacle.x_m - origin[0];
            let oy = obstacle.y_m - origin[1];
            let c = ox * ox + oy * oy - r2;
            let t = if c <= 0.0 {
                0.0 // inside the other circle (overlap)
            } else {
                let b = ox * dir[0] + oy * dir[1];
                let disc = b * b - c;
                if b <= 0.0 || disc < 0.0 {
                    continue;
                }
                b - disc.sqrt()
            };
            best = best.min(t);
        }
        best
    }

    /// Writes into `out` the `n_rays` clamped ranges seen from `pose` (ray `i` at
    /// `i · 360° / n_rays` counter-clockwise from the heading), `obstacles` being the other
    /// robots (not the sensor's own).
    pub fn expected_scan_into(
        &self,
        pose: Pose2,
        obstacles: &[Pose2],
        n_rays: usize,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        let step = std::f64::consts::TAU / n_rays as f64;
        for i in 0..n_rays {
            let (sin, cos) = (pose.heading_rad + i as f64 * step).sin_cos();
            let d = self.ray_distance_m([pose.x_m, pose.y_m], [cos, sin], obstacles);
            out.push(d.clamp(self.range_min_m, self.range_max_m));
        }
    }

    /// The `n_rays` clamped ranges seen from `pose`; see [`ScanModel::expected_scan_into`].
    pub fn expected_scan(&self, pose: Pose2, obstacles: &[Pose2], n_rays: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(n_rays);
        self.expected_scan_into(pose, obstacles, n_rays, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_of_arena() {
        let model = ScanModel::default();
        let scan = model.expected_scan(Pose2::new(1.25, 1.25, 0.0), &[], 360);
        for i in [0, 90, 180, 270] {
            assert!((scan[i] - 1.25).abs() < 1e-12, "ray {i}: {}", scan[i]);
        }
        // 45°: the corner, √2 · 1.25.
        assert!((scan[45] - 1.25 * 2f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn other_robot_and_clamps() {
        let model = ScanModel::default();
        // Facing +y from (1, 1); another robot 0.5 m ahead.
        let pose = Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        let other = Pose2::new(1.0, 1.5, 0.0);
        let scan = model.expected_scan(pose, &[other], 360);
        assert!((scan[0] - (0.5 - 0.105)).abs() < 1e-12);
        assert!((scan[180] - 1.0).abs() < 1e-12);
        // Against a wall closer than range_min.
        let near = model.expected_scan(Pose2::new(0.05, 1.0, std::f64::consts::PI), &[], 4);
        assert_eq!(near[0], 0.12);
    }
}
