//! The stages of `arena paper` for one seed: test 1 (DQN, every agent records its history) →
//! one `train-lstm` per robot on its own test-1 history → tests 2–4 with LSTM anticipation.
//! Each stage is real processes (a server and one agent per robot, or `train-lstm`); whether a
//! stage is complete is read from its records alone.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use arena_core::{derive_seed, SeedPurpose};
use arena_records::{LstmOutcome, PaperPlan, RunStatus, RunSummary, LOSSES_FILE_SUFFIX};
use arena_transport::ConnectArgs;

use super::scheduler::Stages;
use crate::config::ServerConfig;
use crate::run::{self, AgentLaunch, RunOptions};

/// How this module derives its seeds, as recorded in `paper.json`'s choices.
pub const SEEDS_CHOICE: &str =
    "every seed from arena_core::derive_seed(parent, purpose, index): world seed of a test = \
     derive_seed(seed, World, draws) (tests 1-3: draws 1, common random numbers; test 4: 4, a \
     replicate); agent k's = derive_seed(world seed, Agent, k) \
     (run::agent_seed); robot k's train-lstm = derive_seed(seed, Lstm, k)";

/// One stage of the protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Task {
    /// Test `test` (an index into the plan's tests) of seed `seed`.
    Run {
        /// Seed.
        seed: u64,
        /// Index into [`PaperPlan::tests`].
        test: usize,
    },
    /// The LSTM of robot `robot`, trained on its history of the seed's first test.
    Lstm {
        /// Seed.
        seed: u64,
        /// Robot.
        robot: usize,
    },
}

/// The protocol's stages in one output directory.
pub struct Paper {
    /// The plan (as in `paper.json`).
    pub plan: PaperPlan,
    /// The output directory.
    pub out: PathBuf,
    /// Base server configuration (seed and lengths are set per stage).
    pub config: ServerConfig,
    /// How agents and trainings are started.
    pub agents: AgentLaunch,
    /// Robots per run.
    pub robots: usize,
}

impl Paper {
    /// Every task of the plan, in a good start order (per seed: test 1, the LSTMs, the rest).
    pub fn tasks(&self) -> Vec<Task> {
        let mut tasks = Vec::new();
        for &seed in &self.plan.seeds {
            tasks.push(Task::Run { seed, test: 0 });
            tasks.extend((0..self.robots).map(|robot| Task::Lstm { seed, robot }));
            tasks.extend((1..self.plan.tests.len()).map(|test| Task::Run { seed, test }));
        }
        tasks
    }

    fn seed_dir(&self, seed: u64) -> PathBuf {
        self.out.join(format!("seed_{seed}"))
    }

    /// The run directory of test `test` of seed `seed`.
    pub fn run_dir(&self, seed: u64, test: usize) -> PathBuf {
        self.seed_dir(seed).join(&self.plan.tests[test].name)
    }

    /// The LSTM model file of robot `robot` of seed `seed`; its outcome is
    /// `model.with_extension("json")`.
    pub fn model_path(&self, seed: u64, robot: usize) -> PathBuf {
        self.seed_dir(seed)
            .join("lstm")
            .join(format!("robot_{robot}.safetensors"))
    }

    fn execute_run(
        &self,
        seed: u64,
        test: usize,
        progress: &Arc<AtomicU64>,
        cancel: &Arc<AtomicBool>,
    ) -> Result<()> {
        let dir = self.run_dir(seed, test);
        if dir.exists() {
            // An unfinished run (killed, failed): start it again from scratch.
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("cannot clear {}", dir.display()))?;
        }
        let plan_test = &self.plan.tests[test];
        let mut config = self.config.clone();
        config.sim.seed = derive_seed(seed, SeedPurpose::World, u64::from(plan_test.draws));
        config.run.ticks = self.plan.ticks;
        config.run.segment_ticks = self.plan.segment_ticks;
        config.run.window_start_tick = self.plan.window_start_tick;
        let mut agent_args: Vec<String> = vec![
            "--policy".into(),
            "dqn".into(),
            "--turn-radps".into(),
            self.plan.turn_radps.to_string(),
        ];
        if plan_test.anticipation {
            let model = self
                .seed_dir(seed)
                .join("lstm")
                .join("robot_{robot}.safetensors");
            agent_args.extend([
                "--anticipation".into(),
                "lstm".into(),
                "--model".into(),
                model.display().to_string(),
            ]);
            if let Some(metric) = &plan_test.metric {
                agent_args.extend(["--metric".into(), metric.clone()]);
            }
        } else {
            agent_args.extend(["--record".into(), "{run}/robot_{robot}/history.csv".into()]);
        }
        let outcome = run::run(
            RunOptions {
                config,
                connect: ConnectArgs {
                    prefix: arena_protocol::keys::DEFAULT_PREFIX.into(),
                    ..ConnectArgs::default()
                },
                out_dir: Some(dir.clone()),
                agents: self.agents.clone(),
                agent_args,
                progress_bar: false,
                progress: Some(progress.clone()),
            },
            cancel.clone(),
        )?;
        progress.store(self.plan.ticks, Ordering::Relaxed);
        if outcome.summary.status != RunStatus::Completed {
            bail!(
                "{} ended {} after {} ticks",
                dir.display(),
                outcome.summary.status,
                outcome.summary.ticks_completed
            );
        }
        Ok(())
    }

    fn execute_lstm(&self, seed: u64, robot: usize, progress: &AtomicU64) -> Result<()> {
        let history = self
            .run_dir(seed, 0)
            .join(format!("robot_{robot}/history.csv"));
        let model = self.model_path(seed, robot);
        std::fs::create_dir_all(model.parent().expect("model path has a parent"))?;
        let losses = PathBuf::from(format!("{}{LOSSES_FILE_SUFFIX}", model.display()));
        let outcome_path = model.with_extension("json");
        for stale in [&losses, &outcome_path] {
            let _ = std::fs::remove_file(stale);
        }
        let lstm = &self.plan.lstm;
        let mut command = self.agents.train_command(robot);
        command
            .arg("--data")
            .arg(&history)
            .arg("--out")
            .arg(&model)
            .args([
                "--epochs",
                &lstm.epochs.to_string(),
                "--batch-size",
                &lstm.batch_size.to_string(),
            ])
            .args([
                "--lr",
                &lstm.lr.to_string(),
                "--weight-decay",
                &lstm.weight_decay.to_string(),
            ])
            .args([
                "--val-fraction",
                &lstm.val_fraction.to_string(),
                "--seed",
                &derive_seed(seed, SeedPurpose::Lstm, robot as u64).to_string(),
            ])
            .arg("--quiet");
        if let Some(patience) = lstm.early_stopping {
            command.args(["--early-stopping", &patience.to_string()]);
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .context("cannot start train-lstm")?;
        let weight = self.weight(Task::Lstm { seed, robot });
        let status = loop {
            if let Some(status) = child.try_wait()? {
                break status;
            }
            // The loss CSV gets one line per epoch: progress without any protocol.
            let epochs = std::fs::read_to_string(&losses)
                .map(|t| t.lines().count().saturating_sub(1))
                .unwrap_or(0);
            progress.store(
                weight * epochs as u64 / lstm.epochs.max(1) as u64,
                Ordering::Relaxed,
            );
            std::thread::sleep(Duration::from_millis(200));
        };
        let output = child.wait_with_output()?;
        if !status.success() {
            bail!(
                "train-lstm for robot {robot} failed ({status}): {}",
                String::from_utf8_lossy(&output.stderr).trim()
            );
        }
        // The trainer's own record of what it did; nothing is read from its human output.
        let outcome: LstmOutcome = arena_records::read_json(&outcome_path)
            .context("train-lstm exited without its outcome record")?;
        tracing::info!(
            "seed {seed}: LSTM of robot {robot}: test RMSE {:?} m",
            outcome.test_rmse_m
        );
        progress.store(weight, Ordering::Relaxed);
        Ok(())
    }
}

/// The wall time recorded in a completed run's `summary.json` of `ticks` ticks, else `None`
/// (missing, still running, failed, stopped, shorter, or unreadable — all mean "run it again").
pub fn completed_run(dir: &Path, ticks: u64) -> Option<f64> {
    let summary: RunSummary = arena_records::read_json(&dir.join("summary.json")).ok()?;
    (summary.status == RunStatus::Completed && summary.ticks_completed == ticks)
        .then_some(summary.wall_secs)
}

/// The wall time of a finished LSTM training: the model and its outcome record both exist and
/// the outcome reads; else `None`.
pub fn completed_lstm(model: &Path) -> Option<f64> {
    let outcome: LstmOutcome = arena_records::read_json(&model.with_extension("json")).ok()?;
    model.is_file().then_some(outcome.wall_secs)
}

impl Stages for Paper {
    type Task = Task;

    fn deps(&self, task: Task) -> Vec<Task> {
        match task {
            Task::Run { test: 0, .. } => vec![],
            Task::Lstm { seed, .. } => vec![Task::Run { seed, test: 0 }],
            Task::Run { seed, .. } => (0..self.robots)
                .map(|robot| Task::Lstm { seed, robot })
                .collect(),
        }
    }

    fn label(&self, task: Task) -> (u64, String) {
        match task {
            Task::Run { seed, test } => (seed, self.plan.tests[test].name.clone()),
            Task::Lstm { seed, robot } => (seed, format!("lstm_robot_{robot}")),
        }
    }

    /// Ticks; an LSTM training weighs about what it costs relative to a run at the paper's
    /// sizes.
    fn weight(&self, task: Task) -> u64 {
        match task {
            Task::Run { .. } => self.plan.ticks,
            Task::Lstm { .. } => self.plan.ticks * self.plan.lstm.epochs as u64 / 5,
        }
    }

    fn finished(&self, task: Task) -> Option<f64> {
        match task {
            Task::Run { seed, test } => completed_run(&self.run_dir(seed, test), self.plan.ticks),
            Task::Lstm { seed, robot } => completed_lstm(&self.model_path(seed, robot)),
        }
    }

    fn execute(
        &self,
        task: Task,
        progress: &Arc<AtomicU64>,
        cancel: &Arc<AtomicBool>,
    ) -> Result<()> {
        match task {
            Task::Run { seed, test } => self.execute_run(seed, test, progress, cancel),
            Task::Lstm { seed, robot } => self.execute_lstm(seed, robot, progress),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_records::{write_json_atomic, AgentLanguage, LstmSettings};

    #[test]
    fn only_a_completed_run_of_the_planned_length_is_finished() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(completed_run(dir.path(), 100), None, "no summary yet");
        let mut summary = RunSummary::new(1, 2, 100, "lockstep");
        summary.ticks_completed = 40;
        summary.wall_secs = 3.0;
        let path = dir.path().join("summary.json");
        write_json_atomic(&path, &summary).unwrap();
        assert_eq!(completed_run(dir.path(), 100), None, "half-written: redo");
        summary.status = RunStatus::Completed;
        write_json_atomic(&path, &summary).unwrap();
        assert_eq!(completed_run(dir.path(), 100), None, "shorter than planned");
        summary.ticks_completed = 100;
        write_json_atomic(&path, &summary).unwrap();
        assert_eq!(completed_run(dir.path(), 100), Some(3.0));
        std::fs::write(&path, "{\"status\": \"completed\"").unwrap();
        assert_eq!(completed_run(dir.path(), 100), None, "torn file: redo");
    }

    #[test]
    fn an_lstm_is_finished_only_with_its_model_and_outcome() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("robot_0.safetensors");
        assert_eq!(completed_lstm(&model), None);
        std::fs::write(&model, b"weights").unwrap();
        assert_eq!(completed_lstm(&model), None, "model without outcome: redo");
        let outcome = LstmOutcome {
            schema_version: arena_records::SCHEMA_VERSION,
            language: AgentLanguage::Rust,
            data: vec!["history.csv".into()],
            settings: LstmSettings::default(),
            seed: 0,
            train_samples: 8,
            val_samples: 2,
            epochs_run: 50,
            test_rmse_m: Some(0.03),
            baseline_rmse_m: Some(0.05),
            wall_secs: 12.5,
        };
        write_json_atomic(&model.with_extension("json"), &outcome).unwrap();
        assert_eq!(completed_lstm(&model), Some(12.5));
    }
}
