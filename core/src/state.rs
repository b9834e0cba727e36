//! The DQN's 11-variable state, normalised (docs/design.md §6.3).
//!
//! | index | variable                                   | normalised by   |
//! |-------|--------------------------------------------|-----------------|
//! | 0     | measured linear speed `v`                   | `v_max_mps`     |
//! | 1–3   | zone minima right, centre, left ([`zones`](crate::zones)) | `range_max_m` (clamped to ≤ 1) |
//! | 4, 5  | pose 1 x, y (arena frame)                  | `arena_side_m`  |
//! | 6     | pose 1 θ, wrapped to (−π, π]               | π               |
//! | 7, 8  | pose 2 x, y                                | `arena_side_m`  |
//! | 9     | pose 2 θ, wrapped to (−π, π]               | π               |
//! | 10    | Euclidean distance pose 1 – pose 2          | `range_max_m`   |
//!
//! Pose 1 / pose 2 follow [`PoseOrder`]: by default myself, then the other robot. With more than
//! two robots "the other" is the nearest one to me ([`nearest_other`]; equal distances → lowest
//! list index), since the state has room for one and the nearest is the one that can collide.
//! The speed is not clamped (a measured speed may slightly exceed `v_max` or be negative).

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::pose::{wrap_angle_rad, Pose2};
use crate::zones::zone_minima_with;

/// Number of variables of the state.
pub const STATE_LEN: usize = 11;

/// The state vector fed to the DQN.
pub type State = [f32; STATE_LEN];

/// Which poses fill the state's pose 1 and pose 2.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseOrder {
    /// Pose 1 = myself (as identified), pose 2 = the nearest other robot.
    #[default]
    SelfFirst,
    /// The first two poses of the list as received, whoever they are (the paper claims this
    /// works too; with more than two robots neither need be me).
    Received,
}

impl PoseOrder {
    /// Every pose order.
    pub const ALL: [PoseOrder; 2] = [PoseOrder::SelfFirst, PoseOrder::Received];

    /// The configuration spelling: `"self_first"` or `"received"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            PoseOrder::SelfFirst => "self_first",
            PoseOrder::Received => "received",
        }
    }
}

impl fmt::Display for PoseOrder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no [`PoseOrder`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("unknown pose order {0:?} (expected \"self_first\" or \"received\")")]
pub struct ParsePoseOrderError(pub String);

impl FromStr for PoseOrder {
    type Err = ParsePoseOrderError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PoseOrder::ALL
            .into_iter()
            .find(|o| o.as_str() == s)
            .ok_or_else(|| ParsePoseOrderError(s.to_owned()))
    }
}

/// Normalisation constants and pose order of the state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StateConfig {
    /// Speed normaliser (the paper's constant forward speed).
    pub v_max_mps: f64,
    /// Lidar maximum range: normaliser of the zone minima and the inter-robot distance.
    pub range_max_m: f64,
    /// Arena side: normaliser of x and y.
    pub arena_side_m: f64,
    /// Half-angle of the frontal zone split into three.
    pub zone_half_angle_deg: f64,
    /// Which poses are pose 1 and pose 2.
    pub order: PoseOrder,
}

impl Default for StateConfig {
    fn default() -> Self {
        Self {
            v_max_mps: 0.25,
            range_max_m: 3.5,
            arena_side_m: 2.5,
            zone_half_angle_deg: 70.0,
            order: PoseOrder::SelfFirst,
        }
    }
}

/// Why a state could not be built.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum StateError {
    /// The state needs two poses (a lone robot has no "other").
    #[error("the state needs at least two poses, got {got}")]
    TooFewPoses {
        /// Number of poses received.
        got: usize,
    },
    /// `self_index` does not index the pose list.
    #[error("self index {index} out of range for {len} poses")]
    SelfIndexOutOfRange {
        /// The index given.
        index: usize,
        /// Length of the pose list.
        len: usize,
    },
}

/// Index of the robot nearest to `poses[self_index]` (ties → lowest index), `None` if alone or if
/// `self_index` is out of range.
pub fn nearest_other(poses: &[Pose2], self_index: usize) -> Option<usize> {
    let me = poses.get(self_index)?;
    poses
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != self_index)
        .min_by(|a, b| me.distance_m(a.1).total_cmp(&me.distance_m(b.1)))
        .map(|(i, _)| i)
}

/// The two poses that fill the state under `order`: (pose 1, pose 2).
pub fn state_poses(
    order: PoseOrder,
    poses: &[Pose2],
    self_index: usize,
) -> Result<(Pose2, Pose2), StateError> {
    if poses.len() < 2 {
        return Err(StateError::TooFewPoses { got: poses.len() });
    }
    if self_index >= poses.len() {
        return Err(StateError::SelfIndexOutOfRange {
            index: self_index,
            len: poses.len(),
        });
    }
    Ok(match order {
        PoseOrder::Received => (poses[0], poses[1]),
        PoseOrder::SelfFirst => {
            let other = nearest_other(poses, self_index).unwrap_or(self_index);
            (poses[self_index], poses[other])
        }
    })
}

/// Builds the normalised state from the measured linear speed, the lidar scan, the pose list as
/// received and my index in it (from [`SelfIdentifier`](crate::SelfIdentifier); unused but
/// checked under [`PoseOrder::Received`]).
pub fn build_state(
    config: &StateConfig,
    linear_mps: f64,
    scan: &[f32],
    poses: &[Pose2],
    self_index: usize,
) -> Result<State, StateError> {
    let (p1, p2) = state_poses(config.order, poses, self_index)?;
    let zones = zone_minima_with(scan, config.zone_half_angle_deg);
    let zone = |i: usize| (zones[i].min(config.range_max_m) / config.range_max_m) as f32;
    let x = |v: f64| (v / config.arena_side_m) as f32;
    let theta = |h: f64| (wrap_angle_rad(h) / PI) as f32;
    Ok([
        (linear_mps / config.v_max_mps) as f32,
        zone(0),
        zone(1),
        zone(2),
        x(p1.x_m),
        x(p1.y_m),
        theta(p1.heading_rad),
        x(p2.x_m),
        x(p2.y_m),
        theta(p2.heading_rad),
        (p1.distance_m(&p2) / config.range_max_m) as f32,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crafted_scan() -> Vec<f32> {
        let mut scan = vec![3.5f32; 360];
        scan[300] = 1.75; // right
        scan[0] = 0.7; // centre
        scan[60] = 0.35; // left
        scan[180] = 0.12; // behind: ignored
        scan
    }

    #[test]
    fn hand_computed_state() {
        let poses = [
            Pose2::new(2.0, 0.5, -3.0 * PI / 2.0), // other: θ wraps to +π/2
            Pose2::new(0.5, 0.5, 0.25 * PI),       // me
        ];
        let s = build_state(&StateConfig::default(), 0.125, &crafted_scan(), &poses, 1).unwrap();
        let expected = [0.5, 0.5, 0.2, 0.1, 0.2, 0.2, 0.25, 0.8, 0.2, 0.5, 1.5 / 3.5];
        for (i, (got, want)) in s.iter().zip(expected).enumerate() {
            assert!(
                (got - want as f32).abs() < 1e-6,
                "index {i}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn theta_pi_stays_positive() {
        let poses = [Pose2::new(1.0, 1.0, -PI), Pose2::new(2.0, 1.0, PI)];
        let s = build_state(&StateConfig::default(), 0.0, &[], &poses, 0).unwrap();
        assert_eq!(s[6], 1.0);
        assert_eq!(s[9], 1.0);
        // No ray: zones read "nothing in range" = 1.
        assert_eq!(&s[1..4], &[1.0, 1.0, 1.0]);
    }

    #[test]
    fn received_order_and_nearest_other() {
        let poses = [
            Pose2::new(2.0, 2.0, 0.0),
            Pose2::new(0.5, 0.5, 0.0),
            Pose2::new(1.0, 0.5, 0.0), // nearest to index 1
        ];
        assert_eq!(nearest_other(&poses, 1), Some(2));
        assert_eq!(nearest_other(&poses, 0), Some(2));
        assert_eq!(nearest_other(&poses[..1], 0), None);
        let (a, b) = state_poses(PoseOrder::SelfFirst, &poses, 1).unwrap();
        assert_eq!((a, b), (poses[1], poses[2]));
        let (a, b) = state_poses(PoseOrder::Received, &poses, 1).unwrap();
        assert_eq!((a, b), (poses[0], poses[1]));
        let config = StateConfig {
            order: PoseOrder::Received,
            ..StateConfig::default()
        };
        let s = build_state(&config, 0.25, &[], &poses, 2).unwrap();
        assert_eq!(s[4], 0.8);
        assert_eq!(s[7], 0.2);
    }

    #[test]
    fn errors() {
        let one = [Pose2::default()];
        let c = StateConfig::default();
        assert_eq!(
            build_state(&c, 0.0, &[], &one, 0),
            Err(StateError::TooFewPoses { got: 1 })
        );
        let two = [Pose2::default(); 2];
        assert_eq!(
            build_state(&c, 0.0, &[], &two, 2),
            Err(StateError::SelfIndexOutOfRange { index: 2, len: 2 })
        );
    }

    #[test]
    fn pose_order_strings() {
        for o in [PoseOrder::SelfFirst, PoseOrder::Received] {
            assert_eq!(o.as_str().parse::<PoseOrder>(), Ok(o));
            assert_eq!(serde_json::to_string(&o).unwrap(), format!("\"{o}\""));
        }
        assert!("selffirst".parse::<PoseOrder>().is_err());
    }
}
