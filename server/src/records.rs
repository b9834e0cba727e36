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
use arena_protocol::telemetry::Telemetry;
use arena_records::{
    CsvRecord, EpisodeRow, Reflex, RobotCounters, RunStatus, TelemetryRow, TickRow,
};
use arena_sim::{Body, Command, ReflexState, RobotTruth, StepEvents};

pub use arena_records::{write_json_atomic, RunSummary};

use crate::config::ServerConfig;
use crate::metrics::Metrics;

/// Writer of one run directory.
pub struct Records {
    dir: PathBuf,
    ticks: File,
    pending: Vec<u8>,
    telemetry: File,
    telemetry_pending: Vec<u8>,
    /// `episodes.csv`, created with a run of fixed-length episodes or at the first reset (a
    /// continuing run without reset has none).
    episodes: Option<File>,
    metrics: Metrics,
    /// Totals so far; the server updates the counters directly.
    pub summary: RunSummary,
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
        ticks.write_all(TickRow::header().as_bytes())?;
        let mut telemetry = File::create(dir.join("telemetry.csv"))
            .with_context(|| format!("cannot create {}/telemetry.csv", dir.display()))?;
        telemetry.write_all(TelemetryRow::header().as_bytes())?;
        let robot_count = config.sim.robot_count;
        let metrics = Metrics::create(
            dir,
            robot_count,
            config.run.segment_ticks,
            config.run.window_start_tick,
        )?;
        let mut records = Records {
            dir: dir.to_path_buf(),
            ticks,
            telemetry,
            telemetry_pending: Vec::new(),
            episodes: None,
            metrics,
            pending: Vec::with_capacity(256 * robot_count * config.run.flush_every_ticks as usize),
            summary: RunSummary::new(
                config.sim.seed,
                robot_count,
                config.run.ticks,
                config.run.clock.as_str(),
            ),
        };
        if config.run.episode_ticks > 0 {
            records.episodes_file()?;
        }
        records.write_summary()?;
        Ok(records)
    }

    /// `episodes.csv`, created (with its header) the first time.
    fn episodes_file(&mut self) -> Result<&mut File> {
        if self.episodes.is_none() {
            let path = self.dir.join("episodes.csv");
            let mut file =
                File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
            file.write_all(EpisodeRow::header().as_bytes())?;
            self.episodes = Some(file);
        }
        Ok(self.episodes.as_mut().expect("just created"))
    }

    /// Appends an ended episode's row to `episodes.csv` at once (episodes are few; a reader
    /// of a killed run sees every episode that ended).
    pub fn record_episode(&mut self, row: &EpisodeRow) -> Result<()> {
        let mut line = Vec::with_capacity(64);
        row.write_csv(&mut line);
        let file = self.episodes_file()?;
        file.write_all(&line)
            .and_then(|()| file.flush())
            .context("cannot append to episodes.csv")
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records tick `tick`: `before[r]` is robot r's truth at the tick, `commands[r]` what it
    /// drove with (at an episode's last tick: what it answered, not applied), `events` what
    /// happened during the period that followed, `truth_rewards` the server's reward of each
    /// robot's command (`None` at an episode's last tick).
    pub fn record_tick(
        &mut self,
        tick: u64,
        before: &[RobotTruth],
        commands: &[Command],
        events: &StepEvents,
        truth_rewards: Option<&[f64]>,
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
        totals.observe_robot_distance(events.min_robot_distance_m);
        for (robot, (truth, command)) in before.iter().zip(commands).enumerate() {
            let p = &truth.pose;
            let contacts = events
                .contacts
                .iter()
                .filter_map(|c| {
                    if c.robot == robot {
                        Some(body(c.other))
                    } else if c.other == Body::Robot(robot) {
                        Some(arena_records::Body::Robot(c.robot))
                    } else {
                        None
                    }
                })
                .collect();
            TickRow {
                tick,
                robot,
                x_m: p.x_m,
                y_m: p.y_m,
                heading_rad: p.heading_rad,
                cmd_linear_mps: command.linear_mps,
                cmd_angular_radps: command.angular_radps,
                linear_mps: truth.measured.linear_mps,
                angular_radps: truth.measured.angular_radps,
                frontal_min_m: truth.frontal_min_m,
                reflex: match truth.reflex {
                    ReflexState::Drive => Reflex::Drive,
                    ReflexState::Stopped { .. } => Reflex::Stopped,
                    ReflexState::Turning => Reflex::Turning,
                },
                reflex_trigger: events
                    .reflex_triggers
                    .iter()
                    .find(|t| t.robot == robot)
                    .map(|t| body(t.cause)),
                contacts,
                min_robot_distance_m: events.min_robot_distance_m,
            }
            .write_csv(&mut self.pending);
        }
        let mut agent_rewards = Vec::with_capacity(telemetry.len());
        for (robot, entry) in telemetry.iter().enumerate() {
            agent_rewards.push(entry.as_ref().and_then(|(t, _)| t.reward));
            if let Some((t, correct)) = entry {
                TelemetryRow::write_borrowed(&mut self.telemetry_pending, robot, t, *correct);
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
    pub fn finish(
        &mut self,
        status: RunStatus,
        error: Option<String>,
        wall_secs: f64,
    ) -> Result<()> {
        self.summary.status = status;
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
        Ok(write_json_atomic(
            &self.dir.join("summary.json"),
            &self.summary,
        )?)
    }
}

fn body(body: Body) -> arena_records::Body {
    match body {
        Body::Robot(k) => arena_records::Body::Robot(k),
        Body::Wall => arena_records::Body::Wall,
    }
}

/// The configuration as recorded in a run: the resolved config plus the versions that ran it
/// (`arena_records::config_toml`, the file's one writer).
pub fn resolved_config_toml(config: &ServerConfig) -> String {
    arena_records::config_toml(
        &arena_records::Versions {
            arena: crate::build::ARENA_VERSION,
            commit: crate::build::GIT_COMMIT,
            protocol: arena_protocol::PROTOCOL_VERSION,
            zenoh: crate::build::ZENOH_VERSION,
            rapier2d: crate::build::RAPIER_VERSION,
        },
        &config.to_toml(),
    )
}
