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

#[cfg(test)]
mod tests {
    use super::*;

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
