//! A replay: a finished (or interrupted) run read from its records — `config.toml` for the
//! geometry, `ticks.csv` for the poses, reflex states and triggers, `telemetry.csv` for rewards
//! and Cr, `run.mcap` (when the run wrote one) for the scans — and any tick of it drawn on
//! request. A bare `run.mcap` replays too: poses from its `/tf`, scans, the geometry from its
//! `arena` metadata; it holds no reflex states, triggers or rewards.

use std::path::Path;

use anyhow::{bail, Context, Result};
use arena_protocol::truth::{TriggerTally, TruthRobot, REWARD_WINDOW_TICKS};
use arena_records::{read_csv, Body, TelemetryRow, TickRow};

use super::frame::{Frame, RobotFrame, ScanFrame, TRAIL_TICKS};
use arena_bag::read::Bag;

/// One robot at one tick.
#[derive(Clone, Copy, Debug)]
struct Pose {
    x_m: f64,
    y_m: f64,
    heading_rad: f64,
    /// `None` in a bare MCAP file, which does not record it.
    reflex: Option<arena_records::Reflex>,
}

#[derive(Default)]
struct RobotSeries {
    /// The tally after each reflex trigger of the robot, in tick order.
    triggers: Vec<TriggerTally>,
    /// (tick, reward) of every telemetry row with a reward, in tick order, and the running sum
    /// of rewards before each.
    rewards: Vec<(u64, f64)>,
    reward_prefix: Vec<f64>,
    /// (tick, cr) of every telemetry row with a Cr.
    crs: Vec<(u64, f64)>,
}

/// A recorded run, loaded.
pub struct Replay {
    arena_side_m: f64,
    robot_radius_m: f64,
    first_tick: u64,
    /// `poses[t - first_tick][robot]`.
    poses: Vec<Vec<Option<Pose>>>,
    robots: Vec<RobotSeries>,
    /// Where the scans come from.
    bag: Option<Bag>,
    /// `recorded`, or what a bare MCAP file lacks.
    status: &'static str,
}

impl Replay {
    /// Loads a run directory or a bare MCAP file (see [`Replay::load_dir`],
    /// [`Replay::load_mcap`]).
    pub fn load(path: &Path) -> Result<Replay> {
        if path.is_dir() {
            Replay::load_dir(path)
        } else {
            Replay::load_mcap(path)
        }
    }

    /// Loads the run in `dir`; fails with a message naming the file if a record is missing or
    /// malformed. Its `run.mcap`, if any, gives the scans; one that cannot be read is reported
    /// on stderr and the replay goes on without scans.
    pub fn load_dir(dir: &Path) -> Result<Replay> {
        let (arena_side_m, robot_radius_m) = geometry(&dir.join("config.toml"))?;
        let ticks_path = dir.join("ticks.csv");
        let rows: Vec<TickRow> = read_csv(&ticks_path)?
            .with_context(|| format!("{} is not a run directory: no ticks.csv", dir.display()))?;
        let Some(first_tick) = rows.iter().map(|r| r.tick).min() else {
            bail!("{} has no ticks yet", ticks_path.display());
        };
        let last_tick = rows.iter().map(|r| r.tick).max().unwrap_or(first_tick);
        let robot_count = rows.iter().map(|r| r.robot + 1).max().unwrap_or(0);
        let mut poses = vec![vec![None; robot_count]; (last_tick - first_tick + 1) as usize];
        let mut robots: Vec<RobotSeries> =
            (0..robot_count).map(|_| RobotSeries::default()).collect();
        for row in &rows {
            poses[(row.tick - first_tick) as usize][row.robot] = Some(Pose {
                x_m: row.x_m,
                y_m: row.y_m,
                heading_rad: row.heading_rad,
                reflex: Some(row.reflex),
            });
            if let Some(cause) = row.reflex_trigger {
                let series = &mut robots[row.robot];
                let mut tally = series.triggers.last().copied().unwrap_or_default();
                tally.add(row.tick, matches!(cause, Body::Robot(_)));
                series.triggers.push(tally);
            }
        }
        let telemetry: Vec<TelemetryRow> =
            read_csv(&dir.join("telemetry.csv"))?.unwrap_or_default();
        for row in &telemetry {
            let Some(series) = robots.get_mut(row.robot) else {
                continue;
            };
            if let Some(reward) = row.telemetry.reward {
                series.rewards.push((row.telemetry.tick, reward));
            }
            if let Some(cr) = row.telemetry.cr {
                series.crs.push((row.telemetry.tick, cr));
            }
        }
        for series in &mut robots {
            series.rewards.sort_by_key(|(tick, _)| *tick);
            series.crs.sort_by_key(|(tick, _)| *tick);
            let mut sum = 0.0;
            series.reward_prefix = std::iter::once(0.0)
                .chain(series.rewards.iter().map(|(_, r)| {
                    sum += r;
                    sum
                }))
                .collect();
        }
        let mcap_path = dir.join(arena_bag::FILE_NAME);
        let bag = match mcap_path.exists().then(|| Bag::open(&mcap_path)) {
            None => None,
            Some(Ok((bag, _))) => Some(bag),
            Some(Err(e)) => {
                eprintln!("arena view: no scans in this replay: {e:#}");
                None
            }
        };
        Ok(Replay {
            arena_side_m,
            robot_radius_m,
            first_tick,
            poses,
            robots,
            bag,
            status: "recorded",
        })
    }

    /// Loads a bare `run.mcap`: the poses of its `/tf`, its scans, the arena side and robot
    /// radius of its `arena` metadata record (today's defaults if it has none); no reflex
    /// states, trigger counts or rewards (the file does not hold them). A file cut short
    /// replays up to its last complete chunk.
    pub fn load_mcap(path: &Path) -> Result<Replay> {
        let (bag, truth) = Bag::open(path)?;
        let defaults = arena_sim::SimConfig::default();
        let number = |key: &str, default: f64| {
            truth
                .metadata
                .get(key)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|x| x.is_finite() && *x > 0.0)
                .unwrap_or(default)
        };
        let robot_count = truth.poses.iter().map(Vec::len).max().unwrap_or(0);
        let poses = truth
            .poses
            .iter()
            .map(|tick| {
                tick.iter()
                    .map(|pose| {
                        pose.map(|p| Pose {
                            x_m: p.x_m,
                            y_m: p.y_m,
                            heading_rad: p.heading_rad,
                            reflex: None,
                        })
                    })
                    .collect()
            })
            .collect();
        Ok(Replay {
            arena_side_m: number("arena_side_m", defaults.arena_side_m),
            robot_radius_m: number("robot_radius_m", defaults.robot_radius_m),
            first_tick: truth.first_tick,
            poses,
            robots: (0..robot_count).map(|_| RobotSeries::default()).collect(),
            status: if bag.cut_short {
                "recorded (run.mcap, cut short: no reflex states, triggers or rewards)"
            } else {
                "recorded (run.mcap: no reflex states, triggers or rewards)"
            },
            bag: Some(bag),
        })
    }

    /// The last recorded tick.
    pub fn last_tick(&self) -> u64 {
        self.first_tick + self.poses.len() as u64 - 1
    }

    /// The frame of `tick` (clamped to the recorded ticks; the first when `None`), with robot
    /// `scan_robot`'s scan of that tick if the run's MCAP file has it.
    pub fn frame(&self, tick: Option<u64>, scan_robot: Option<usize>) -> Frame {
        let tick = tick
            .unwrap_or(self.first_tick)
            .clamp(self.first_tick, self.last_tick());
        let index = (tick - self.first_tick) as usize;
        let robots = self
            .robots
            .iter()
            .enumerate()
            .filter_map(|(id, series)| {
                let pose = self.poses[index][id]?;
                let trail = self.poses[index.saturating_sub(TRAIL_TICKS - 1)..=index]
                    .iter()
                    .filter_map(|tick| tick[id])
                    .map(|p| [p.x_m as f32, p.y_m as f32])
                    .collect();
                let seen = series
                    .triggers
                    .partition_point(|t| t.last_trigger_tick().is_some_and(|at| at <= tick));
                let tally = seen
                    .checked_sub(1)
                    .map_or_else(TriggerTally::default, |i| series.triggers[i]);
                let rewarded = series.rewards.partition_point(|(t, _)| *t <= tick);
                let from = rewarded.saturating_sub(REWARD_WINDOW_TICKS);
                let reward_mean = (rewarded > from).then(|| {
                    (series.reward_prefix[rewarded] - series.reward_prefix[from])
                        / (rewarded - from) as f64
                });
                let cr = series
                    .crs
                    .partition_point(|(t, _)| *t <= tick)
                    .checked_sub(1)
                    .map(|i| series.crs[i].1);
                Some(RobotFrame {
                    id,
                    state: TruthRobot {
                        x_m: pose.x_m,
                        y_m: pose.y_m,
                        heading_rad: pose.heading_rad,
                        reflex: pose
                            .reflex
                            .map_or_else(|| "unknown".to_string(), |r| r.to_string()),
                        collisions: tally.collisions,
                        wall_triggers: tally.wall_triggers,
                        last_trigger_tick: tally.last_trigger_tick(),
                        last_trigger: tally.last_trigger(),
                        reward_mean,
                        cr,
                    },
                    trail,
                })
            })
            .collect();
        let scan = scan_robot.and_then(|robot| {
            let pose = self.poses[index].get(robot).copied().flatten()?;
            let scan = self.bag.as_ref()?.scan(robot, tick)?;
            let at = (pose.x_m, pose.y_m, pose.heading_rad);
            Some(ScanFrame::from_scan(robot, tick, at, &scan))
        });
        Frame {
            mode: "replay",
            arena_side_m: Some(self.arena_side_m),
            robot_radius_m: Some(self.robot_radius_m),
            tick: Some(tick),
            first_tick: Some(self.first_tick),
            last_tick: Some(self.last_tick()),
            ticks_per_sec: None,
            status: self.status.to_string(),
            robots,
            scan,
        }
    }
}

/// Arena side and robot radius from a run's `config.toml` (`arena_records::read_config`, the
/// file's one reader; the defaults of today's world where a key is missing, as the server
/// would have used).
fn geometry(path: &Path) -> Result<(f64, f64)> {
    let config = arena_records::read_config(path).context("is this a run directory?")?;
    let defaults = arena_sim::SimConfig::default();
    Ok((
        config.arena_side_m.unwrap_or(defaults.arena_side_m),
        config.robot_radius_m.unwrap_or(defaults.robot_radius_m),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_reads_the_sim_table_of_a_recorded_config() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.toml");
        std::fs::write(
            &path,
            "[versions]\narena = \"0.1.0\"\n[run]\narena_side_m = 9.0\n\
             [sim]\nseed = 16774252387080269448\narena_side_m = 3.0\nrobot_radius_m = 0.2\n",
        )
        .unwrap();
        assert_eq!(geometry(&path).unwrap(), (3.0, 0.2));
        std::fs::write(&path, "[sim]\nseed = 1\n").unwrap();
        assert_eq!(geometry(&path).unwrap(), (2.5, 0.105));
        std::fs::write(&path, "[sim]\narena_side_m = -1\n").unwrap();
        assert!(geometry(&path).is_err());
        assert!(geometry(&dir.path().join("none.toml")).is_err());
    }
}
