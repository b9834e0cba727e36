//! What the page draws: one [`Frame`] per request of `/api/state`, the same JSON for a live run
//! and a replay, and the per-robot bookkeeping both sources share (trails, reflex-trigger
//! counts, the rolling reward).

use std::collections::VecDeque;

use arena_protocol::msg::LaserScan;
use arena_protocol::truth::TruthRobot;
use serde::Serialize;

/// Positions kept in a robot's trail (one per tick).
pub const TRAIL_TICKS: usize = 60;

/// The state of the arena at one tick, as the page draws it.
#[derive(Clone, Debug, Serialize)]
pub struct Frame {
    /// `live` or `replay`.
    pub mode: &'static str,
    /// Side of the square in metres; `None` until a live viewer has heard the truth.
    pub arena_side_m: Option<f64>,
    /// Robot radius in metres.
    pub robot_radius_m: Option<f64>,
    /// The tick drawn; `None` before the first truth.
    pub tick: Option<u64>,
    /// First and last tick a replay can show (`None` live).
    pub first_tick: Option<u64>,
    /// Last tick of a replay.
    pub last_tick: Option<u64>,
    /// Ticks per wall-clock second of the run (live: measured from the truth's arrival).
    pub ticks_per_sec: Option<f64>,
    /// The server's last status `state` (`waiting`, `running`, `completed`, …), `recorded` for a
    /// replay, or what the viewer is waiting for.
    pub status: String,
    /// Every robot, by id.
    pub robots: Vec<RobotFrame>,
    /// The selected robot's last scan, if known.
    pub scan: Option<ScanFrame>,
}

/// One robot in a [`Frame`]: its state as the ground truth gives it (pose, reflex, trigger
/// totals, the agent's rolling reward and Cr), its id and its trail.
#[derive(Clone, Debug, Serialize)]
pub struct RobotFrame {
    /// Robot id.
    pub id: usize,
    /// The robot at the frame's tick (the rolling reward over the last
    /// [`arena_protocol::truth::REWARD_WINDOW_TICKS`] rewards its agent reported: the server's
    /// truth carries it live, a replay computes it from `telemetry.csv`).
    #[serde(flatten)]
    pub state: TruthRobot,
    /// Oldest first, the current position last: `[x_m, y_m]`.
    pub trail: Vec<[f32; 2]>,
}

/// A lidar scan in the robot's own frame, with the robot's arena pose at the scan's tick (the
/// scan of tick n is drawn where the robot was at tick n, not where it is now).
#[derive(Clone, Debug, Serialize)]
pub struct ScanFrame {
    /// Whose scan.
    pub robot: usize,
    /// The tick of the observation it came from.
    pub tick: u64,
    /// Arena x of the robot at that tick, metres.
    pub x_m: f64,
    /// Arena y, metres.
    pub y_m: f64,
    /// Heading at that tick, radians.
    pub heading_rad: f64,
    /// Angle of the first ray, radians, counter-clockwise from the heading.
    pub angle_min_rad: f32,
    /// Angle between rays.
    pub angle_increment_rad: f32,
    /// Largest range the lidar reports.
    pub range_max_m: f32,
    /// One range per ray; `null` where the ray saw nothing.
    pub ranges_m: Vec<Option<f32>>,
}

impl ScanFrame {
    /// The scan of robot `robot`'s observation at `tick`, taken at arena pose
    /// (`x_m`, `y_m`, `heading_rad`).
    pub fn from_scan(
        robot: usize,
        tick: u64,
        (x_m, y_m, heading_rad): (f64, f64, f64),
        scan: &LaserScan,
    ) -> ScanFrame {
        ScanFrame {
            robot,
            tick,
            x_m,
            y_m,
            heading_rad,
            angle_min_rad: scan.angle_min,
            angle_increment_rad: scan.angle_increment,
            range_max_m: scan.range_max,
            ranges_m: scan
                .ranges
                .iter()
                .map(|&r| r.is_finite().then_some(r))
                .collect(),
        }
    }
}

/// A robot's running state for a live viewer: what each truth message adds.
#[derive(Clone, Debug, Default)]
pub struct RobotTrack {
    frame: Option<RobotFrame>,
    /// (tick, x, y) of the truths received, oldest first.
    trail: VecDeque<(u64, [f32; 2])>,
}

impl RobotTrack {
    /// Adds the truth of one tick: pose, reflex, the trigger counts so far, the agent's
    /// rolling reward and last Cr.
    pub fn on_truth(&mut self, id: usize, tick: u64, robot: &TruthRobot) {
        while self
            .trail
            .front()
            .is_some_and(|(t, _)| t + TRAIL_TICKS as u64 <= tick)
            || self.trail.len() >= TRAIL_TICKS
        {
            self.trail.pop_front();
        }
        self.trail
            .push_back((tick, [robot.x_m as f32, robot.y_m as f32]));
        self.frame = Some(RobotFrame {
            id,
            state: robot.clone(),
            trail: Vec::new(),
        });
    }

    /// The robot as drawn now, with its trail; `None` before its first truth.
    pub fn frame(&self) -> Option<RobotFrame> {
        let mut frame = self.frame.clone()?;
        frame.trail = self.trail.iter().map(|(_, p)| *p).collect();
        Some(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, collisions: u64, last: Option<u64>) -> TruthRobot {
        TruthRobot {
            x_m: x,
            y_m: 1.0,
            heading_rad: 0.0,
            reflex: "drive".into(),
            collisions,
            wall_triggers: 1,
            last_trigger_tick: last,
            last_trigger: last.map(|_| "robot".to_string()),
            reward_mean: Some(0.25),
            cr: None,
        }
    }

    #[test]
    fn takes_the_counts_and_bounds_the_trail_in_ticks() {
        let mut track = RobotTrack::default();
        assert!(track.frame().is_none());
        for tick in 0..100u64 {
            track.on_truth(
                3,
                tick,
                &at(tick as f64 * 0.01, tick / 10, Some(tick - tick % 10)),
            );
        }
        let f = track.frame().unwrap();
        assert_eq!((f.id, f.state.collisions, f.state.wall_triggers), (3, 9, 1));
        assert_eq!(f.state.last_trigger_tick, Some(90));
        assert_eq!(f.trail.len(), TRAIL_TICKS);
        assert_eq!(f.trail.last().unwrap()[0], 0.99f32);
        // Sampled truths (a fast lockstep run): only the last TRAIL_TICKS ticks stay.
        track.on_truth(3, 1000, &at(2.0, 50, None));
        assert_eq!(track.frame().unwrap().trail, vec![[2.0f32, 1.0]]);
    }
}
