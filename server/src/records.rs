//! A run's records on disk: `config.toml`, `ticks.csv` and `summary.json` in one directory.
//!
//! Rows are kept in memory only until the next flush (every `run.flush_every_ticks` ticks) and are
//! written as whole lines, so a killed server leaves a `ticks.csv` that ends on a complete row
//! (or, at worst, one torn last line that readers skip). `summary.json` is replaced atomically
//! (write, then rename) at every flush and at the end, with `status` saying whether the run is
//! still going, completed, was stopped or failed.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use arena_sim::{Body, Command, RobotTruth, StepEvents};
use serde::Serialize;

use arena_protocol::telemetry::Telemetry;

use crate::config::ServerConfig;
use crate::metrics::{Metrics, MetricsSummary};

/// The `telemetry.csv` header: what each agent reported for each tick, and whether its
/// self-identification was right (scored against the server's ground truth of the shuffle).
pub const TELEMETRY_HEADER: &str = "tick,robot,reward,cr,action,q_values,k_t,loss,self_index,\
self_correct,prediction\n";

/// The `ticks.csv` header. One row per tick and robot: the state observed at tick `n`, the command
/// applied at `n`, and the events of the period `[n, n+1)`.
pub const TICKS_HEADER: &str = "tick,robot,x_m,y_m,heading_rad,cmd_linear_mps,cmd_angular_radps,\
linear_mps,angular_radps,frontal_min_m,reflex,reflex_trigger,contacts,min_robot_distance_m\n";

/// Counters of what the server received from (or missed of) one robot's agent.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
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
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EventTotals {
    /// Reflex triggers caused by another robot (the paper's collisions), counted at onset.
    pub reflex_triggers_robot: u64,
    /// Reflex triggers caused by a wall.
    pub reflex_triggers_wall: u64,
    /// Physical robot–robot contact onsets.
    pub contacts_robot_robot: u64,
    /// Physical robot–wall contact onsets.
    pub contacts_robot_wall: u64,
    /// Smallest centre distance between two robots over the run.
    pub min_robot_distance_m: f64,
}

impl Default for EventTotals {
    fn default() -> Self {
        EventTotals {
            reflex_triggers_robot: 0,
            reflex_triggers_wall: 0,
            contacts_robot_robot: 0,
            contacts_robot_wall: 0,
            min_robot_distance_m: f64::INFINITY,
        }
    }
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// `running`, `completed`, `stopped` or `failed`.
    pub status: String,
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
    /// Real-time ticks that began past their deadline (the previous tick overran it; see
    /// `net::clock`); always 0 in lockstep.
    pub late_ticks: u64,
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
    /// Per robot: ticks whose self-identification was scored, and how many were right.
    pub self_identification: Vec<SelfIdScore>,
    /// Segments, optimum segment and late-run window (DESIGN §7).
    pub metrics: Option<MetricsSummary>,
}

/// Self-identification accuracy of one agent, scored by the recorder.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SelfIdScore {
    /// Ticks for which the agent reported which pose it took for its own.
    pub scored: u64,
    /// Of those, how many were right.
    pub correct: u64,
}

/// Writer of one run directory.
pub struct Records {
    dir: PathBuf,
    ticks: File,
    pending: Vec<u8>,
    telemetry: File,
    telemetry_pending: Vec<u8>,
    metrics: Metrics,
    /// Totals so far; the server updates the counters directly.
    pub summary: Summary,
}

impl Records {
    /// Creates `dir` (which must not hold a previous run) and writes the resolved configuration.
    pub fn create(dir: &Path, config: &ServerConfig) -> Result<Records> {
        fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let ticks_path = dir.join("ticks.csv");
        if ticks_path.exists() {
            anyhow::bail!(
                "{} already holds a run: choose another --out directory",
                dir.display()
            );
        }
        fs::write(dir.join("config.toml"), resolved_config_toml(config))
            .with_context(|| format!("cannot write {}/config.toml", dir.display()))?;
        let mut ticks = File::create(&ticks_path)
            .with_context(|| format!("cannot create {}", ticks_path.display()))?;
        ticks.write_all(TICKS_HEADER.as_bytes())?;
        let mut telemetry = File::create(dir.join("telemetry.csv"))
            .with_context(|| format!("cannot create {}/telemetry.csv", dir.display()))?;
        telemetry.write_all(TELEMETRY_HEADER.as_bytes())?;
        let robot_count = config.sim.robot_count;
        let metrics = Metrics::create(
            dir,
            robot_count,
            config.run.segment_ticks,
            config.run.window_start_tick,
        )?;
        let records = Records {
            dir: dir.to_path_buf(),
            ticks,
            telemetry,
            telemetry_pending: Vec::new(),
            metrics,
            pending: Vec::with_capacity(256 * robot_count * config.run.flush_every_ticks as usize),
            summary: Summary {
                status: "running".into(),
                error: None,
                ticks_completed: 0,
                ticks_requested: config.run.ticks,
                wall_secs: 0.0,
                ticks_per_sec: 0.0,
                startup_secs: 0.0,
                steady_ticks_per_sec: 0.0,
                clock: config.run.clock.as_str().into(),
                late_ticks: 0,
                seed: config.sim.seed,
                robot_count,
                events: EventTotals::default(),
                robots: vec![RobotCounters::default(); robot_count],
                rejected_total: 0,
                rejected_unknown_robot: 0,
                telemetry_rejected: 0,
                self_identification: vec![SelfIdScore::default(); robot_count],
                metrics: None,
            },
        };
        records.write_summary()?;
        Ok(records)
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records tick `tick`: `before[r]` is robot r's truth at the tick, `commands[r]` what it
    /// drove with, `events` what happened during the period that followed.
    pub fn record_tick(
        &mut self,
        tick: u64,
        before: &[RobotTruth],
        commands: &[Command],
        events: &StepEvents,
        truth_rewards: &[f64],
        telemetry: &[Option<(Telemetry, Option<bool>)>],
    ) -> Result<()> {
        let totals = &mut self.summary.events;
        for trigger in &events.reflex_triggers {
            match trigger.cause {
                Body::Robot(_) => totals.reflex_triggers_robot += 1,
                Body::Wall => totals.reflex_triggers_wall += 1,
            }
        }
        for contact in &events.contacts {
            match contact.other {
                Body::Robot(_) => totals.contacts_robot_robot += 1,
                Body::Wall => totals.contacts_robot_wall += 1,
            }
        }
        totals.min_robot_distance_m = totals.min_robot_distance_m.min(events.min_robot_distance_m);
        for (robot, (truth, command)) in before.iter().zip(commands).enumerate() {
            let out = &mut self.pending;
            let p = &truth.pose;
            let _ = write!(
                out,
                "{tick},{robot},{},{},{},{},{},{},{},{},{},",
                p.x_m,
                p.y_m,
                p.heading_rad,
                command.linear_mps,
                command.angular_radps,
                truth.measured.linear_mps,
                truth.measured.angular_radps,
                truth.frontal_min_m,
                truth.reflex.as_str(),
            );
            if let Some(t) = events.reflex_triggers.iter().find(|t| t.robot == robot) {
                write_body(out, t.cause);
            }
            out.push(b',');
            let mut first = true;
            for c in &events.contacts {
                let other = if c.robot == robot {
                    c.other
                } else if c.other == Body::Robot(robot) {
                    Body::Robot(c.robot)
                } else {
                    continue;
                };
                if !first {
                    out.push(b';');
                }
                first = false;
                write_body(out, other);
            }
            let _ = writeln!(out, ",{}", events.min_robot_distance_m);
        }
        let mut agent_rewards = Vec::with_capacity(telemetry.len());
        for (robot, entry) in telemetry.iter().enumerate() {
            agent_rewards.push(entry.as_ref().and_then(|(t, _)| t.reward));
            if let Some((t, correct)) = entry {
                write_telemetry_row(&mut self.telemetry_pending, robot, t, *correct);
                if let Some(correct) = correct {
                    let score = &mut self.summary.self_identification[robot];
                    score.scored += 1;
                    score.correct += u64::from(*correct);
                }
            }
        }
        self.metrics
            .record_tick(tick, events, truth_rewards, &agent_rewards)?;
        self.summary.ticks_completed = tick + 1;
        Ok(())
    }

    /// Writes pending rows and the summary to disk.
    pub fn flush(&mut self, wall_secs: f64) -> Result<()> {
        self.ticks
            .write_all(&self.pending)
            .context("cannot append to ticks.csv")?;
        self.ticks.flush()?;
        self.pending.clear();
        self.telemetry
            .write_all(&self.telemetry_pending)
            .context("cannot append to telemetry.csv")?;
        self.telemetry_pending.clear();
        self.summary.metrics = Some(self.metrics.summary());
        self.set_wall_secs(wall_secs);
        self.write_summary()
    }

    /// Flushes everything and writes the final summary with `status` (and `error`).
    pub fn finish(&mut self, status: &str, error: Option<String>, wall_secs: f64) -> Result<()> {
        self.summary.status = status.to_string();
        self.summary.error = error;
        self.flush(wall_secs)?;
        self.summary.metrics = Some(self.metrics.finish()?);
        self.write_summary()?;
        self.ticks.sync_all().context("cannot sync ticks.csv")?;
        Ok(())
    }

    fn set_wall_secs(&mut self, wall_secs: f64) {
        let s = &mut self.summary;
        s.wall_secs = wall_secs;
        s.ticks_per_sec = if wall_secs > 0.0 {
            s.ticks_completed as f64 / wall_secs
        } else {
            0.0
        };
        let steady_secs = wall_secs - s.startup_secs;
        s.steady_ticks_per_sec = if s.ticks_completed > 1 && steady_secs > 0.0 {
            (s.ticks_completed - 1) as f64 / steady_secs
        } else {
            0.0
        };
        s.rejected_total = s.robots.iter().map(RobotCounters::rejected).sum();
    }

    /// Notes the wall time at which the first tick completed.
    pub fn set_startup_secs(&mut self, secs: f64) {
        self.summary.startup_secs = secs;
    }

    fn write_summary(&self) -> Result<()> {
        write_json_atomic(&self.dir.join("summary.json"), &self.summary)
    }
}

/// Writes `value` as pretty JSON to `path` through a temporary file and a rename, so a reader
/// (or a crash) never sees half a file.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    fs::write(&tmp, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

fn write_telemetry_row(out: &mut Vec<u8>, robot: usize, t: &Telemetry, correct: Option<bool>) {
    fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
        v.map(|x| x.to_string()).unwrap_or_default()
    }
    let join = |values: &[f64]| {
        values
            .iter()
            .map(f64::to_string)
            .collect::<Vec<_>>()
            .join(";")
    };
    let _ = writeln!(
        out,
        "{},{robot},{},{},{},{},{},{},{},{},{}",
        t.tick,
        opt(t.reward),
        opt(t.cr),
        opt(t.action),
        join(&t.q_values),
        opt(t.k_t),
        opt(t.loss),
        opt(t.self_index),
        opt(correct),
        t.prediction.map(|p| join(&p)).unwrap_or_default(),
    );
}

fn write_body(out: &mut Vec<u8>, body: Body) {
    let _ = match body {
        Body::Robot(k) => write!(out, "robot_{k}"),
        Body::Wall => write!(out, "wall"),
    };
}

/// The configuration as recorded in a run: the resolved config plus the versions that ran it.
pub fn resolved_config_toml(config: &ServerConfig) -> String {
    format!(
        "# Resolved configuration of this run.\n\
         [versions]\narena = \"{}\"\ncommit = \"{}\"\nprotocol = {}\nzenoh = \"{}\"\n\
         rapier2d = \"{}\"\n\n{}",
        env!("CARGO_PKG_VERSION"),
        env!("ARENA_GIT_COMMIT"),
        arena_protocol::PROTOCOL_VERSION,
        env!("ARENA_ZENOH_VERSION"),
        env!("ARENA_RAPIER_VERSION"),
        config.to_toml()
    )
}
