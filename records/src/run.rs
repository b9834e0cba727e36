//! `summary.json`: a run's status, totals, counters and metrics.

use serde::{Deserialize, Serialize};

use crate::json::JsonRecord;

/// Where a run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Still going (or killed: the last flush said so).
    Running,
    /// Every requested tick was simulated and recorded.
    Completed,
    /// Stopped on request (`control/stop`, Ctrl-C).
    Stopped,
    /// Ended by an error (`error` says which).
    Failed,
}

impl RunStatus {
    /// The name written in records and in `arena/status`.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Running => "running",
            RunStatus::Completed => "completed",
            RunStatus::Stopped => "stopped",
            RunStatus::Failed => "failed",
        }
    }

    /// Whether the run is over.
    pub fn is_final(self) -> bool {
        self != RunStatus::Running
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSummary {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Where the run stands.
    pub status: RunStatus,
    /// Why the run failed, if it did.
    pub error: Option<String>,
    /// Ticks simulated and recorded.
    pub ticks_completed: u64,
    /// Ticks asked for.
    pub ticks_requested: u64,
    /// Wall time since the first tick was published.
    pub wall_secs: f64,
    /// `ticks_completed / wall_secs`.
    pub ticks_per_sec: f64,
    /// Wall time until the first tick completed (agents attaching, start-up).
    pub startup_secs: f64,
    /// Ticks per second after the first tick: the steady-state speed of the loop.
    pub steady_ticks_per_sec: f64,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// The world's seed.
    pub seed: u64,
    /// Number of robots.
    pub robot_count: usize,
    /// Ground-truth event totals.
    pub events: EventTotals,
    /// Per-robot counters, indexed by robot.
    pub robots: Vec<RobotCounters>,
    /// Sum of every robot's rejected commands.
    pub rejected_total: u64,
    /// Messages on command keys of robots that do not exist.
    pub rejected_unknown_robot: u64,
    /// Telemetry messages refused (undecodable, non-finite, or for another tick than current).
    pub telemetry_rejected: u64,
    /// Real-time ticks that could not keep to their deadline (always 0 in lockstep).
    pub late_ticks: u64,
    /// Real time: publications (observations, status, ground truth) that a newer one on the
    /// same key replaced before a slow or lost link carried them (the server's conflating
    /// outbox, docs/design.md §4.7). `None` in lockstep, which publishes directly, and in runs
    /// recorded before it existed.
    pub superseded_publications: Option<u64>,
    /// Per robot: ticks whose self-identification was scored, and how many were right.
    pub self_identification: Vec<SelfIdScore>,
    /// Segments, optimum segment and late-run window (docs/design.md §7); `None` before the
    /// first flush.
    pub metrics: Option<Metrics>,
}

impl JsonRecord for RunSummary {}

impl RunSummary {
    /// The summary of a run that has not recorded any tick yet.
    pub fn new(seed: u64, robot_count: usize, ticks_requested: u64, clock: &str) -> Self {
        RunSummary {
            schema_version: crate::SCHEMA_VERSION,
            status: RunStatus::Running,
            error: None,
            ticks_completed: 0,
            ticks_requested,
            wall_secs: 0.0,
            ticks_per_sec: 0.0,
            startup_secs: 0.0,
            steady_ticks_per_sec: 0.0,
            clock: clock.to_string(),
            seed,
            robot_count,
            events: EventTotals::default(),
            robots: vec![RobotCounters::default(); robot_count],
            rejected_total: 0,
            rejected_unknown_robot: 0,
            telemetry_rejected: 0,
            late_ticks: 0,
            superseded_publications: None,
            self_identification: vec![SelfIdScore::default(); robot_count],
            metrics: None,
        }
    }
}

/// Counters of what the server received from (or missed of) one robot's agent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotCounters {
    /// Commands whose bytes did not decode as a `TwistStamped`.
    pub rejected_undecodable: u64,
    /// Commands with a NaN or infinite value.
    pub rejected_non_finite: u64,
    /// Commands beyond the robot's speed limits.
    pub rejected_out_of_range: u64,
    /// Commands stamped with a tick other than the one being decided.
    pub rejected_wrong_stamp: u64,
    /// Second and later commands for a tick already decided (e.g. after a re-sent observation).
    pub duplicates: u64,
    /// Real-time ticks for which no fresh command arrived before the deadline.
    pub missed_deadlines: u64,
    /// Times the agent's liveliness token appeared.
    pub joins: u64,
    /// Times it disappeared.
    pub leaves: u64,
}

impl RobotCounters {
    /// All rejected commands.
    pub fn rejected(&self) -> u64 {
        self.rejected_undecodable
            + self.rejected_non_finite
            + self.rejected_out_of_range
            + self.rejected_wrong_stamp
    }
}

/// Ground-truth event totals of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventTotals {
    /// Reflex triggers caused by another robot (the paper's collisions), counted at onset.
    pub reflex_triggers_robot: u64,
    /// Reflex triggers caused by a wall.
    pub reflex_triggers_wall: u64,
    /// Physical robot–robot contact onsets.
    pub contacts_robot_robot: u64,
    /// Physical robot–wall contact onsets.
    pub contacts_robot_wall: u64,
    /// Smallest centre distance between two robots over the run (`None` until measured, or
    /// with a single robot).
    pub min_robot_distance_m: Option<f64>,
}

impl EventTotals {
    /// Takes `distance_m` into the running minimum (infinite distances are not measurements).
    pub fn observe_robot_distance(&mut self, distance_m: f64) {
        if distance_m.is_finite() {
            self.min_robot_distance_m = Some(match self.min_robot_distance_m {
                Some(m) => m.min(distance_m),
                None => distance_m,
            });
        }
    }
}

/// Self-identification accuracy of one agent, scored by the recorder.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelfIdScore {
    /// Ticks for which the agent reported which pose it took for its own.
    pub scored: u64,
    /// Of those, how many were right.
    pub correct: u64,
}

/// One robot's numbers in one segment.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSegment {
    /// Reflex triggers caused by another robot.
    pub collisions: u64,
    /// Reflex triggers caused by a wall.
    pub wall_triggers: u64,
    /// Physical contact onsets (robot or wall).
    pub contacts: u64,
    /// Mean ground-truth reward (the server's, from the noiseless frontal minimum).
    pub reward_mean: Option<f64>,
    /// Its population standard deviation.
    pub reward_std: Option<f64>,
    /// Mean reward reported by the agent.
    pub agent_reward_mean: Option<f64>,
    /// Its population standard deviation.
    pub agent_reward_std: Option<f64>,
    /// Ticks whose reward the agent reported.
    pub agent_reward_count: u64,
}

impl RobotSegment {
    /// The reward (mean, std, whether it is the agent-reported one): the agent's when present,
    /// else the ground truth's.
    pub fn reward(&self) -> (Option<f64>, Option<f64>, bool) {
        match self.agent_reward_mean {
            Some(m) => (Some(m), self.agent_reward_std, true),
            None => (self.reward_mean, self.reward_std, false),
        }
    }
}

/// One segment of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Index (0-based).
    pub segment: u64,
    /// First tick.
    pub start_tick: u64,
    /// One past the last tick.
    pub end_tick: u64,
    /// False for a last segment cut short by the end of the run.
    pub complete: bool,
    /// Collisions of all robots (the paper's "R1 + R2").
    pub collisions: u64,
    /// Per robot.
    pub robots: Vec<RobotSegment>,
}

/// Collisions in the window from `start_tick` to the end of the run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// First tick of the window (the paper's 40 000).
    pub start_tick: u64,
    /// One past the last tick recorded.
    pub end_tick: u64,
    /// Collisions of all robots in the window; `None` if the run ended before it started.
    pub collisions: Option<u64>,
}

/// Everything `summary.json` says about metrics.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metrics {
    /// Every segment, in order.
    pub segments: Vec<Segment>,
    /// [`optimum_segment`] of `segments`.
    pub optimum_segment: Option<u64>,
    /// The late-run collision window.
    pub window: Window,
}

/// The optimum segment (docs/design.md §7): the complete segment with the fewest collisions,
/// ties to the earliest; the partial last segment only if no segment is complete. Returns the
/// position in `segments`.
pub fn optimum_segment(segments: &[Segment]) -> Option<usize> {
    let complete = segments.iter().any(|s| s.complete);
    segments
        .iter()
        .enumerate()
        .filter(|(_, s)| s.complete || !complete)
        // min_by_key returns the first minimum: ties go to the earliest segment.
        .min_by_key(|(_, s)| s.collisions)
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(i: u64, collisions: u64, complete: bool) -> Segment {
        Segment {
            segment: i,
            start_tick: i * 10,
            end_tick: i * 10 + 10,
            complete,
            collisions,
            robots: vec![],
        }
    }

    #[test]
    fn optimum_is_the_earliest_complete_minimum() {
        let s = [
            seg(0, 3, true),
            seg(1, 1, true),
            seg(2, 1, true),
            seg(3, 0, false),
        ];
        assert_eq!(optimum_segment(&s), Some(1));
        assert_eq!(optimum_segment(&[seg(0, 3, false)]), Some(0));
        assert_eq!(optimum_segment(&[]), None);
    }

    #[test]
    fn distance_minimum_ignores_infinity() {
        let mut t = EventTotals::default();
        t.observe_robot_distance(f64::INFINITY);
        assert_eq!(t.min_robot_distance_m, None);
        t.observe_robot_distance(0.7);
        t.observe_robot_distance(0.9);
        assert_eq!(t.min_robot_distance_m, Some(0.7));
    }

    #[test]
    fn status_names() {
        for s in [
            RunStatus::Running,
            RunStatus::Completed,
            RunStatus::Stopped,
            RunStatus::Failed,
        ] {
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
    }
}
