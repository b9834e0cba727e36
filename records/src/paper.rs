//! `paper.json` (the protocol of an `arena paper` directory, written before anything runs) and
//! `stages.json` (each stage's status and wall time).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::json::JsonRecord;
use crate::LstmSettings;

/// One test of the protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestPlan {
    /// `test1` … `test4`: the directory name of the test's runs.
    pub name: String,
    /// With LSTM anticipation.
    pub anticipation: bool,
    /// Distance of the anticipation term (`manhattan`, `squared_euclidean`, …).
    pub metric: Option<String>,
    /// The test's draws: the runs of one seed whose tests have the same `draws` share every
    /// random number (world seed `derive_seed(seed, World, draws)`: spawn poses, the world's
    /// noise stream, and through it the agents' seeds — initial weights, exploration and replay
    /// streams). Common random numbers make a comparison between such tests paired for real.
    pub draws: u32,
}

impl TestPlan {
    /// The paper's four tests: DQN; then with anticipation, Manhattan, then squared Euclidean
    /// twice. Tests 1–3 share their draws (a paired design: each anticipation test against the
    /// baseline on the same spawn poses, noise and agent streams); test 4, the paper's second
    /// run of test 3's configuration, is a replicate with draws of its own.
    pub fn paper_tests() -> Vec<TestPlan> {
        let test = |n: u32, metric: Option<&str>, draws: u32| TestPlan {
            name: format!("test{n}"),
            anticipation: metric.is_some(),
            metric: metric.map(str::to_string),
            draws,
        };
        vec![
            test(1, None, 1),
            test(2, Some("manhattan"), 1),
            test(3, Some("squared_euclidean"), 1),
            test(4, Some("squared_euclidean"), 4),
        ]
    }
}

/// A choice the paper leaves open, with the value used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Choice {
    /// What is chosen.
    pub item: String,
    /// The value used here.
    pub value: String,
}

/// `DIR/paper.json`: the whole protocol, written before anything runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperPlan {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The command line that wrote this plan.
    pub command: String,
    /// Seeds, in order; the first one is drawn in the figures.
    pub seeds: Vec<u64>,
    /// Ticks per test.
    pub ticks: u64,
    /// Ticks per metrics segment.
    pub segment_ticks: u64,
    /// First tick of the late-run collision window.
    pub window_start_tick: u64,
    /// A small version of the protocol (not the paper's length).
    pub quick: bool,
    /// Agents' language: `rust`, `python` or `mixed`.
    pub agents: String,
    /// Turn rate of the agents' turning actions in rad/s (the paper's 0.15).
    pub turn_radps: f64,
    /// LSTM training.
    pub lstm: LstmSettings,
    /// The tests, in order; the first is the baseline without anticipation.
    pub tests: Vec<TestPlan>,
    /// Software versions (`arena`, `commit`, `protocol`, `zenoh`, `rapier2d`).
    pub versions: BTreeMap<String, serde_json::Value>,
    /// Every choice the paper leaves open (docs/design.md §2), with the value used.
    pub choices: Vec<Choice>,
}

impl JsonRecord for PaperPlan {}

/// How a stage ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StageStatus {
    /// Its records are complete on disk.
    Done,
    /// It ran and failed (`error` says why).
    Failed,
    /// Not run: a stage it needs failed.
    Skipped,
}

impl std::fmt::Display for StageStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StageStatus::Done => "done",
            StageStatus::Failed => "failed",
            StageStatus::Skipped => "skipped",
        })
    }
}

/// One stage's record in `stages.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageRecord {
    /// Seed.
    pub seed: u64,
    /// `test1` … `test4` or `lstm_robot_<k>`.
    pub stage: String,
    /// How it ended.
    pub status: StageStatus,
    /// Wall time of the stage (of the run that produced it, if resumed).
    pub wall_secs: f64,
    /// Why it failed or was skipped.
    pub error: Option<String>,
}

/// `DIR/stages.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StagesFile {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Every stage that ended, sorted by (seed, stage).
    pub stages: Vec<StageRecord>,
}

impl JsonRecord for StagesFile {}

impl StagesFile {
    /// A file with `stages`, sorted.
    pub fn new(mut stages: Vec<StageRecord>) -> Self {
        stages.sort_by(|a, b| (a.seed, &a.stage).cmp(&(b.seed, &b.stage)));
        StagesFile {
            schema_version: crate::SCHEMA_VERSION,
            stages,
        }
    }
}
