//! The ground truth the server publishes on `<prefix>/truth` (docs/design.md §4.4): poses,
//! firmware states and reflex-trigger counts *with robot ids*, for viewers and recorders —
//! never for agents (the secure profile denies it to them). JSON. It is published at most
//! `run.truth_rate_hz` times per wall-clock second, so a message need not follow the previous
//! tick: the counts are totals since the run began.

use serde::{Deserialize, Serialize};

/// Largest truth payload a reader accepts (4 096 robots fit easily).
pub const MAX_TRUTH_BYTES: usize = 1 << 20;

/// Rewards in [`TruthRobot::reward_mean`]: the last this many its agent reported (the report's
/// rolling window).
pub const REWARD_WINDOW_TICKS: usize = 100;

/// A robot's reflex triggers so far, as [`TruthRobot`] reports them: the one rule for counting
/// them, from the server's events or from a run's `ticks.csv`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TriggerTally {
    /// Robot-caused triggers (collisions).
    pub collisions: u64,
    /// Wall-caused triggers.
    pub wall_triggers: u64,
    /// The tick of the last trigger and whether a robot caused it.
    pub last: Option<(u64, bool)>,
}

impl TriggerTally {
    /// Counts a trigger in the period after `tick`.
    pub fn add(&mut self, tick: u64, robot_caused: bool) {
        if robot_caused {
            self.collisions += 1;
        } else {
            self.wall_triggers += 1;
        }
        self.last = Some((tick, robot_caused));
    }

    /// [`TruthRobot::last_trigger_tick`].
    pub fn last_trigger_tick(&self) -> Option<u64> {
        self.last.map(|(tick, _)| tick)
    }

    /// [`TruthRobot::last_trigger`]: `robot` or `wall`.
    pub fn last_trigger(&self) -> Option<String> {
        self.last
            .map(|(_, robot)| if robot { "robot" } else { "wall" }.to_string())
    }
}

/// One robot in a [`Truth`] message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthRobot {
    /// Arena x of the robot's centre at the tick, in metres.
    pub x_m: f64,
    /// Arena y, in metres.
    pub y_m: f64,
    /// Heading in the arena frame, in radians.
    pub heading_rad: f64,
    /// Firmware reflex state at the tick: `drive`, `stopped` or `turning`.
    pub reflex: String,
    /// Robot-caused reflex triggers (collisions) of this robot since the run began, up to the
    /// period after the tick.
    pub collisions: u64,
    /// Wall-caused reflex triggers since the run began.
    pub wall_triggers: u64,
    /// The tick whose period had this robot's last reflex trigger.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_trigger_tick: Option<u64>,
    /// What caused it: `robot` or `wall`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_trigger: Option<String>,
    /// Mean of the last 100 rewards the robot's agent reported (telemetry), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_mean: Option<f64>,
    /// The last Cr the agent reported, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cr: Option<f64>,
}

/// The ground truth of one tick: the state at `tick`, before the step, and the events of the
/// period that followed it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// The tick.
    pub tick: u64,
    /// Side of the walled square in metres (inner faces of the walls at 0 and this).
    pub arena_side_m: f64,
    /// Radius of every robot in metres.
    pub robot_radius_m: f64,
    /// Every robot, indexed by robot id.
    pub robots: Vec<TruthRobot>,
    /// Reflex triggers in the period after the tick, all robots.
    pub reflex_triggers: usize,
    /// Contacts in that period.
    pub contacts: usize,
    /// Smallest distance between two robot centres in the period, metres; −1 with one robot.
    pub min_robot_distance_m: f64,
}

/// Why truth bytes were refused.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    /// Bigger than [`MAX_TRUTH_BYTES`].
    #[error("truth of {0} bytes exceeds {MAX_TRUTH_BYTES}")]
    TooLong(usize),
    /// Not the JSON of a [`Truth`].
    #[error("invalid truth JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A NaN or infinite coordinate, or a geometry that is not positive.
    #[error("invalid truth value: {0}")]
    Invalid(&'static str),
}

impl Truth {
    /// Encodes as JSON bytes.
    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("truth is always representable as JSON")
    }

    /// Decodes and validates (size, schema, finite coordinates, positive geometry).
    pub fn decode(bytes: &[u8]) -> Result<Truth, TruthError> {
        if bytes.len() > MAX_TRUTH_BYTES {
            return Err(TruthError::TooLong(bytes.len()));
        }
        let t: Truth = serde_json::from_slice(bytes)?;
        if !(t.arena_side_m.is_finite() && t.arena_side_m > 0.0) {
            return Err(TruthError::Invalid("arena_side_m"));
        }
        if !(t.robot_radius_m.is_finite() && t.robot_radius_m > 0.0) {
            return Err(TruthError::Invalid("robot_radius_m"));
        }
        if t.robots
            .iter()
            .any(|r| !(r.x_m.is_finite() && r.y_m.is_finite() && r.heading_rad.is_finite()))
        {
            return Err(TruthError::Invalid("robot pose"));
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Truth {
        Truth {
            tick: 7,
            arena_side_m: 2.5,
            robot_radius_m: 0.105,
            robots: vec![
                TruthRobot {
                    x_m: 0.5,
                    y_m: 1.25,
                    heading_rad: -0.3,
                    reflex: "drive".into(),
                    collisions: 0,
                    wall_triggers: 0,
                    last_trigger_tick: None,
                    last_trigger: None,
                    reward_mean: None,
                    cr: None,
                },
                TruthRobot {
                    x_m: 2.0,
                    y_m: 0.75,
                    heading_rad: 3.0,
                    reflex: "stopped".into(),
                    collisions: 3,
                    wall_triggers: 1,
                    last_trigger_tick: Some(7),
                    last_trigger: Some("robot".into()),
                    reward_mean: Some(0.5),
                    cr: Some(-0.2),
                },
            ],
            reflex_triggers: 1,
            contacts: 0,
            min_robot_distance_m: 1.6,
        }
    }

    #[test]
    fn tally_counts_by_cause_and_keeps_the_last() {
        let mut tally = TriggerTally::default();
        assert_eq!(
            (tally.last_trigger_tick(), tally.last_trigger()),
            (None, None)
        );
        tally.add(3, true);
        tally.add(9, false);
        tally.add(12, true);
        assert_eq!((tally.collisions, tally.wall_triggers), (2, 1));
        assert_eq!(tally.last_trigger_tick(), Some(12));
        assert_eq!(tally.last_trigger().as_deref(), Some("robot"));
        tally.add(13, false);
        assert_eq!(tally.last_trigger().as_deref(), Some("wall"));
    }

    #[test]
    fn round_trips() {
        let t = sample();
        let bytes = t.encode();
        assert_eq!(Truth::decode(&bytes).unwrap(), t);
        // No trigger: the key is absent, not null.
        assert!(!String::from_utf8(bytes)
            .unwrap()
            .contains("\"trigger\":null"));
    }

    #[test]
    fn refuses_bad_input() {
        assert!(matches!(
            Truth::decode(b"{\"tick\":1}"),
            Err(TruthError::Json(_))
        ));
        assert!(Truth::decode(&vec![b' '; MAX_TRUTH_BYTES + 1]).is_err());
        let mut t = sample();
        t.arena_side_m = 0.0;
        assert!(matches!(
            Truth::decode(&t.encode()),
            Err(TruthError::Invalid("arena_side_m"))
        ));
        let text = String::from_utf8(sample().encode())
            .unwrap()
            .replace("0.5", "1e999");
        assert!(Truth::decode(text.as_bytes()).is_err());
        for garbage in [&b""[..], b"\xff\xfe", b"[]", b"null"] {
            assert!(Truth::decode(garbage).is_err());
        }
    }
}
