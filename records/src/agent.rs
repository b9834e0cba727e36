//! `robot_<k>/agent.json`: which agent drove a robot, with every option and hyper-parameter.

use std::collections::BTreeMap;

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::json::{relative_to, write_json_atomic, JsonRecord};
use crate::RecordError;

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

/// What a secret in a record is replaced by (a JSON5 string, so a redacted `--cfg` item still
/// parses as one).
pub const REDACTED: &str = "\"<redacted>\"";

/// `item` (a `--cfg KEY:VALUE` item) with its value replaced by [`REDACTED`] when its key names
/// a secret: a last path segment containing `password` (`transport/auth/usrpwd/password`), or
/// the private key of a TLS identity given inline (`…private_key_base64`). Anything else is
/// returned unchanged.
pub fn redact_cfg_item(item: &str) -> String {
    match item.split_once(':') {
        Some((key, _)) if is_secret_key(key) => format!("{key}:{REDACTED}"),
        _ => item.to_string(),
    }
}

fn is_secret_key(key: &str) -> bool {
    let last = key.trim().rsplit('/').next().unwrap_or("");
    last.contains("password") || last.ends_with("private_key_base64")
}

impl AgentRecord {
    /// The record without the secrets its command line may hold: every `--cfg` item of `argv`
    /// (`--cfg ITEM` or `--cfg=ITEM`) and of `options["cfg"]` goes through [`redact_cfg_item`].
    /// Both agents' writers apply it, so a password given with `--cfg` never reaches
    /// `agent.json` (README: prefer `--zenoh-config FILE` anyway).
    pub fn without_secrets(mut self) -> Self {
        let mut after_cfg = false;
        for arg in &mut self.argv {
            if after_cfg {
                *arg = redact_cfg_item(arg);
                after_cfg = false;
            } else if arg == "--cfg" {
                after_cfg = true;
            } else if let Some(item) = arg.strip_prefix("--cfg=") {
                *arg = format!("--cfg={}", redact_cfg_item(item));
            }
        }
        if let Some(serde_json::Value::Array(items)) = self.options.get_mut("cfg") {
            for item in items {
                if let serde_json::Value::String(text) = item {
                    *text = redact_cfg_item(text);
                }
            }
        }
        self
    }
}

impl AgentRecord {
    /// The record as its file in `dir` holds it: the program (`argv[0]`) by its file name, and
    /// every absolute path of `argv` (`--flag PATH` or `--flag=PATH`) and of the string options
    /// relative to `dir` ([`crate::relative_to`]): no directory of the machine it ran on.
    pub fn with_relative_paths(mut self, dir: &Path) -> Self {
        if let Some(program) = self.argv.first_mut() {
            if let Some(name) = Path::new(program.as_str()).file_name() {
                *program = name.to_string_lossy().into_owned();
            }
        }
        for arg in self.argv.iter_mut().skip(1) {
            *arg = match arg.split_once('=') {
                Some((flag, value)) if flag.starts_with("--") => {
                    format!("{flag}={}", relative_to(value, dir))
                }
                _ => relative_to(arg, dir),
            };
        }
        for value in self.options.values_mut() {
            if let serde_json::Value::String(text) = value {
                *text = relative_to(text, dir);
            }
        }
        self
    }
}

/// Writes `robot_<k>/agent.json` at `path` (atomically, creating its directory), as both
/// agents do: without secrets ([`AgentRecord::without_secrets`]), paths relative to its
/// directory ([`AgentRecord::with_relative_paths`]).
pub fn write_agent_record(path: &Path, record: AgentRecord) -> Result<(), RecordError> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| RecordError::io(dir, e))?;
    let record = record.without_secrets().with_relative_paths(dir);
    write_json_atomic(path, &record)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_written_relative_to_the_record_and_the_program_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let path = run.join("robot_0").join("agent.json");
        let history = run
            .join("robot_0")
            .join("history.csv")
            .display()
            .to_string();
        let model = dir
            .path()
            .join("lstm")
            .join("m.safetensors")
            .display()
            .to_string();
        let record = AgentRecord {
            schema_version: crate::SCHEMA_VERSION,
            robot: 0,
            language: AgentLanguage::Rust,
            version: "0".into(),
            commit: "unknown".into(),
            argv: vec![
                "/opt/arena/bin/arena-agent".into(),
                "--record".into(),
                history.clone(),
                format!("--model={model}"),
                "--connect".into(),
                "tcp/127.0.0.1:7447".into(),
            ],
            options: [
                ("record".to_string(), serde_json::json!(history)),
                ("model".to_string(), serde_json::json!(model)),
                ("k".to_string(), serde_json::json!(1.0)),
            ]
            .into(),
            hyperparameters: BTreeMap::new(),
        };
        write_agent_record(&path, record).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(!text.contains(&dir.path().display().to_string()), "{text}");
        let written: AgentRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(
            written.argv,
            [
                "arena-agent",
                "--record",
                "history.csv",
                "--model=../../lstm/m.safetensors",
                "--connect",
                "tcp/127.0.0.1:7447"
            ]
        );
        assert_eq!(written.options["record"], "history.csv");
        assert_eq!(written.options["model"], "../../lstm/m.safetensors");
    }

    #[test]
    fn passwords_given_with_cfg_are_redacted_in_argv_and_options() {
        let password = r#"transport/auth/usrpwd/password:"s3cret""#;
        let user = r#"transport/auth/usrpwd/user:"robot_0""#;
        let record = AgentRecord {
            schema_version: crate::SCHEMA_VERSION,
            robot: 0,
            language: AgentLanguage::Rust,
            version: "0".into(),
            commit: "unknown".into(),
            argv: [
                "arena-agent",
                "--cfg",
                password,
                &format!("--cfg={password}"),
                "--cfg",
                user,
            ]
            .map(String::from)
            .to_vec(),
            options: BTreeMap::from([("cfg".to_string(), serde_json::json!([password, user]))]),
            hyperparameters: BTreeMap::new(),
        }
        .without_secrets();
        let text = serde_json::to_string(&record).unwrap();
        assert!(!text.contains("s3cret"), "{text}");
        let redacted = format!("transport/auth/usrpwd/password:{REDACTED}");
        assert_eq!(record.argv[2], redacted);
        assert_eq!(record.argv[3], format!("--cfg={redacted}"));
        assert_eq!(record.argv[5], user, "a user name is not a secret");
        assert_eq!(record.options["cfg"], serde_json::json!([redacted, user]));
        assert_eq!(
            redact_cfg_item(r#"transport/link/tls/connect_private_key_base64:"AAAA""#),
            format!("transport/link/tls/connect_private_key_base64:{REDACTED}")
        );
        assert_eq!(redact_cfg_item("mode:\"client\""), "mode:\"client\"");
    }
}
