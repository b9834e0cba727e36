//! Reading the records of an `arena paper` directory: `paper.json`, `stages.json`, each run's
//! `summary.json`, `telemetry.csv`, `ticks.csv` and `config.toml`, and the LSTM stage's files.
//!
//! Every reader is lenient: a missing file is `Ok(None)` (the run may be in progress or have
//! failed), unknown fields are ignored, missing fields take defaults, and a torn last CSV line
//! (a killed writer) is skipped.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

/// One test of the protocol, as listed in `paper.json`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct TestSpec {
    /// Directory name of the test's runs (`test1` … `test4`).
    pub name: String,
    /// Whether the agents used the LSTM anticipation.
    pub anticipation: bool,
    /// Distance of the anticipation term (`manhattan`, `squared_euclidean`, …).
    pub metric: Option<String>,
}

/// One choice the paper leaves open, with the value used.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct Choice {
    /// What was chosen.
    pub item: String,
    /// The value used.
    pub value: String,
}

/// `paper.json`: how the protocol was run.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(default)]
pub struct PaperConfig {
    /// Seeds, in order; the first one is drawn in the figures.
    pub seeds: Vec<u64>,
    /// Ticks per test run.
    pub ticks: Option<u64>,
    /// Ticks per metrics segment.
    pub segment_ticks: Option<u64>,
    /// First tick of the late-run collision window.
    pub window_start_tick: Option<u64>,
    /// Whether this is the small `--quick` protocol.
    pub quick: bool,
    /// `rust`, `python` or `mixed`.
    pub agents: Option<String>,
    /// Turn rate of the agents' turning actions in rad/s (`None`: the paper's, before it was
    /// recorded).
    pub turn_radps: Option<f64>,
    /// LSTM training parameters.
    pub lstm: Option<serde_json::Value>,
    /// The tests, in order; the first without anticipation is the baseline.
    pub tests: Vec<TestSpec>,
    /// Software versions.
    pub versions: BTreeMap<String, serde_json::Value>,
    /// Every choice the paper leaves open, with the value used.
    pub choices: Vec<Choice>,
    /// The command line that ran the protocol, if the orchestration recorded it.
    pub command: Option<String>,
}

impl PaperConfig {
    /// The paper's four tests, used when `paper.json` is missing or lists none.
    pub fn default_tests() -> Vec<TestSpec> {
        let spec = |name: &str, metric: Option<&str>| TestSpec {
            name: name.into(),
            anticipation: metric.is_some(),
            metric: metric.map(str::to_string),
        };
        vec![
            spec("test1", None),
            spec("test2", Some("manhattan")),
            spec("test3", Some("squared_euclidean")),
            spec("test4", Some("squared_euclidean")),
        ]
    }
}

/// One entry of `stages.json`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct StageRecord {
    /// Seed of the stage.
    pub seed: u64,
    /// `test1` … `test4` or `lstm`.
    pub stage: String,
    /// `done`, `running`, `failed`, …
    pub status: String,
    /// Wall time of the stage.
    pub wall_secs: Option<f64>,
    /// Why it failed, if it did.
    pub error: Option<String>,
}

/// Ground-truth event totals of a run (`summary.json` `events`).
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct Events {
    /// Reflex triggers caused by another robot: the paper's collisions.
    pub reflex_triggers_robot: u64,
    /// Reflex triggers caused by a wall.
    pub reflex_triggers_wall: u64,
    /// Physical robot–robot contact onsets.
    pub contacts_robot_robot: u64,
    /// Physical robot–wall contact onsets.
    pub contacts_robot_wall: u64,
    /// Smallest centre distance between two robots (`null` when never measured).
    pub min_robot_distance_m: Option<f64>,
}

/// Self-identification score of one agent.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct SelfId {
    /// Ticks scored.
    pub scored: u64,
    /// Of those, right.
    pub correct: u64,
}

/// One robot's numbers in one segment.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct RobotSegment {
    /// Reflex triggers caused by another robot.
    pub collisions: u64,
    /// Reflex triggers caused by a wall.
    pub wall_triggers: u64,
    /// Physical contact onsets.
    pub contacts: u64,
    /// Mean ground-truth reward.
    pub reward_mean: Option<f64>,
    /// Its standard deviation.
    pub reward_std: Option<f64>,
    /// Mean reward reported by the agent.
    pub agent_reward_mean: Option<f64>,
    /// Its standard deviation.
    pub agent_reward_std: Option<f64>,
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
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct Segment {
    /// Index (0-based).
    pub segment: u64,
    /// First tick.
    pub start_tick: u64,
    /// One past the last tick.
    pub end_tick: u64,
    /// False for a last segment cut short.
    pub complete: bool,
    /// Collisions of all robots.
    pub collisions: u64,
    /// Per robot.
    pub robots: Vec<RobotSegment>,
}

/// The late-run collision window.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct Window {
    /// First tick.
    pub start_tick: u64,
    /// One past the last tick recorded.
    pub end_tick: u64,
    /// Collisions in the window; `None` if the run ended before it started.
    pub collisions: Option<u64>,
}

/// `summary.json` `metrics`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct Metrics {
    /// Every segment, in order.
    pub segments: Vec<Segment>,
    /// The optimum segment as the server computed it.
    pub optimum_segment: Option<u64>,
    /// The late-run window.
    pub window: Window,
}

/// The parts of a run's `summary.json` the report uses.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct RunSummary {
    /// `running`, `completed`, `stopped` or `failed`.
    pub status: String,
    /// Why the run failed.
    pub error: Option<String>,
    /// Ticks recorded.
    pub ticks_completed: u64,
    /// Ticks asked for.
    pub ticks_requested: u64,
    /// Wall time of the run.
    pub wall_secs: f64,
    /// Ticks per second over the run.
    pub ticks_per_sec: f64,
    /// Number of robots.
    pub robot_count: usize,
    /// Ground-truth event totals.
    pub events: Events,
    /// Per robot self-identification scores.
    pub self_identification: Vec<SelfId>,
    /// Segments, optimum, window.
    pub metrics: Option<Metrics>,
}

/// `lstm/robot_<k>.json`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct LstmResult {
    /// RMSE of the predicted positions on the held-out data.
    pub test_rmse_m: Option<f64>,
    /// RMSE of the constant-velocity baseline on the same data.
    pub baseline_rmse_m: Option<f64>,
    /// Training samples (windows).
    pub samples: Option<u64>,
    /// Epochs run.
    pub epochs: Option<u64>,
}

/// One row of `robot_<k>.safetensors.losses.csv`.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct EpochLoss {
    /// Epoch (1-based).
    pub epoch: u64,
    /// Mean training loss.
    pub train_loss: f64,
    /// Validation loss.
    pub val_loss: f64,
    /// Validation RMSE in metres (if recorded).
    pub val_rmse_m: Option<f64>,
}

/// One robot's pose at one tick (`ticks.csv`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickRow {
    /// Tick.
    pub tick: u64,
    /// Robot index.
    pub robot: usize,
    /// Position x.
    pub x_m: f64,
    /// Position y.
    pub y_m: f64,
    /// Noiseless frontal minimum distance.
    pub frontal_min_m: f64,
}

/// One robot's rewards over a run: (tick, reward), in tick order.
pub type RewardSeries = Vec<(u64, f64)>;

/// Paths of a run directory.
pub fn run_dir(dir: &Path, seed: u64, test: &str) -> PathBuf {
    dir.join(format!("seed_{seed}")).join(test)
}

/// Paths of a seed's LSTM directory.
pub fn lstm_dir(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("seed_{seed}")).join("lstm")
}

fn read_optional(path: &Path) -> Result<Option<String>> {
    match fs::read_to_string(path) {
        Ok(text) => Ok(Some(text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", path.display())),
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>> {
    match read_optional(path)? {
        None => Ok(None),
        Some(text) => serde_json::from_str(&text)
            .map(Some)
            .with_context(|| format!("{} is not valid", path.display())),
    }
}

/// `DIR/paper.json`, if present.
pub fn read_paper(dir: &Path) -> Result<Option<PaperConfig>> {
    read_json(&dir.join("paper.json"))
}

/// `DIR/paper.json` as raw JSON, for printing the configuration.
pub fn read_paper_raw(dir: &Path) -> Result<Option<serde_json::Value>> {
    read_json(&dir.join("paper.json"))
}

/// `DIR/stages.json`, if present.
pub fn read_stages(dir: &Path) -> Result<Option<Vec<StageRecord>>> {
    read_json(&dir.join("stages.json"))
}

/// A run's `summary.json`, if present.
pub fn read_summary(run: &Path) -> Result<Option<RunSummary>> {
    read_json(&run.join("summary.json"))
}

/// `lstm/robot_<k>.json`, if present.
pub fn read_lstm_result(lstm: &Path, robot: usize) -> Result<Option<LstmResult>> {
    read_json(&lstm.join(format!("robot_{robot}.json")))
}

/// The seeds with a `seed_<s>` directory in `dir`, sorted.
pub fn seeds_on_disk(dir: &Path) -> Vec<u64> {
    let mut seeds: Vec<u64> = fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().is_dir())
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_prefix("seed_"))
                .and_then(|s| s.parse().ok())
        })
        .collect();
    seeds.sort_unstable();
    seeds
}

/// Index of each header column.
fn columns(header: &str, names: &[&str]) -> Result<Vec<usize>> {
    let cols: Vec<&str> = header.trim_end().split(',').collect();
    names
        .iter()
        .map(|n| {
            cols.iter()
                .position(|c| c == n)
                .with_context(|| format!("no `{n}` column in header `{}`", header.trim_end()))
        })
        .collect()
}

/// `lstm/robot_<k>.safetensors.losses.csv`, if present.
pub fn read_losses(lstm: &Path, robot: usize) -> Result<Option<Vec<EpochLoss>>> {
    let path = lstm.join(format!("robot_{robot}.safetensors.losses.csv"));
    let Some(text) = read_optional(&path)? else {
        return Ok(None);
    };
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    let idx = columns(header, &["epoch", "train_loss", "val_loss"])
        .with_context(|| path.display().to_string())?;
    let rmse = columns(header, &["val_rmse_m"]).ok().map(|v| v[0]);
    let mut rows = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let get = |i: usize| f.get(i).and_then(|s| s.trim().parse::<f64>().ok());
        if let (Some(e), Some(t), Some(v)) = (get(idx[0]), get(idx[1]), get(idx[2])) {
            rows.push(EpochLoss {
                epoch: e as u64,
                train_loss: t,
                val_loss: v,
                val_rmse_m: rmse.and_then(get),
            });
        }
    }
    Ok(Some(rows))
}

/// Per robot, the rewards the agent reported (`telemetry.csv`), as (tick, reward) in tick order.
/// `None` when the file is missing.
pub fn read_telemetry_rewards(run: &Path) -> Result<Option<Vec<RewardSeries>>> {
    let path = run.join("telemetry.csv");
    let Some(text) = read_optional(&path)? else {
        return Ok(None);
    };
    let mut lines = text.lines();
    let idx = columns(
        lines.next().unwrap_or_default(),
        &["tick", "robot", "reward"],
    )
    .with_context(|| path.display().to_string())?;
    let mut per_robot: Vec<RewardSeries> = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let (Some(tick), Some(robot), Some(reward)) = (
            f.get(idx[0]).and_then(|s| s.parse::<u64>().ok()),
            f.get(idx[1]).and_then(|s| s.parse::<usize>().ok()),
            f.get(idx[2]).and_then(|s| s.parse::<f64>().ok()),
        ) else {
            continue;
        };
        if robot >= 64 {
            continue;
        }
        if per_robot.len() <= robot {
            per_robot.resize(robot + 1, Vec::new());
        }
        per_robot[robot].push((tick, reward));
    }
    Ok(Some(per_robot))
}

/// Per robot, its rows of `ticks.csv` in tick order. `None` when the file is missing.
pub fn read_ticks(run: &Path) -> Result<Option<Vec<Vec<TickRow>>>> {
    let path = run.join("ticks.csv");
    let Some(text) = read_optional(&path)? else {
        return Ok(None);
    };
    let mut lines = text.lines();
    let idx = columns(
        lines.next().unwrap_or_default(),
        &["tick", "robot", "x_m", "y_m", "frontal_min_m"],
    )
    .with_context(|| path.display().to_string())?;
    let width = idx.iter().max().copied().unwrap_or(0);
    let mut per_robot: Vec<Vec<TickRow>> = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() <= width {
            continue;
        }
        let num = |i: usize| f[idx[i]].parse::<f64>().ok();
        let (Ok(tick), Ok(robot), Some(x), Some(y), Some(front)) = (
            f[idx[0]].parse::<u64>(),
            f[idx[1]].parse::<usize>(),
            num(2),
            num(3),
            num(4),
        ) else {
            continue;
        };
        if robot >= 64 {
            continue;
        }
        if per_robot.len() <= robot {
            per_robot.resize(robot + 1, Vec::new());
        }
        per_robot[robot].push(TickRow {
            tick,
            robot,
            x_m: x,
            y_m: y,
            frontal_min_m: front,
        });
    }
    Ok(Some(per_robot))
}

/// What the report needs from a run's `config.toml`.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Side of the arena square.
    pub arena_side_m: f64,
    /// Reward threshold "obstacle detected".
    pub reward_collision_m: f64,
    /// Reward threshold "obstacle close".
    pub reward_near_m: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            arena_side_m: 2.5,
            reward_collision_m: 0.225,
            reward_near_m: 0.45,
        }
    }
}

/// A run's `config.toml` (defaults for whatever is missing).
pub fn read_run_config(run: &Path) -> RunConfig {
    let mut config = RunConfig::default();
    let Ok(Some(text)) = read_optional(&run.join("config.toml")) else {
        return config;
    };
    let Ok(value) = text.parse::<toml::Table>() else {
        return config;
    };
    let get = |section: &str, key: &str| {
        value
            .get(section)
            .and_then(|s| s.get(key))
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    };
    if let Some(v) = get("sim", "arena_side_m") {
        config.arena_side_m = v;
    }
    if let Some(v) = get("run", "reward_collision_m") {
        config.reward_collision_m = v;
    }
    if let Some(v) = get("run", "reward_near_m") {
        config.reward_near_m = v;
    }
    config
}
