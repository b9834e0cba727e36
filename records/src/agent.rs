//! `robot_<k>/agent.json`: which agent drove a robot, with every option and hyper-parameter.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::json::JsonRecord;

/// The language of an agent (or of a trainer).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentLanguage {
    /// `arena-agent` (arena-nn networks).
    Rust,
    /// `python -m arena_agent` (PyTorch networks).
    Python,
}

/// `robot_<k>/agent.json`, written by the agent itself when it starts (`--agent-record FILE`;
/// `arena run` and `arena paper` pass `{run}/robot_<k>/agent.json`). Both languages write the
/// same keys for the same flags: `options` holds every command-line option by its long name
/// (`turn_radps`, `warmup_steps`, …) with the value used, defaults included; `hyperparameters`
/// every learner setting derived from them (`gamma`, `lr`, `batch_size`, …), empty for scripted
/// policies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentRecord {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The robot driven.
    pub robot: usize,
    /// The agent's language.
    pub language: AgentLanguage,
    /// The agent's package version.
    pub version: String,
    /// The git commit it was built from (`+dirty` when tracked files differed), or `unknown`.
    pub commit: String,
    /// Its command line.
    pub argv: Vec<String>,
    /// Every option, by long name (underscores), with the value used.
    pub options: BTreeMap<String, serde_json::Value>,
    /// Every learner hyper-parameter, by name, with the value used.
    pub hyperparameters: BTreeMap<String, serde_json::Value>,
}

impl JsonRecord for AgentRecord {}
