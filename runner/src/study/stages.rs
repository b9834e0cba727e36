//! The stages of a study for one seed: each baseline run (DQN, every agent recording its
//! history when a variant needs LSTMs trained on it) → one `train-lstm` per robot and kind of
//! LSTM inputs on its own history of that baseline → the variants' runs. Each stage is real
//! processes (a server and one agent per robot, or `train-lstm`); whether a stage is complete
//! is read from its records alone.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use arena_core::{derive_seed, SeedPurpose};
use arena_records::{
    lstm_dir_name, LstmOutcome, RunStatus, RunSummary, StudyPlan, LOSSES_FILE_SUFFIX,
};
use arena_transport::ConnectArgs;

use super::scheduler::Stages;
use crate::run::{self, AgentKind, AgentLaunch, RunOptions};
use arena_server::config::ServerConfig;

/// How this module derives its seeds, as recorded in `study.json`'s choices.
pub const SEEDS_CHOICE: &str =
    "every seed from arena_core::derive_seed(parent, purpose, index): world seed of a variant's \
     run = derive_seed(seed, World, draws) (variants of equal draws — by default all, 1 — share \
     it: common random numbers; the paper's test 4 has draws 4, a replicate); agent k's = \
     derive_seed(world seed, Agent, k) (run::agent_seed); robot k's train-lstm = \
     derive_seed(seed, Lstm, k)";

/// One stage of the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Task {
    /// Variant `variant` (an index into the plan's variants) on seed `seed`.
    Run {
        /// Seed.
        seed: u64,
        /// Index into [`StudyPlan::variants`].
        variant: usize,
    },
    /// The LSTM of robot `robot`, trained on its history of baseline `baseline` (an index into
    /// the plan's variants) of seed `seed`, with inputs `action` (else `observed`).
    Lstm {
        /// Seed.
        seed: u64,
        /// Index of the baseline variant.
        baseline: usize,
        /// Action-conditioned inputs.
        action: bool,
        /// Robot.
        robot: usize,
    },
}

/// The study's stages in one output directory.
pub struct Study {
    /// The plan (as in `study.json`).
    pub plan: StudyPlan,
    /// The output directory.
    pub out: PathBuf,
    /// Base server configuration (seed and lengths are set per stage, variants add theirs).
    pub config: ServerConfig,
    /// How agents and trainings are started (the kind is set per variant).
    pub agents: AgentLaunch,
    /// Robots per run.
    pub robots: usize,
    /// Every run under the secure profile ([`RunOptions::secure`]).
    pub secure: bool,
    /// Each run's INFO log on the terminal too (it always goes to its `server.log`).
    pub verbose: bool,
}

fn inputs_name(action: bool) -> &'static str {
    if action {
        "action"
    } else {
        "observed"
    }
}

impl Study {
    /// The LSTM kinds (baseline index, action inputs) that variant `variant` needs.
    fn lstm_of(&self, variant: usize) -> Option<(usize, bool)> {
        let v = &self.plan.variants[variant];
        if !v.uses_lstm() {
            return None;
        }
        let base = self.variant_index(v.baseline.as_deref()?)?;
        Some((base, v.lstm_inputs.as_deref() == Some("action")))
    }

    fn variant_index(&self, name: &str) -> Option<usize> {
        self.plan.variants.iter().position(|v| v.name == name)
    }

    /// The robot count of `variant`'s runs: its world's `sim.robot_count`, else the study's.
    pub(crate) fn robots_of(&self, variant: usize) -> usize {
        self.plan.variants[variant]
            .world
            .get("sim.robot_count")
            .and_then(|n| n.parse().ok())
            .unwrap_or(self.robots)
    }

    /// Whether the agents of `variant`'s run on `seed` record their history (some variant of
    /// that seed trains LSTMs on it).
    fn records_history(&self, variant: usize, seed: u64) -> bool {
        (0..self.plan.variants.len()).any(|i| {
            self.plan.variants[i].seeds.contains(&seed)
                && self.lstm_of(i).is_some_and(|(b, _)| b == variant)
        })
    }

    /// Every task of the plan, in the order stages start when they are ready: variant by
    /// variant in the study file's order, seed by seed, each preceded by what it needs (its
    /// baseline's run, its LSTMs). The study file's order is therefore its priority: with
    /// `--jobs` workers, the first variants are complete on every seed before the last ones
    /// start, so an interrupted study has whole comparisons rather than whole seeds.
    pub fn tasks(&self) -> Vec<Task> {
        let mut tasks = Vec::new();
        for (variant, v) in self.plan.variants.iter().enumerate() {
            for &seed in &v.seeds {
                self.push_with_deps(Task::Run { seed, variant }, &mut tasks);
            }
        }
        tasks
    }

    fn push_with_deps(&self, task: Task, tasks: &mut Vec<Task>) {
        if tasks.contains(&task) {
            return;
        }
        for dep in self.deps(task) {
            self.push_with_deps(dep, tasks);
        }
        tasks.push(task);
    }

    fn seed_dir(&self, seed: u64) -> PathBuf {
        self.out.join(format!("seed_{seed}"))
    }

    /// The run directory of variant `variant` on seed `seed`.
    pub fn run_dir(&self, seed: u64, variant: usize) -> PathBuf {
        self.seed_dir(seed).join(&self.plan.variants[variant].name)
    }

    fn lstm_dir(&self, seed: u64, baseline: usize, action: bool) -> PathBuf {
        self.seed_dir(seed).join(lstm_dir_name(
            &self.plan.variants[baseline].name,
            inputs_name(action),
        ))
    }

    /// The LSTM model file of robot `robot` trained on `baseline`'s history of seed `seed`;
    /// its outcome is `model.with_extension("json")`.
    pub fn model_path(&self, seed: u64, baseline: usize, action: bool, robot: usize) -> PathBuf {
        self.lstm_dir(seed, baseline, action)
            .join(format!("robot_{robot}.safetensors"))
    }

    fn launch(&self, variant: usize) -> Result<AgentLaunch> {
        let name = &self.plan.variants[variant].agents;
        let kind = AgentKind::parse(name).with_context(|| format!("unknown agents {name:?}"))?;
        Ok(AgentLaunch {
            kind,
            ..self.agents.clone()
        })
    }

    fn execute_run(
        &self,
        seed: u64,
        variant: usize,
        progress: &Arc<AtomicU64>,
        cancel: &Arc<AtomicBool>,
    ) -> Result<()> {
        let dir = self.run_dir(seed, variant);
        if dir.exists() {
            // An unfinished run (killed, failed): start it again from scratch.
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("cannot clear {}", dir.display()))?;
        }
        let v = &self.plan.variants[variant];
        let assignments: Vec<String> = v.world.iter().map(|(k, x)| format!("{k}={x}")).collect();
        let mut config = arena_server::overrides::apply(&self.config, &assignments)?;
        config.sim.seed = derive_seed(seed, SeedPurpose::World, u64::from(v.draws));
        config.run.ticks = self.plan.ticks;
        config.run.segment_ticks = self.plan.segment_ticks;
        config.run.window_start_tick = self.plan.window_start_tick;
        let mut agent_args = v.agent_args();
        if let Some((baseline, action)) = self.lstm_of(variant) {
            let model = self
                .lstm_dir(seed, baseline, action)
                .join("robot_{robot}.safetensors");
            agent_args.extend(["--model".into(), model.display().to_string()]);
        }
        if self.records_history(variant, seed) {
            agent_args.extend(["--record".into(), "{run}/robot_{robot}/history.csv".into()]);
        }
        // The run's INFO log goes to its directory (and to the terminal with --verbose).
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let log = crate::log::to_file(&dir.join(crate::log::SERVER_LOG), self.verbose)?;
        let outcome = tracing::dispatcher::with_default(&log, || {
            run::run(
                RunOptions {
                    config,
                    connect: ConnectArgs {
                        prefix: arena_protocol::keys::DEFAULT_PREFIX.into(),
                        ..ConnectArgs::default()
                    },
                    out_dir: dir.clone(),
                    agents: self.launch(variant)?,
                    agent_args,
                    progress_bar: false,
                    progress: Some(progress.clone()),
                    view: None,
                    secure: self.secure,
                    ros2: None,
                    foxglove: None,
                    agents_per_process: 1,
                },
                cancel.clone(),
            )
        })?;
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

    fn execute_lstm(&self, task: Task, progress: &AtomicU64) -> Result<()> {
        let Task::Lstm {
            seed,
            baseline,
            action,
            robot,
        } = task
        else {
            bail!("not an LSTM task");
        };
        let history = self
            .run_dir(seed, baseline)
            .join(format!("robot_{robot}/history.csv"));
        let model = self.model_path(seed, baseline, action, robot);
        std::fs::create_dir_all(model.parent().expect("model path has a parent"))?;
        let losses = PathBuf::from(format!("{}{LOSSES_FILE_SUFFIX}", model.display()));
        let outcome_path = model.with_extension("json");
        for stale in [&losses, &outcome_path] {
            let _ = std::fs::remove_file(stale);
        }
        let lstm = &self.plan.lstm;
        // The baseline's language trains its LSTMs.
        let mut command = self.launch(baseline)?.train_command(robot);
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
        if action {
            command.args(["--inputs", "action"]);
        }
        if let Some(patience) = lstm.early_stopping {
            command.args(["--early-stopping", &patience.to_string()]);
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .context("cannot start train-lstm")?;
        let weight = self.weight(task);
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
            "seed {seed}: LSTM of robot {robot} on {}: test RMSE {:?} m",
            self.plan.variants[baseline].name,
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

impl Stages for Study {
    type Task = Task;

    fn deps(&self, task: Task) -> Vec<Task> {
        match task {
            Task::Lstm { seed, baseline, .. } => vec![Task::Run {
                seed,
                variant: baseline,
            }],
            Task::Run { seed, variant } => {
                let v = &self.plan.variants[variant];
                match (self.lstm_of(variant), v.baseline.as_deref()) {
                    (Some((baseline, action)), _) => (0..self.robots_of(baseline))
                        .map(|robot| Task::Lstm {
                            seed,
                            baseline,
                            action,
                            robot,
                        })
                        .collect(),
                    // A comparison needs no order; running the baseline first keeps a
                    // partial study's comparisons complete.
                    (None, Some(name)) => self
                        .variant_index(name)
                        .map(|b| vec![Task::Run { seed, variant: b }])
                        .unwrap_or_default(),
                    (None, None) => vec![],
                }
            }
        }
    }

    fn label(&self, task: Task) -> (u64, String) {
        match task {
            Task::Run { seed, variant } => (seed, self.plan.variants[variant].name.clone()),
            Task::Lstm {
                seed,
                baseline,
                action,
                robot,
            } => (
                seed,
                format!(
                    "lstm_{}_{}_robot_{robot}",
                    self.plan.variants[baseline].name,
                    inputs_name(action)
                ),
            ),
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
            Task::Run { seed, variant } => {
                completed_run(&self.run_dir(seed, variant), self.plan.ticks)
            }
            Task::Lstm {
                seed,
                baseline,
                action,
                robot,
            } => completed_lstm(&self.model_path(seed, baseline, action, robot)),
        }
    }

    fn execute(
        &self,
        task: Task,
        progress: &Arc<AtomicU64>,
        cancel: &Arc<AtomicBool>,
    ) -> Result<()> {
        match task {
            Task::Run { seed, variant } => self.execute_run(seed, variant, progress, cancel),
            Task::Lstm { .. } => self.execute_lstm(task, progress),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_records::{write_json_atomic, AgentLanguage, LstmSettings};

    #[test]
    fn stages_start_variant_by_variant_each_after_what_it_needs() {
        let mut opts = crate::study::plan::tests::options(crate::study::PAPER_STUDY, false);
        opts.seeds = Some(2);
        let study = Study {
            plan: crate::study::plan(&opts).unwrap(),
            out: PathBuf::from("/nonexistent"),
            config: ServerConfig::default(),
            agents: opts.agents.clone(),
            robots: 2,
            secure: false,
            verbose: false,
        };
        let lstm = |seed, robot| Task::Lstm {
            seed,
            baseline: 0,
            action: false,
            robot,
        };
        let run = |seed, variant| Task::Run { seed, variant };
        assert_eq!(
            study.tasks(),
            [
                run(0, 0),
                run(1, 0),
                lstm(0, 0),
                lstm(0, 1),
                run(0, 1),
                lstm(1, 0),
                lstm(1, 1),
                run(1, 1),
                run(0, 2),
                run(1, 2),
                run(0, 3),
                run(1, 3),
            ]
        );
        assert_eq!(study.deps(run(1, 2)), [lstm(1, 0), lstm(1, 1)]);
        assert_eq!(study.deps(lstm(1, 1)), [run(1, 0)]);
        assert!(study.deps(run(0, 0)).is_empty());
        assert_eq!(study.label(lstm(1, 1)).1, "lstm_test1_observed_robot_1");
    }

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
