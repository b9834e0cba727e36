//! A run's records on disk: `config.toml`, `ticks.csv` and `summary.json` in one directory.
//!
//! Rows are kept in memory only until the next flush (every `run.flush_every_ticks` ticks) and are
//! written as whole lines, so a killed server leaves a `ticks.csv` that ends on a complete row
//! (or, at worst, one torn last line that readers skip). `summary.json` is replaced atomically
//! (write, then rename) at every flush and at the end, with `status` saying whether the run is
//! still going, completed, was stopped or failed.
//!
//! The tick thread only formats the rows, into a buffer; at a flush it hands that buffer, a
//! copy of the summary (and, with `run.mcap`, the wait for its writer's flush) to the records'
//! writer thread, which owns the files, through a queue of [`WRITER_BACKLOG`] flushes, and goes
//! on with the next buffer (one the writer gave back). Nothing is dropped: a full queue makes
//! the tick wait for the writer, and finishing waits for everything handed over to be written.
//! The writer appends `ticks.csv` only once `run.mcap`'s writer has flushed the same ticks, so
//! that the MCAP file always holds at least the ticks of `ticks.csv`. A write error stops the
//! writer; the next flush (or the end of the run) returns it.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

use anyhow::{Context, Result};
use arena_protocol::telemetry::Telemetry;
use arena_records::{
    CsvRecord, EpisodeRow, Reflex, RobotCounters, RunStatus, TelemetryRow, TickRow,
};
use arena_sim::{Body, Command, ReflexState, RobotTruth, StepEvents};

pub use arena_records::{write_json_atomic, RunSummary};

use crate::config::ServerConfig;
use crate::metrics::Metrics;
use arena_bag::write::McapFlush;

/// Flushes the records' writer thread may lag behind before a flush waits for it.
pub const WRITER_BACKLOG: usize = 4;

/// What the tick thread hands the records' writer thread.
enum WriteJob {
    /// Append these rows (after `run.mcap`'s flush, if any, is done), then replace
    /// `summary.json`.
    Flush {
        ticks: Vec<u8>,
        telemetry: Vec<u8>,
        summary: Box<RunSummary>,
        mcap: Option<McapFlush>,
    },
    /// Replace `summary.json`.
    Summary(Box<RunSummary>),
}

impl Drop for Writer {
    fn drop(&mut self) {
        if let Err(e) = self.join() {
            tracing::warn!("records: {e:#}");
        }
    }
}

/// The files the writer thread owns.
struct Files {
    dir: PathBuf,
    ticks: File,
    telemetry: File,
}

impl Files {
    /// Writes every job until the sender is gone, then syncs `ticks.csv`; gives emptied row
    /// buffers back on `spare`. Stops at the first error.
    fn write(
        mut self,
        jobs: mpsc::Receiver<WriteJob>,
        spare: mpsc::SyncSender<Vec<u8>>,
    ) -> Result<()> {
        for job in jobs {
            match job {
                WriteJob::Flush {
                    mut ticks,
                    mut telemetry,
                    summary,
                    mcap,
                } => {
                    if let Some(mcap) = mcap {
                        mcap.wait()?;
                    }
                    self.ticks
                        .write_all(&ticks)
                        .context("cannot append to ticks.csv")?;
                    self.ticks.flush()?;
                    self.telemetry
                        .write_all(&telemetry)
                        .context("cannot append to telemetry.csv")?;
                    write_json_atomic(&self.dir.join("summary.json"), &*summary)?;
                    for buffer in [&mut ticks, &mut telemetry] {
                        buffer.clear();
                        // A full return queue only means the tick thread has spares already.
                        let _ = spare.try_send(std::mem::take(buffer));
                    }
                }
                WriteJob::Summary(summary) => {
                    write_json_atomic(&self.dir.join("summary.json"), &*summary)?;
                }
            }
        }
        self.ticks.sync_all().context("cannot sync ticks.csv")
    }
}

/// The records' writer thread and the queues to and from it. Dropped unfinished (a run
/// ending on an error), it still waits for what was handed over to be written.
struct Writer {
    jobs: Option<mpsc::SyncSender<WriteJob>>,
    thread: Option<JoinHandle<Result<()>>>,
    /// Row buffers the writer emptied.
    spare: mpsc::Receiver<Vec<u8>>,
}

impl Writer {
    fn start(files: Files) -> Result<Writer> {
        let (jobs, queue) = mpsc::sync_channel(WRITER_BACKLOG);
        let (spare_tx, spare) = mpsc::sync_channel(2 * (WRITER_BACKLOG + 1));
        let thread = std::thread::Builder::new()
            .name("records-writer".into())
            .spawn(move || files.write(queue, spare_tx))
            .context("cannot start the records' writer thread")?;
        Ok(Writer {
            jobs: Some(jobs),
            thread: Some(thread),
            spare,
        })
    }

    /// Hands `job` over, waiting while [`WRITER_BACKLOG`] jobs are queued; the writer's error
    /// if it has stopped on one.
    fn send(&mut self, job: WriteJob) -> Result<()> {
        let sent = self.jobs.as_ref().map(|jobs| jobs.send(job).is_ok());
        if sent == Some(true) {
            Ok(())
        } else {
            Err(self
                .join()
                .err()
                .unwrap_or_else(|| anyhow::anyhow!("the records' writer has stopped")))
        }
    }

    /// Closes the queue and waits for the writer to write everything handed over.
    fn join(&mut self) -> Result<()> {
        self.jobs = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(anyhow::anyhow!("the records' writer thread panicked")),
            None => Ok(()),
        }
    }

    /// An emptied row buffer, or a new one of `capacity`.
    ///
    /// (The writer gives back two buffers per flush, the tick thread takes two.)
    fn buffer(&self, capacity: usize) -> Vec<u8> {
        self.spare
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(capacity))
    }
}

/// Writer of one run directory.
pub struct Records {
    dir: PathBuf,
    /// Rows of `ticks.csv` not handed to the writer yet.
    pending: Vec<u8>,
    /// Rows of `telemetry.csv` not handed to the writer yet.
    telemetry_pending: Vec<u8>,
    /// The thread that writes `ticks.csv`, `telemetry.csv` and `summary.json`.
    writer: Writer,
    /// `episodes.csv`, created with a run of fixed-length episodes or at the first reset (a
    /// continuing run without reset has none).
    episodes: Option<File>,
    metrics: Metrics,
    /// Scratch: each robot's reported reward of the tick being recorded.
    agent_rewards: Vec<Option<f64>>,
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
            writer: Writer::start(Files {
                dir: dir.to_path_buf(),
                ticks,
                telemetry,
            })?,
            telemetry_pending: Vec::new(),
            episodes: None,
            metrics,
            agent_rewards: Vec::with_capacity(robot_count),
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

    /// Records tick `tick` in `ticks.csv`, `telemetry.csv` and the summary's counters (the
    /// metrics are [`Records::record_metrics`]): `before[r]` is robot r's truth at the tick, `commands[r]` what it
    /// drove with (at an episode's last tick: what it answered, not applied), `events` what
    /// happened during the period that followed, `telemetry` what each agent reported.
    pub fn record_tick(
        &mut self,
        tick: u64,
        before: &[RobotTruth],
        commands: &[Command],
        events: &StepEvents,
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
        for (robot, entry) in telemetry.iter().enumerate() {
            if let Some((t, correct)) = entry {
                TelemetryRow::write_borrowed(&mut self.telemetry_pending, robot, t, *correct);
                if let Some(correct) = correct {
                    let score = &mut self.summary.self_identification[robot];
                    score.scored += 1;
                    score.correct += u64::from(*correct);
                }
            }
        }
        self.summary.ticks_completed = tick + 1;
        Ok(())
    }

    /// Adds tick `tick` to the run metrics (`segments.csv`): its `events`, the server's
    /// `truth_rewards` (`None` at an episode's last tick) and the rewards the agents reported
    /// in their `telemetry`.
    pub fn record_metrics(
        &mut self,
        tick: u64,
        events: &StepEvents,
        truth_rewards: Option<&[f64]>,
        telemetry: &[Option<(Telemetry, Option<bool>)>],
    ) -> Result<()> {
        self.agent_rewards.clear();
        self.agent_rewards.extend(
            telemetry
                .iter()
                .map(|entry| entry.as_ref().and_then(|(t, _)| t.reward)),
        );
        self.metrics
            .record_tick(tick, events, truth_rewards, &self.agent_rewards)
    }

    /// Hands the pending rows and the summary to the writer thread (which writes them once
    /// `mcap`, `run.mcap`'s flush, is done), waiting only if it lags [`WRITER_BACKLOG`]
    /// flushes behind; an error the writer stopped on earlier.
    pub fn flush(&mut self, wall_secs: f64, mcap: Option<McapFlush>) -> Result<()> {
        self.summary.metrics = Some(self.metrics.summary());
        self.set_wall_secs(wall_secs);
        let capacity = self.pending.capacity();
        let ticks = std::mem::replace(&mut self.pending, self.writer.buffer(capacity));
        let capacity = self.telemetry_pending.capacity();
        let telemetry =
            std::mem::replace(&mut self.telemetry_pending, self.writer.buffer(capacity));
        self.writer.send(WriteJob::Flush {
            ticks,
            telemetry,
            summary: Box::new(self.summary.clone()),
            mcap,
        })
    }

    /// Flushes everything and writes the final summary with `status` (and `error`), then
    /// waits for the writer thread to have written it all and synced `ticks.csv`.
    pub fn finish(
        &mut self,
        status: RunStatus,
        error: Option<String>,
        wall_secs: f64,
    ) -> Result<()> {
        self.summary.status = status;
        self.summary.error = error;
        self.flush(wall_secs, None)?;
        self.summary.metrics = Some(self.metrics.finish()?);
        self.writer
            .send(WriteJob::Summary(Box::new(self.summary.clone())))?;
        self.writer.join()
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
