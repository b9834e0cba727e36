//! `--agent-record FILE`: the agent describes itself ([`arena_records::AgentRecord`]) when it
//! starts, before it looks for the server: robot, language, version, commit, command line, every
//! option with the value used and every learner setting. The Python agent writes the same
//! `options` and `hyperparameters` for the same flags (`agent-py/tests/test_twins.py`).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use arena_records::{AgentLanguage, AgentRecord, SCHEMA_VERSION};

/// The commit `arena-agent` was built from (`+dirty` when tracked files differed), or `unknown`.
pub const GIT_COMMIT: &str = env!("ARENA_GIT_COMMIT");

/// The record of this process driving `robot` (its writer takes out the secrets of the command
/// line and the machine's directories).
pub fn agent_record(
    robot: usize,
    options: BTreeMap<String, serde_json::Value>,
    hyperparameters: BTreeMap<String, serde_json::Value>,
) -> AgentRecord {
    AgentRecord {
        schema_version: SCHEMA_VERSION,
        robot,
        language: AgentLanguage::Rust,
        version: env!("CARGO_PKG_VERSION").to_string(),
        commit: GIT_COMMIT.to_string(),
        argv: std::env::args().collect(),
        options,
        hyperparameters,
    }
}

/// Writes `record` to `path` ([`arena_records::write_agent_record`]: atomically, without
/// secrets, paths relative to its directory).
pub fn write_agent_record(path: &Path, record: AgentRecord) -> Result<()> {
    arena_records::write_agent_record(path, record).context("cannot write the agent record")
}
