//! `arena paper`: the paper's protocol (Table 1) for one or more seeds, in one command.
//!
//! Per seed: test 1 (DQN, no anticipation, every agent records its history) → one LSTM per robot
//! trained on its own test-1 history → tests 2 (Manhattan), 3 and 4 (squared Euclidean, twice for
//! repeatability) with LSTM anticipation. Stages run in parallel up to `--jobs`, each as real
//! processes (a server and one agent per robot, or `train-lstm`). The protocol is written to
//! `DIR/paper.json` first; a stage whose records are complete is not run again, so the command
//! can be re-run on the same directory to resume. Stage timings go to `DIR/stages.json`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use arena_transport::ConnectArgs;
use serde::{Deserialize, Serialize};

use crate::config::ServerConfig;
use crate::records::write_json_atomic;
use crate::run::{self, AgentLaunch, RunOptions};

/// One test of the protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestPlan {
    /// `test1` … `test4`.
    pub name: String,
    /// With LSTM anticipation.
    pub anticipation: bool,
    /// Distance of the anticipation term.
    pub metric: Option<String>,
}

/// LSTM training of the protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LstmPlan {
    /// Epochs (the paper's 50).
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Chronological validation fraction.
    pub val_fraction: f64,
    /// Early-stopping patience (never by default: the paper trains 50 epochs).
    pub early_stopping: Option<usize>,
}

/// A choice the paper leaves open, with the value used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    /// What is chosen.
    pub item: String,
    /// The value used here.
    pub value: String,
}

/// `DIR/paper.json`: the whole protocol, written before anything runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PaperPlan {
    /// The command line that wrote this plan.
    #[serde(default)]
    pub command: String,
    /// Seeds (each changes spawn poses, lidar noise and agents' random draws).
    pub seeds: Vec<u64>,
    /// Ticks per test.
    pub ticks: u64,
    /// Ticks per metrics segment.
    pub segment_ticks: u64,
    /// First tick of the late-run collision window.
    pub window_start_tick: u64,
    /// A small version of the protocol (not the paper's length).
    pub quick: bool,
    /// Agents' language.
    pub agents: String,
    /// Turn rate of the agents' turning actions in rad/s (the paper's 0.15).
    #[serde(default = "paper_turn_radps")]
    pub turn_radps: f64,
    /// LSTM training.
    pub lstm: LstmPlan,
    /// The four tests.
    pub tests: Vec<TestPlan>,
    /// Software versions.
    pub versions: BTreeMap<String, serde_json::Value>,
    /// Every choice the paper leaves open (DESIGN §2), with the value used.
    pub choices: Vec<Choice>,
}

fn paper_turn_radps() -> f64 {
    arena_core::TURN_RADPS
}

/// What `arena paper` was asked for.
pub struct PaperOptions {
    /// Turn rate of the agents' turning actions in rad/s (the paper's 0.15).
    pub turn_radps: f64,
    /// Number of seeds (0, 1, …, n−1).
    pub seeds: u64,
    /// Ticks per test; default 100 000 (20 000 with `quick`).
    pub ticks: Option<u64>,
    /// Small version.
    pub quick: bool,
    /// LSTM epochs; default 50 (5 with `quick`).
    pub epochs: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// Stages run at once.
    pub jobs: usize,
    /// How agents (and LSTM trainings) are started.
    pub agents: AgentLaunch,
    /// Base server configuration (seed and lengths are set per stage).
    pub config: ServerConfig,
    /// Draw the progress bar.
    pub progress_bar: bool,
}

/// The paper's four tests.
pub fn paper_tests() -> Vec<TestPlan> {
    let test = |n: u32, metric: Option<&str>| TestPlan {
        name: format!("test{n}"),
        anticipation: metric.is_some(),
        metric: metric.map(str::to_string),
    };
    vec![
        test(1, None),
        test(2, Some("manhattan")),
        test(3, Some("squared_euclidean")),
        test(4, Some("squared_euclidean")),
    ]
}

fn choices(plan_ticks: u64, config: &ServerConfig, turn_radps: f64) -> Vec<Choice> {
    let c = |item: &str, value: String| Choice {
        item: item.to_string(),
        value,
    };
    let sim = &config.sim;
    vec![
        c("DQN optimizer", "Adam, lr 0.0075, betas (0.9, 0.999), eps 1e-8, no weight decay".into()),
        c("replay buffer / batch / warm-up", "10 000 transitions, batch 32, one update per tick after 1 000 transitions".into()),
        c("target network", "synced every 1 000 train steps".into()),
        c("DQN loss", "MSE on the taken action's Q".into()),
        c("DQN initialisation", "PyTorch default (Kaiming-uniform a = √5), seeded".into()),
        c("reward timing", "R_t of action a_{t-1} from the frontal minimum of observation t".into()),
        c("Cr timing", "Cr_t from the LSTM's prediction at t of the positions at t+1, in the transition (s_{t-1}, a_{t-1}, R_t, Cr_t, s_t); 0 until 20 ticks of history".into()),
        c("Cr weight k", "1".into()),
        c("state normalisation", "speed / 0.25 m/s, distances / 3.5 m, x and y / 2.5 m, θ / π".into()),
        c("frontal zones", "−70°..+70° split into thirds by ray angle (47 rays each)".into()),
        c("pose order", "self first, then the nearest other robot".into()),
        c("self-identification", "odometry tracking, bootstrapped at the first tick by matching the scan against the known walls".into()),
        c("actions", format!("0.25 m/s with turn rates [−{turn_radps}, 0, +{turn_radps}] rad/s{}", if turn_radps == arena_core::TURN_RADPS { " (the paper's)" } else { " — NOT the paper's 0.15" })),
        c("reflex", format!("frontal minimum < {} m at {} Hz: stop {} s, then turn on the spot at {} rad/s until clear", sim.reflex_threshold_m, sim.lidar_hz, sim.reflex_stop_secs, sim.reflex_turn_rate_radps)),
        c("lidar", format!("{} rays, {}–{} m, Gaussian noise σ = {} m, readings clamped to the range", sim.lidar_rays, sim.lidar_range_min_m, sim.lidar_range_max_m, sim.lidar_noise_std_m)),
        c("physics", format!("rapier2d dynamic bodies, {} substeps per second", sim.physics_hz)),
        c("LSTM data", format!("each robot's own test-1 history of the same seed ({plan_ticks} points; the paper used > 130 000)")),
        c("LSTM split and statistics", "chronological 80/20; inputs and targets standardised with the training split's mean and population std".into()),
        c("LSTM dropout masks", "seeded ChaCha8 (cannot match PyTorch's)".into()),
        c("seeds", "world seed = 10·seed + test number; agent k's seed derived from it (run::agent_seed)".into()),
        c("collisions", "reflex triggers caused by the other robot, counted at onset".into()),
        c("optimum segment", "fewest collisions R1+R2; ties go to the earliest segment".into()),
        c("reward statistics", "agent-reported rewards, population standard deviation".into()),
    ]
}

/// One stage's record in `stages.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageRecord {
    /// Seed.
    pub seed: u64,
    /// `test1`…`test4`, `lstm_robot_<k>`.
    pub stage: String,
    /// `done`, `failed`, `skipped` (a dependency failed).
    pub status: String,
    /// Wall time of the stage (of the run that produced it, if resumed).
    pub wall_secs: f64,
    /// Why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Task {
    Run { seed: u64, test: usize },
    Lstm { seed: u64, robot: usize },
}

impl Task {
    fn stage(&self, plan: &PaperPlan) -> String {
        match self {
            Task::Run { test, .. } => plan.tests[*test].name.clone(),
            Task::Lstm { robot, .. } => format!("lstm_robot_{robot}"),
        }
    }
    fn seed(&self) -> u64 {
        match self {
            Task::Run { seed, .. } | Task::Lstm { seed, .. } => *seed,
        }
    }
}

struct Paper {
    plan: PaperPlan,
    out: PathBuf,
    config: ServerConfig,
    agents: AgentLaunch,
    robots: usize,
    stages: Mutex<Vec<StageRecord>>,
}

impl Paper {
    fn seed_dir(&self, seed: u64) -> PathBuf {
        self.out.join(format!("seed_{seed}"))
    }
    fn run_dir(&self, seed: u64, test: usize) -> PathBuf {
        self.seed_dir(seed).join(&self.plan.tests[test].name)
    }
    fn model_path(&self, seed: u64, robot: usize) -> PathBuf {
        self.seed_dir(seed)
            .join("lstm")
            .join(format!("robot_{robot}.safetensors"))
    }

    fn deps(&self, task: Task) -> Vec<Task> {
        match task {
            Task::Run { test: 0, .. } => vec![],
            Task::Lstm { seed, .. } => vec![Task::Run { seed, test: 0 }],
            Task::Run { seed, .. } => (0..self.robots)
                .map(|robot| Task::Lstm { seed, robot })
                .collect(),
        }
    }

    /// Work units of a task, for the progress bar (ticks; an LSTM training weighs about what it
    /// costs relative to a run at the paper's sizes).
    fn weight(&self, task: Task) -> u64 {
        match task {
            Task::Run { .. } => self.plan.ticks,
            Task::Lstm { .. } => self.plan.ticks * self.plan.lstm.epochs as u64 / 5,
        }
    }

    /// The wall time of a finished stage from its own records, or None if it must run.
    fn finished(&self, task: Task) -> Option<f64> {
        match task {
            Task::Run { seed, test } => {
                let text =
                    std::fs::read_to_string(self.run_dir(seed, test).join("summary.json")).ok()?;
                let s: serde_json::Value = serde_json::from_str(&text).ok()?;
                (s["status"] == "completed" && s["ticks_completed"] == self.plan.ticks)
                    .then(|| s["wall_secs"].as_f64().unwrap_or(0.0))
            }
            Task::Lstm { seed, robot } => {
                let model = self.model_path(seed, robot);
                let text = std::fs::read_to_string(model.with_extension("json")).ok()?;
                let r: serde_json::Value = serde_json::from_str(&text).ok()?;
                model
                    .is_file()
                    .then(|| r["wall_secs"].as_f64().unwrap_or(0.0))
            }
        }
    }

    fn record(&self, record: StageRecord) -> Result<()> {
        let mut stages = self
            .stages
            .lock()
            .map_err(|_| anyhow!("stage list poisoned"))?;
        stages.retain(|r| !(r.seed == record.seed && r.stage == record.stage));
        stages.push(record);
        stages.sort_by(|a, b| (a.seed, &a.stage).cmp(&(b.seed, &b.stage)));
        write_json_atomic(&self.out.join("stages.json"), &*stages)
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
        config.sim.seed = seed * 10 + test as u64 + 1;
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
        if outcome.summary.status != "completed" {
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
        let losses = PathBuf::from(format!("{}.losses.csv", model.display()));
        let _ = std::fs::remove_file(&losses);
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
                &(seed * 10 + robot as u64).to_string(),
            ])
            .arg("--quiet");
        if let Some(patience) = lstm.early_stopping {
            command.args(["--early-stopping", &patience.to_string()]);
        }
        let started = Instant::now();
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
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
        let stdout = String::from_utf8_lossy(&output.stdout);
        if !status.success() {
            bail!(
                "train-lstm for robot {robot} failed ({status}): {}",
                String::from_utf8_lossy(&output.stderr).trim()
            );
        }
        let number_after = |label: &str| -> Option<f64> {
            let at = stdout.find(label)? + label.len();
            stdout[at..]
                .split_whitespace()
                .next()?
                .trim_end_matches(['m', ')'])
                .parse()
                .ok()
        };
        let summary = serde_json::json!({
            "test_rmse_m": number_after("test RMSE"),
            "baseline_rmse_m": number_after("constant-velocity baseline"),
            "samples": number_after("trained on").map(|n| n as u64),
            "epochs": lstm.epochs,
            "wall_secs": started.elapsed().as_secs_f64(),
        });
        write_json_atomic(&model.with_extension("json"), &summary)?;
        progress.store(weight, Ordering::Relaxed);
        Ok(())
    }
}

/// The plan `opts` asks for.
pub fn plan(opts: &PaperOptions) -> PaperPlan {
    let ticks = opts
        .ticks
        .unwrap_or(if opts.quick { 20_000 } else { 100_000 });
    let paper_length = ticks == 100_000;
    let mut versions = BTreeMap::new();
    versions.insert(
        "arena".to_string(),
        serde_json::json!(env!("CARGO_PKG_VERSION")),
    );
    versions.insert(
        "commit".to_string(),
        serde_json::json!(env!("ARENA_GIT_COMMIT")),
    );
    versions.insert(
        "protocol".to_string(),
        serde_json::json!(arena_protocol::PROTOCOL_VERSION),
    );
    versions.insert(
        "zenoh".to_string(),
        serde_json::json!(env!("ARENA_ZENOH_VERSION")),
    );
    versions.insert(
        "rapier2d".to_string(),
        serde_json::json!(env!("ARENA_RAPIER_VERSION")),
    );
    PaperPlan {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        seeds: (0..opts.seeds).collect(),
        ticks,
        // The paper's 10 segments and its 40 % window, at any length.
        segment_ticks: if paper_length {
            10_000
        } else {
            (ticks / 10).max(1)
        },
        window_start_tick: if paper_length { 40_000 } else { ticks * 2 / 5 },
        quick: opts.quick,
        agents: opts.agents.kind.as_str().to_string(),
        turn_radps: opts.turn_radps,
        lstm: LstmPlan {
            epochs: opts.epochs.unwrap_or(if opts.quick { 5 } else { 50 }),
            batch_size: 32,
            lr: 5e-4,
            weight_decay: 1e-5,
            val_fraction: 0.2,
            early_stopping: None,
        },
        tests: paper_tests(),
        versions,
        choices: choices(ticks, &opts.config, opts.turn_radps),
    }
}

/// Runs (or resumes) the protocol and writes the report. Fails if a stage failed, after doing
/// every stage that did not depend on it.
pub fn paper(opts: PaperOptions, cancel: Arc<AtomicBool>) -> Result<PathBuf> {
    if opts.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    opts.agents.check()?;
    let plan = plan(&opts);
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let plan_path = opts.out.join("paper.json");
    if let Ok(text) = std::fs::read_to_string(&plan_path) {
        let previous: PaperPlan = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a paper plan", plan_path.display()))?;
        let comparable = |p: &PaperPlan| {
            (
                p.seeds.clone(),
                p.ticks,
                p.quick,
                p.agents.clone(),
                p.turn_radps,
                p.lstm.clone(),
                p.tests.clone(),
            )
        };
        if comparable(&previous) != comparable(&plan) {
            bail!(
                "{} holds a paper run with another protocol (seeds, ticks, agents, turn rate or LSTM settings): \
                 resume it with the same flags or choose another --out",
                opts.out.display()
            );
        }
    }
    write_json_atomic(&plan_path, &plan)?;
    let stages: Vec<StageRecord> = std::fs::read_to_string(opts.out.join("stages.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let paper = Arc::new(Paper {
        robots: opts.config.sim.robot_count,
        out: opts.out.clone(),
        config: opts.config.clone(),
        agents: opts.agents.clone(),
        stages: Mutex::new(stages),
        plan,
    });
    let mut tasks = Vec::new();
    for &seed in &paper.plan.seeds {
        tasks.push(Task::Run { seed, test: 0 });
        tasks.extend((0..paper.robots).map(|robot| Task::Lstm { seed, robot }));
        tasks.extend((1..paper.plan.tests.len()).map(|test| Task::Run { seed, test }));
    }
    let progress: BTreeMap<Task, Arc<AtomicU64>> =
        tasks.iter().map(|&t| (t, Arc::default())).collect();
    let total: u64 = tasks.iter().map(|&t| paper.weight(t)).sum();
    let bar = if opts.progress_bar {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {percent:>3}%  eta {eta}  {msg}",
        )
        .expect("valid template"),
    );

    #[derive(PartialEq)]
    enum State {
        Pending,
        Running(Instant),
        Done,
        Failed,
    }
    let mut state: BTreeMap<Task, State> = tasks.iter().map(|&t| (t, State::Pending)).collect();
    // Stages already complete on disk are not redone.
    for &task in &tasks {
        if let Some(wall_secs) = paper.finished(task) {
            progress[&task].store(paper.weight(task), Ordering::Relaxed);
            state.insert(task, State::Done);
            let known = paper
                .stages
                .lock()
                .map(|s| {
                    s.iter().any(|r| {
                        r.seed == task.seed()
                            && r.stage == task.stage(&paper.plan)
                            && r.status == "done"
                    })
                })
                .unwrap_or(false);
            if !known {
                paper.record(StageRecord {
                    seed: task.seed(),
                    stage: task.stage(&paper.plan),
                    status: "done".into(),
                    wall_secs,
                    error: None,
                })?;
            }
            tracing::info!(
                "seed {}: {} already done",
                task.seed(),
                task.stage(&paper.plan)
            );
        }
    }
    let (tx, rx) = mpsc::channel::<(Task, Result<()>)>();
    let jobs = opts.jobs.max(1);
    let mut failures = Vec::new();
    loop {
        // Dependents of a failed stage are skipped.
        for &task in &tasks {
            if state[&task] == State::Pending
                && paper.deps(task).iter().any(|d| state[d] == State::Failed)
            {
                state.insert(task, State::Failed);
                paper.record(StageRecord {
                    seed: task.seed(),
                    stage: task.stage(&paper.plan),
                    status: "skipped".into(),
                    wall_secs: 0.0,
                    error: Some("a stage it needs failed".into()),
                })?;
            }
        }
        let running = state
            .values()
            .filter(|s| matches!(s, State::Running(_)))
            .count();
        if !cancel.load(Ordering::Relaxed) {
            let ready: Vec<Task> = tasks
                .iter()
                .copied()
                .filter(|t| {
                    state[t] == State::Pending
                        && paper.deps(*t).iter().all(|d| state[d] == State::Done)
                })
                .take(jobs.saturating_sub(running))
                .collect();
            for task in ready {
                state.insert(task, State::Running(Instant::now()));
                let (paper, tx, counter, cancel) = (
                    paper.clone(),
                    tx.clone(),
                    progress[&task].clone(),
                    cancel.clone(),
                );
                std::thread::spawn(move || {
                    let result = paper.execute(task, &counter, &cancel);
                    let _ = tx.send((task, result));
                });
            }
        }
        if !state.values().any(|s| matches!(s, State::Running(_))) {
            break;
        }
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok((task, result)) => {
                let wall_secs = match state[&task] {
                    State::Running(started) => started.elapsed().as_secs_f64(),
                    _ => 0.0,
                };
                let (status, error) = match &result {
                    Ok(()) => ("done", None),
                    Err(e) => ("failed", Some(format!("{e:#}"))),
                };
                if let Some(e) = &error {
                    tracing::error!(
                        "seed {}: {} failed: {e}",
                        task.seed(),
                        task.stage(&paper.plan)
                    );
                    failures.push(format!(
                        "seed {} {}: {e}",
                        task.seed(),
                        task.stage(&paper.plan)
                    ));
                }
                state.insert(
                    task,
                    if result.is_ok() {
                        State::Done
                    } else {
                        State::Failed
                    },
                );
                paper.record(StageRecord {
                    seed: task.seed(),
                    stage: task.stage(&paper.plan),
                    status: status.into(),
                    wall_secs,
                    error,
                })?;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        let done: u64 = progress.values().map(|p| p.load(Ordering::Relaxed)).sum();
        bar.set_position(done.min(total));
        let names: Vec<String> = state
            .iter()
            .filter(|(_, s)| matches!(s, State::Running(_)))
            .map(|(t, _)| format!("seed {} {}", t.seed(), t.stage(&paper.plan)))
            .collect();
        bar.set_message(names.join(", "));
    }
    bar.finish_and_clear();
    let report = crate::report::write(&opts.out).context("cannot write the report")?;
    if cancel.load(Ordering::Relaxed) {
        bail!(
            "interrupted; run the same command again to resume (report so far: {})",
            report.display()
        );
    }
    if !failures.is_empty() {
        bail!(
            "{} stage(s) failed: {}; report: {}",
            failures.len(),
            failures.join("; "),
            report.display()
        );
    }
    Ok(report)
}
