//! The paper's immediate reward R, from the frontal lidar minimum.

use serde::{Deserialize, Serialize};

use crate::zones::frontal_min_with;

/// Thresholds and values of the reward (the paper's by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RewardConfig {
    /// Below this frontal minimum the robot "detects an obstacle" (also the reflex threshold).
    pub collision_threshold_m: f64,
    /// Below this the obstacle is "close".
    pub near_threshold_m: f64,
    /// Reward when `frontal_min < collision_threshold_m`.
    pub collision_reward: f64,
    /// Reward when `collision_threshold_m ≤ frontal_min < near_threshold_m`.
    pub near_reward: f64,
    /// Reward otherwise.
    pub clear_reward: f64,
    /// Half-angle of the frontal zone whose minimum is used.
    pub zone_half_angle_deg: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            collision_threshold_m: 0.225,
            near_threshold_m: 0.45,
            collision_reward: -1.0,
            near_reward: -0.2,
            clear_reward: 1.0,
            zone_half_angle_deg: 70.0,
        }
    }
}

impl RewardConfig {
    /// R for a frontal minimum: −1 if `< 0.225 m`, −0.2 if `< 0.45 m`, +1 otherwise (strict
    /// comparisons: exactly 0.225 m is "close", exactly 0.45 m is clear). A NaN distance reads as
    /// clear.
    pub fn reward(&self, frontal_min_m: f64) -> f64 {
        if frontal_min_m < self.collision_threshold_m {
            self.collision_reward
        } else if frontal_min_m < self.near_threshold_m {
            self.near_reward
        } else {
            self.clear_reward
        }
    }

    /// R_t for the action A_t, from the scan of the observation that **follows** A_t (R_t is the
    /// consequence of A_t, docs/design.md §6.4): at tick t+1 an agent computes the reward of the
    /// transition (s_t, a_t, R_t, s_{t+1}) from the scan it has just received. NaN rays are
    /// ignored; a scan with no frontal ray reads as clear.
    pub fn reward_for_scan(&self, next_scan: &[f32]) -> f64 {
        self.reward(frontal_min_with(next_scan, self.zone_half_angle_deg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds() {
        let c = RewardConfig::default();
        for (d, r) in [
            (0.0, -1.0),
            (0.12, -1.0),
            (0.224_999, -1.0),
            (0.225, -0.2),
            (0.3, -0.2),
            (0.449_999, -0.2),
            (0.45, 1.0),
            (3.5, 1.0),
            (f64::INFINITY, 1.0),
            (f64::NAN, 1.0),
        ] {
            assert_eq!(c.reward(d), r, "distance {d}");
        }
    }

    #[test]
    fn from_scan() {
        let c = RewardConfig::default();
        let mut scan = vec![3.5f32; 360];
        assert_eq!(c.reward_for_scan(&scan), 1.0);
        scan[180] = 0.12; // behind: no effect
        assert_eq!(c.reward_for_scan(&scan), 1.0);
        scan[300] = 0.4; // −60°
        assert_eq!(c.reward_for_scan(&scan), -0.2);
        scan[70] = 0.2; // +70°, the zone's edge
        assert_eq!(c.reward_for_scan(&scan), -1.0);
    }
}
