//! `config.toml`: a run's resolved configuration as its server ran it — a `[versions]` table
//! (what built the server), then the server's `[run]` and `[sim]` tables. Written by the server
//! through [`config_toml`], read by the viewer's replay and the report through [`read_config`]:
//! the one writer of its frame and the one reader.

use std::path::Path;

use serde::Deserialize;

use crate::RecordError;

/// The file's name in a run directory.
pub const CONFIG_FILE: &str = "config.toml";

/// What built a server, as `[versions]` records it.
#[derive(Clone, Copy, Debug)]
pub struct Versions<'a> {
    /// Arena's version.
    pub arena: &'a str,
    /// The git commit of the build.
    pub commit: &'a str,
    /// `PROTOCOL_VERSION`.
    pub protocol: u32,
    /// The exact zenoh version.
    pub zenoh: &'a str,
    /// The exact rapier2d version.
    pub rapier2d: &'a str,
}

/// The text of a run's `config.toml`: a comment, `[versions]`, then `body`, the server's
/// configuration as TOML.
pub fn config_toml(versions: &Versions, body: &str) -> String {
    let Versions {
        arena,
        commit,
        protocol,
        zenoh,
        rapier2d,
    } = versions;
    format!(
        "# Resolved configuration of this run.\n[versions]\narena = \"{arena}\"\n\
         commit = \"{commit}\"\nprotocol = {protocol}\nzenoh = \"{zenoh}\"\n\
         rapier2d = \"{rapier2d}\"\n\n{body}"
    )
}

/// What readers take from a run's `config.toml`. `None` where the file has no such key (written
/// by a server older than the key): the reader then uses today's default, as that server did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordedConfig {
    /// `sim.arena_side_m`.
    pub arena_side_m: Option<f64>,
    /// `sim.robot_radius_m`.
    pub robot_radius_m: Option<f64>,
    /// `run.reward_collision_m`.
    pub reward_collision_m: Option<f64>,
    /// `run.reward_near_m`.
    pub reward_near_m: Option<f64>,
}

#[derive(Deserialize, Default)]
struct File {
    #[serde(default)]
    sim: Sim,
    #[serde(default)]
    run: Run,
}

#[derive(Deserialize, Default)]
struct Sim {
    arena_side_m: Option<f64>,
    robot_radius_m: Option<f64>,
}

#[derive(Deserialize, Default)]
struct Run {
    reward_collision_m: Option<f64>,
    reward_near_m: Option<f64>,
}

/// Reads a run's `config.toml`. Fails, naming the file, if it is missing, is not TOML, or holds
/// one of the numbers above as something else than a positive finite number; other keys are
/// not looked at.
///
/// Old files are mended here and only here: servers before the seed's string form wrote seeds
/// above 2^63 − 1 as bare integers, which TOML refuses (a study's hashed seeds are, half of the
/// time); such a line is read as the string it is written as today.
pub fn read_config(path: &Path) -> Result<RecordedConfig, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_config(&text).map_err(|message| RecordError::Invalid {
        path: path.to_path_buf(),
        message,
    })
}

/// [`read_config`], or `None` if the file does not exist.
pub fn read_config_optional(path: &Path) -> Result<Option<RecordedConfig>, RecordError> {
    if path.exists() {
        read_config(path).map(Some)
    } else {
        Ok(None)
    }
}

fn parse_config(text: &str) -> Result<RecordedConfig, String> {
    let file: File = match toml::from_str(text) {
        Ok(file) => file,
        Err(first) => toml::from_str(&mend_seeds(text)).map_err(|_| first.to_string())?,
    };
    let config = RecordedConfig {
        arena_side_m: file.sim.arena_side_m,
        robot_radius_m: file.sim.robot_radius_m,
        reward_collision_m: file.run.reward_collision_m,
        reward_near_m: file.run.reward_near_m,
    };
    for (key, value) in [
        ("sim.arena_side_m", config.arena_side_m),
        ("sim.robot_radius_m", config.robot_radius_m),
        ("run.reward_collision_m", config.reward_collision_m),
        ("run.reward_near_m", config.reward_near_m),
    ] {
        if value.is_some_and(|x| !(x.is_finite() && x > 0.0)) {
            return Err(format!("{key} must be a positive number"));
        }
    }
    Ok(config)
}

/// `seed = 18446744073709551615` (a bare integer TOML cannot hold) as `seed = "…"`.
fn mend_seeds(text: &str) -> String {
    text.lines()
        .map(|line| match line.split_once('=') {
            Some((key, value))
                if key.trim() == "seed"
                    && value.trim().parse::<u64>().is_ok()
                    && value.trim().parse::<i64>().is_err() =>
            {
                format!("{key}= \"{}\"\n", value.trim())
            }
            _ => format!("{line}\n"),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const BODY: &str =
        "[run]\nticks = 5\nreward_near_m = 0.5\n\n[sim]\nseed = \"7\"\narena_side_m = 3.0\n";

    #[test]
    fn reads_what_the_server_writes() {
        let versions = Versions {
            arena: "0.1.0",
            commit: "abc",
            protocol: 3,
            zenoh: "1.10.2",
            rapier2d: "0.36.1",
        };
        let text = config_toml(&versions, BODY);
        assert!(
            text.starts_with(
                "# Resolved configuration of this run.\n[versions]\narena = \"0.1.0\"\n\
                 commit = \"abc\"\nprotocol = 3\nzenoh = \"1.10.2\"\nrapier2d = \"0.36.1\"\n\n[run]"
            ),
            "{text}"
        );
        let config = parse_config(&text).unwrap();
        assert_eq!(config.arena_side_m, Some(3.0));
        assert_eq!(config.reward_near_m, Some(0.5));
        assert_eq!(config.robot_radius_m, None);
        assert_eq!(config.reward_collision_m, None);
    }

    #[test]
    fn mends_old_bare_seeds_and_refuses_what_it_cannot_read() {
        let old = "[sim]\nseed = 18446744073709551615\narena_side_m = 2.0\n";
        assert_eq!(parse_config(old).unwrap().arena_side_m, Some(2.0));
        assert!(parse_config("[sim\n").is_err());
        assert!(parse_config("[sim]\narena_side_m = \"wide\"\n").is_err());
        let e = parse_config("[sim]\narena_side_m = -1.0\n").unwrap_err();
        assert!(e.contains("sim.arena_side_m"), "{e}");
        assert!(read_config(Path::new("/nonexistent/config.toml")).is_err());
        assert_eq!(
            read_config_optional(Path::new("/nonexistent/config.toml")).unwrap(),
            None
        );
    }
}
