//! `--set section.key=value` overrides: any parameter of the TOML configuration from the command
//! line, typed by the configuration itself (the value is parsed as TOML, falling back to a string).

use anyhow::{anyhow, bail, Context, Result};

use crate::config::ServerConfig;

/// Applies `assignments` (`"sim.physics_hz=60"`, `"run.clock=\"realtime\""`) to `config`.
pub fn apply(config: &ServerConfig, assignments: &[String]) -> Result<ServerConfig> {
    if assignments.is_empty() {
        return Ok(config.clone());
    }
    let mut value = toml::Value::try_from(config).context("cannot represent the config")?;
    for assignment in assignments {
        let (path, raw) = assignment
            .split_once('=')
            .ok_or_else(|| anyhow!("--set expects SECTION.KEY=VALUE, got {assignment:?}"))?;
        let parsed = parse_value(raw.trim());
        let mut slot = &mut value;
        let parts: Vec<&str> = path.trim().split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            let table = slot
                .as_table_mut()
                .ok_or_else(|| anyhow!("--set {path}: {part} is not inside a table"))?;
            if i + 1 == parts.len() {
                if !table.contains_key(*part) {
                    bail!("--set {path}: unknown key {part:?}");
                }
                table.insert(part.to_string(), parsed.clone());
                break;
            }
            slot = table
                .get_mut(*part)
                .ok_or_else(|| anyhow!("--set {path}: unknown section {part:?}"))?;
        }
    }
    value
        .try_into()
        .map_err(|e| anyhow!("invalid --set value: {e}"))
}

fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut table) => table
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ClockMode;

    #[test]
    fn sets_typed_values() {
        let base = ServerConfig::default();
        let set = apply(
            &base,
            &[
                "sim.physics_hz=60".into(),
                "run.clock=realtime".into(),
                "sim.seed=7".into(),
            ],
        )
        .unwrap();
        assert_eq!(set.sim.physics_hz, 60);
        assert_eq!(set.run.clock, ClockMode::Realtime);
        assert_eq!(set.sim.seed, 7);
    }

    #[test]
    fn unknown_keys_and_bad_types_fail() {
        let base = ServerConfig::default();
        assert!(apply(&base, &["sim.nope=1".into()]).is_err());
        assert!(apply(&base, &["sim.physics_hz=fast".into()]).is_err());
        assert!(apply(&base, &["physics_hz".into()]).is_err());
    }
}
