//! `study.json` (the protocol of an `arena study` or `arena paper` directory, written before
//! anything runs) and `stages.json` (each stage's status and wall time).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::json::JsonRecord;
use crate::LstmSettings;

/// One variant of a study: a configuration of the agents and the world, run on some seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantPlan {
    /// The directory name of the variant's runs (`seed_<s>/<name>`), e.g. `test1` or `sqe_k3`.
    pub name: String,
    /// Agents' language: `rust`, `python` or `mixed`.
    pub agents: String,
    /// Turn rate of the agents' turning actions in rad/s (the paper's 0.15).
    pub turn_radps: f64,
    /// Anticipation: `none`, `lstm` (the LSTM's prediction) or `hindsight` (the positions
    /// observed at the predicted tick: a control without prediction error).
    pub anticipation: String,
    /// Every other agent option, by its long name with underscores (`metric`, `k`,
    /// `cr_credit`, `danger_threshold`, …), passed to the agents as `--name value`.
    pub agent_options: BTreeMap<String, String>,
    /// World settings over the base configuration, as `SECTION.KEY` → value (`arena run
    /// --set`).
    pub world: BTreeMap<String, String>,
    /// The variant this one is compared with, and whose history of the same seed trains its
    /// LSTMs; `None` for a baseline.
    pub baseline: Option<String>,
    /// What the LSTMs are trained on, with LSTM anticipation: `observed` (the history as
    /// recorded) or `action` (each row's velocity replaced by the one that followed it, for
    /// action-aware anticipation).
    pub lstm_inputs: Option<String>,
    /// The variant's draws: the runs of one seed whose variants have the same `draws` share
    /// every random number (world seed `derive_seed(seed, World, draws)`: spawn poses, the
    /// world's noise stream, and through it the agents' seeds — initial weights, exploration
    /// and replay streams). Common random numbers make a comparison between such variants
    /// paired for real.
    pub draws: u32,
    /// The seeds this variant runs (a subset of the study's).
    pub seeds: Vec<u64>,
    /// The paper's Table 1 row this variant's configuration corresponds to (`test1` …
    /// `test4`), shown beside it.
    pub paper_row: Option<String>,
    /// The agents' policy: `dqn` (the learning agent; the default, not written) or a scripted
    /// baseline (`avoid`, `orca`, `random`, `straight`) run as a row of the study.
    #[serde(default = "dqn", skip_serializing_if = "is_dqn")]
    pub policy: String,
    /// A primary comparison of the study (against its baseline): the family the study's
    /// multiple-comparison correction is applied to; the others are secondary. Not written
    /// when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub primary: bool,
}

fn dqn() -> String {
    "dqn".to_string()
}

fn is_dqn(policy: &str) -> bool {
    policy == "dqn"
}

/// The directory, within a seed's directory, of the LSTMs trained on `baseline`'s history
/// with `inputs` (`observed` or `action`): `lstm/<baseline>-<inputs>`.
pub fn lstm_dir_name(baseline: &str, inputs: &str) -> String {
    format!("lstm/{baseline}-{inputs}")
}

impl VariantPlan {
    /// The directory (within a seed's) of the LSTMs this variant's agents use, when it uses
    /// LSTMs: [`lstm_dir_name`] of its baseline and inputs.
    pub fn lstm_dir(&self) -> Option<String> {
        if !self.uses_lstm() {
            return None;
        }
        Some(lstm_dir_name(
            self.baseline.as_deref()?,
            self.lstm_inputs.as_deref().unwrap_or("observed"),
        ))
    }

    /// Whether the agents use an LSTM (and so need the LSTMs trained on the baseline's
    /// history).
    pub fn uses_lstm(&self) -> bool {
        self.anticipation == "lstm"
    }

    /// Whether Cr enters the agents' Bellman target (LSTM or hindsight).
    pub fn has_anticipation(&self) -> bool {
        self.anticipation != "none"
    }

    /// The options given to every agent of the variant's runs (model and recording apart),
    /// as command-line arguments, in a fixed order (`--turn-radps`, `--anticipation`, then
    /// the other options by name).
    pub fn agent_args(&self) -> Vec<String> {
        let mut args = vec![
            "--policy".to_string(),
            self.policy.clone(),
            "--turn-radps".to_string(),
            self.turn_radps.to_string(),
        ];
        if self.has_anticipation() {
            args.extend(["--anticipation".to_string(), self.anticipation.clone()]);
        }
        for (key, value) in &self.agent_options {
            args.push(format!("--{}", key.replace('_', "-")));
            args.push(value.clone());
        }
        args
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

/// `DIR/study.json`: the whole protocol of a study (`arena paper`: the paper's), written before
/// anything runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyPlan {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The command line that wrote this plan.
    pub command: String,
    /// The study's name (`paper` for `arena paper`).
    pub name: String,
    /// What the study asks, from its file.
    pub description: String,
    /// The study file as read (TOML text), so the directory says what was asked.
    pub study_file: String,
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
    /// LSTM training (`inputs` is set per variant).
    pub lstm: LstmSettings,
    /// The variants, in order; every variant's baseline comes before it.
    pub variants: Vec<VariantPlan>,
    /// Software versions (`arena`, `commit`, `protocol`, `zenoh`, `rapier2d`).
    pub versions: BTreeMap<String, serde_json::Value>,
    /// Every choice the paper leaves open (docs/design.md §2), with the value used.
    pub choices: Vec<Choice>,
}

impl JsonRecord for StudyPlan {}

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
    /// A variant's name, or `lstm_<baseline>_<inputs>_robot_<k>`.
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

/// How far a stage run by a batch job (`arena study --executor slurm`) got, as the stage's own
/// process records it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageRunStatus {
    /// Started and not ended (or its process died: see [`StageState::heartbeat_unix_secs`]).
    Running,
    /// Ended with its records complete.
    Done,
    /// Ended with an error (`error` says which).
    Failed,
}

impl std::fmt::Display for StageRunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StageRunStatus::Running => "running",
            StageRunStatus::Done => "done",
            StageRunStatus::Failed => "failed",
        })
    }
}

/// `DIR/slurm/seed_<s>/<stage>/job.json`: the batch job submitted for a stage, written by the
/// submitting command as soon as `sbatch` returns its id. The scheduler forgets jobs; this
/// record does not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageJob {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The job id `sbatch --parsable` printed.
    pub job_id: String,
    /// When it was submitted (seconds since the Unix epoch).
    pub submitted_unix_secs: f64,
    /// The ids of the jobs it was submitted after (`--dependency`), if any.
    pub after_job_ids: Vec<String>,
}

impl JsonRecord for StageJob {}

/// `DIR/slurm/seed_<s>/<stage>/state.json`: what the stage's own process (the batch job's)
/// says about it: rewritten when it starts, every heartbeat while it runs, and when it ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageState {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The batch job running it (`SLURM_JOB_ID`), if any.
    pub job_id: Option<String>,
    /// The node it runs on.
    pub host: String,
    /// How far it got.
    pub status: StageRunStatus,
    /// When it started (seconds since the Unix epoch).
    pub started_unix_secs: f64,
    /// When its process last said it was alive (seconds since the Unix epoch).
    pub heartbeat_unix_secs: f64,
    /// When it ended, if it did.
    pub ended_unix_secs: Option<f64>,
    /// Why it failed.
    pub error: Option<String>,
}

impl JsonRecord for StageState {}
