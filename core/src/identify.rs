//! Self-identification: which pose of the server's anonymous, shuffled list is mine.
//!
//! # Method
//! **Tracking** (every call but the first): the agent predicts its own arena pose by composing
//! its last identified arena pose with the odometry increment since then,
//! `arena_from_now = arena_from_last ∘ (odom_from_last⁻¹ ∘ odom_from_now)`, and takes the list
//! pose nearest in position. When the two nearest candidates are within `tie_epsilon_m` of each
//! other, the one whose heading is closer to the predicted heading wins. The list pose (not the
//! prediction) becomes the new anchor, so odometry drift never accumulates beyond one tick.
//!
//! **Bootstrap** (first call, after [`SelfIdentifier::reset`], when the nearest candidate is
//! farther than `lost_threshold_m` from the prediction, e.g. after a respawn, or while the last
//! bootstrap was ambiguous): the paper does not say how a robot first finds itself, so we choose
//! the lidar. For each candidate `i`, the scan expected from pose `i` against the four known
//! walls **and the circles of the other listed robots** is computed ([`ScanModel`]); the score is
//! the mean over rays of `min(|measured − expected|, bootstrap_error_cap_m)` (both ranges clamped
//! to the lidar's limits; NaN rays skipped). The lowest score wins. Modelling the other robots
//! removes the occlusion problem (a robot in front of me shortens my rays, and every other
//! hypothesis predicts it elsewhere); the cap bounds what a few odd rays (noise, a pose list
//! slightly older than the scan) can cost. A median would be more robust still but too lenient:
//! two robots facing opposite ways on a line parallel to a wall see that pair of walls at the
//! same distances on about half of their rays, which a median ignores. A configuration
//! symmetric under the square's rotations is truly ambiguous from one scan: its margin is then
//! ≈ 0, and while a bootstrap's margin is below `bootstrap_min_margin_m` the next call
//! bootstraps again instead of tracking, until motion breaks the symmetry.
//!
//! # Accuracy
//! The agent cannot know whether it was right; whoever learns the truth later (the recorder, a
//! test) reports it with [`SelfIdentifier::record_truth`], and [`IdentifyStats::accuracy`] is the
//! metric.

use nalgebra::Isometry2;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::expected_scan::ScanModel;
use crate::pose::Pose2;

/// Tuning of [`SelfIdentifier`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IdentifyConfig {
    /// Side of the `[0, side]²` arena (its walls are what the bootstrap matches against).
    pub arena_side_m: f64,
    /// Radius of every robot (the bootstrap models the other robots as circles).
    pub robot_radius_m: f64,
    /// Lidar minimum range.
    pub range_min_m: f64,
    /// Lidar maximum range.
    pub range_max_m: f64,
    /// Tracking gives up and bootstraps when the nearest candidate is farther than this from the
    /// prediction (default 0.25 m: a whole tick of travel at full speed).
    pub lost_threshold_m: f64,
    /// Two candidates whose distances to the prediction differ by less than this are a tie,
    /// broken by heading.
    pub tie_epsilon_m: f64,
    /// Per-ray error cap of the bootstrap score (m).
    pub bootstrap_error_cap_m: f64,
    /// A bootstrap whose score gap (second best − best, metres of mean capped error) is below
    /// this is ambiguous: the next call bootstraps again.
    pub bootstrap_min_margin_m: f64,
}

impl Default for IdentifyConfig {
    fn default() -> Self {
        Self {
            arena_side_m: 2.5,
            robot_radius_m: 0.105,
            range_min_m: 0.12,
            range_max_m: 3.5,
            lost_threshold_m: 0.25,
            tie_epsilon_m: 0.02,
            bootstrap_error_cap_m: 0.5,
            bootstrap_min_margin_m: 0.02,
        }
    }
}

/// How an identification was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Nearest list pose to the odometry prediction.
    Tracking,
    /// Best lidar match against the known walls and the other robots.
    Bootstrap,
}

/// The result of one [`SelfIdentifier::identify`].
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    /// Index of my pose in the received list.
    pub self_index: usize,
    /// My arena pose (the list's, not the prediction).
    pub self_pose: Pose2,
    /// The other poses, in received order.
    pub others: Vec<Pose2>,
    /// Confidence: Tracking — second-nearest minus nearest distance to the prediction (m);
    /// Bootstrap — second-best minus best scan score (m of mean capped error). `f64::INFINITY` with a
    /// single candidate.
    pub margin_m: f64,
    /// How it was made.
    pub method: Method,
}

/// Counters of a [`SelfIdentifier`]: the accuracy metric.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IdentifyStats {
    /// Successful identifications.
    pub calls: u64,
    /// Of which made by bootstrap.
    pub bootstraps: u64,
    /// Of which checked against the truth.
    pub checked: u64,
    /// Of which correct.
    pub correct: u64,
}

impl IdentifyStats {
    /// `correct / checked`, or `None` before anything was checked.
    pub fn accuracy(&self) -> Option<f64> {
        (self.checked > 0).then(|| self.correct as f64 / self.checked as f64)
    }
}

/// Why an identification failed (the identifier's state is then unchanged).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum IdentifyError {
    /// The server sent no pose.
    #[error("the pose list is empty")]
    EmptyPoseList,
    /// A listed pose has a NaN or infinite component.
    #[error("pose {index} of the list is not finite: {pose:?}")]
    NonFinitePose {
        /// Its index in the list.
        index: usize,
        /// The pose.
        pose: Pose2,
    },
    /// The odometry pose has a NaN or infinite component.
    #[error("the odometry pose is not finite: {0:?}")]
    NonFiniteOdometry(Pose2),
    /// A bootstrap needs a scan with at least one finite ray.
    #[error("bootstrap needs a scan with at least one finite ray (got {rays} rays)")]
    UnusableScan {
        /// Number of rays received.
        rays: usize,
    },
}

/// The last identified pose, anchor of the next prediction.
#[derive(Clone, Copy, Debug)]
struct Anchor {
    arena_from_robot: Isometry2<f64>,
    odom_from_robot: Isometry2<f64>,
}

/// Finds the agent's own pose in the anonymous list, tick after tick. See the module docs.
#[derive(Clone, Debug)]
pub struct SelfIdentifier {
    config: IdentifyConfig,
    model: ScanModel,
    anchor: Option<Anchor>,
    ambiguous: bool,
    stats: IdentifyStats,
    // Scratch memory of the bootstrap.
    expected: Vec<f64>,
    obstacles: Vec<Pose2>,
}

impl SelfIdentifier {
    /// A fresh identifier; its first call bootstraps.
    pub fn new(config: IdentifyConfig) -> Self {
        Self {
            model: ScanModel {
                arena_side_m: config.arena_side_m,
                robot_radius_m: config.robot_radius_m,
                range_min_m: config.range_min_m,
                range_max_m: config.range_max_m,
            },
            config,
            anchor: None,
            ambiguous: false,
            stats: IdentifyStats::default(),
            expected: Vec::new(),
            obstacles: Vec::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &IdentifyConfig {
        &self.config
    }

    /// The counters (calls, bootstraps, checked, correct).
    pub fn stats(&self) -> IdentifyStats {
        self.stats
    }

    /// Forgets the anchor: the next call bootstraps (e.g. after a respawn whose odometry restarts).
    pub fn reset(&mut self) {
        self.anchor = None;
        self.ambiguous = false;
    }

    /// Reports whether an earlier identification was right, feeding [`IdentifyStats::accuracy`].
    pub fn record_truth(&mut self, was_correct: bool) {
        self.stats.checked += 1;
        if was_correct {
            self.stats.correct += 1;
        }
    }

    /// The arena pose predicted from the last anchor and `odom`, or `None` before the first
    /// identification.
    pub fn predict(&self, odom: Pose2) -> Option<Pose2> {
        self.anchor.map(|anchor| {
            let delta = anchor.odom_from_robot.inverse() * odom.to_isometry();
            Pose2::from_isometry(&(anchor.arena_from_robot * delta))
        })
    }

    /// Identifies my pose in `poses` given my odometry pose `odom` (odom frame) and my current
    /// lidar `scan` (used only by a bootstrap).
    pub fn identify(
        &mut self,
        odom: Pose2,
        scan: &[f32],
        poses: &[Pose2],
    ) -> Result<Identification, IdentifyError> {
        if poses.is_empty() {
            return Err(IdentifyError::EmptyPoseList);
        }
        if let Some((index, pose)) = poses.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(IdentifyError::NonFinitePose { index, pose: *pose });
        }
        if !odom.is_finite() {
            return Err(IdentifyError::NonFiniteOdometry(odom));
        }
        let tracked = if self.ambiguous {
            None
        } else {
            self.predict(odom)
                .map(|predicted| self.track(predicted, poses))
                .filter(|t| t.1 <= self.config.lost_threshold_m)
        };
        let (self_index, margin_m, method) = match tracked {
            Some((index, _, margin)) => (index, margin, Method::Tracking),
            None => {
                let (index, margin) = self.bootstrap(scan, poses)?;
                (index, margin, Method::Bootstrap)
            }
        };
        self.ambiguous =
            method == Method::Bootstrap && margin_m < self.config.bootstrap_min_margin_m;
        let self_pose = poses[self_index];
        self.anchor = Some(Anchor {
            arena_from_robot: self_pose.to_isometry(),
            odom_from_robot: odom.to_isometry(),
        });
        self.stats.calls += 1;
        if method == Method::Bootstrap {
            self.stats.bootstraps += 1;
        }
        let others = poses
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != self_index)
            .map(|(_, p)| *p)
            .collect();
        Ok(Identification {
            self_index,
            self_pose,
            others,
            margin_m,
            method,
        })
    }

    /// Nearest candidate to `predicted`: (index, its distance, margin to the runner-up).
    fn track(&self, predicted: Pose2, poses: &[Pose2]) -> (usize, f64, f64) {
        let distance = |i: usize| poses[i].distance_m(&predicted);
        let mut order: Vec<usize> = (0..poses.len()).collect();
        order.sort_by(|&a, &b| distance(a).total_cmp(&distance(b)));
        let nearest = distance(order[0]);
        let margin = order
            .get(1)
            .map_or(f64::INFINITY, |&i| distance(i) - nearest);
        // Among the near-tied candidates, the heading decides; position only if headings tie too.
        let chosen = order
            .iter()
            .copied()
            .take_while(|&i| distance(i) - nearest < self.config.tie_epsilon_m)
            .min_by(|&a, &b| {
                let ha = poses[a].heading_gap_rad(&predicted);
                let hb = poses[b].heading_gap_rad(&predicted);
                ha.total_cmp(&hb).then(distance(a).total_cmp(&distance(b)))
            })
            .unwrap_or(order[0]);
        (chosen, distance(chosen), margin)
    }

    /// Best scan match: (index, score margin to the runner-up).
    fn bootstrap(&mut self, scan: &[f32], poses: &[Pose2]) -> Result<(usize, f64), IdentifyError> {
        if !scan.iter().any(|r| r.is_finite()) {
            return Err(IdentifyError::UnusableScan { rays: scan.len() });
        }
        if poses.len() == 1 {
            return Ok((0, f64::INFINITY));
        }
        let (lo, hi) = (self.config.range_min_m, self.config.range_max_m);
        let mut best = (0, f64::INFINITY);
        let mut second = f64::INFINITY;
        for (candidate, pose) in poses.iter().enumerate() {
            self.obstacles.clear();
            self.obstacles.extend(
                poses
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != candidate)
                    .map(|(_, p)| *p),
            );
            self.model
                .expected_scan_into(*pose, &self.obstacles, scan.len(), &mut self.expected);
            let cap = self.config.bootstrap_error_cap_m;
            let (sum, count) = scan
                .iter()
                .zip(&self.expected)
                .filter(|(m, _)| m.is_finite())
                .fold((0.0, 0usize), |(sum, count), (&m, &e)| {
                    (
                        sum + (f64::from(m).clamp(lo, hi) - e).abs().min(cap),
                        count + 1,
                    )
                });
            let score = sum / count as f64;
            if score < best.1 {
                second = best.1;
                best = (candidate, score);
            } else if score < second {
                second = score;
            }
        }
        Ok((best.0, second - best.1))
    }
}

#[cfg(test)]
mod tests;
