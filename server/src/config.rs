//! The server's configuration: every parameter of the world (`[sim]`) and of the run (`[run]`),
//! read from TOML and overridden by flags. `arena serve --print-config` prints the resolved one.

use std::path::Path;

use anyhow::{bail, Context, Result};
use arena_sim::SimConfig;
use serde::{Deserialize, Serialize};

/// How the server paces ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// Tick n+1 starts when every robot has answered tick n: results do not depend on speed.
    Lockstep,
    /// Ticks follow the wall clock at `rate_hz`; late commands miss their tick.
    Realtime,
}

impl ClockMode {
    /// Lower-case name, as in the config file.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }
}

/// Parameters of one run (everything that is not the simulated world).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Number of ticks (decisions per robot) before the run ends.
    pub ticks: u64,
    /// Lockstep or real-time pacing.
    pub clock: ClockMode,
    /// Ticks per wall-clock second in real-time mode.
    pub rate_hz: f64,
    /// How long lockstep waits for a missing robot's command before the run fails.
    pub agent_timeout_secs: f64,
    /// Wall-clock period of `<arena>/status` messages.
    pub status_period_secs: f64,
    /// Records are written to disk (and flushed) every this many ticks.
    pub flush_every_ticks: u64,
    /// Ticks per metrics segment (the paper's 10 000).
    pub segment_ticks: u64,
    /// First tick of the late-run collision window (the paper's 40 000; it ends with the run).
    pub window_start_tick: u64,
    /// Ground-truth reward thresholds (frontal minimum after the action), as in the paper:
    /// −1 below `reward_collision_m`, −0.2 below `reward_near_m`, +1 otherwise.
    pub reward_collision_m: f64,
    /// See `reward_collision_m`.
    pub reward_near_m: f64,
    /// Publish the ground truth on `<arena>/truth` and the observation copies on
    /// `<arena>/truth/robot_<k>/obs`, for watchers (never read by agents).
    pub publish_truth: bool,
    /// At most this many ground-truth publications per wall-clock second (0: every tick).
    /// Watchers see the latest state (a page draws about 30 frames a second); the records
    /// have every tick whatever this is.
    pub truth_rate_hz: f64,
    /// Write the run as a ROS 2 bag, `run.mcap` (`--no-mcap`: not).
    pub mcap: bool,
    /// Fixed-length episodes of this many ticks each (docs/design.md §4.9): the last tick of
    /// every episode is its final observation (`truncated`), whose answer is not applied; the
    /// world then respawns from the next episode's seed. 0 (the default, the paper's
    /// protocol): one continuing episode, ended only by `control/reset` or the run's end.
    pub episode_ticks: u64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            ticks: 100_000,
            clock: ClockMode::Lockstep,
            rate_hz: 10.0,
            agent_timeout_secs: 60.0,
            status_period_secs: 0.5,
            flush_every_ticks: 1_000,
            segment_ticks: 10_000,
            window_start_tick: 40_000,
            reward_collision_m: 0.225,
            reward_near_m: 0.45,
            publish_truth: true,
            truth_rate_hz: 30.0,
            mcap: true,
            episode_ticks: 0,
        }
    }
}

/// The whole server configuration, as in a TOML file with `[run]` and `[sim]` tables.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Run parameters.
    pub run: RunConfig,
    /// World parameters (seed included).
    pub sim: SimConfig,
}

impl ServerConfig {
    /// Reads a TOML file; missing keys take their defaults, unknown keys are an error.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        let config: ServerConfig =
            toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))?;
        Ok(config)
    }

    /// The one resolution of a configuration, for every command: the file's values (or the
    /// defaults without one), then `flags` (a command's own typed flags), then the `--set
    /// SECTION.KEY=VALUE` items ([`crate::overrides::apply`]: the most specific last), validated.
    pub fn resolve(
        file: Option<&Path>,
        set: &[String],
        flags: impl FnOnce(&mut ServerConfig),
    ) -> Result<Self> {
        let mut config = match file {
            Some(path) => ServerConfig::from_file(path)?,
            None => ServerConfig::default(),
        };
        flags(&mut config);
        let config = crate::overrides::apply(&config, set)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value; the message names the offending key.
    pub fn validate(&self) -> Result<()> {
        let run = &self.run;
        if run.ticks == 0 {
            bail!("run.ticks must be at least 1");
        }
        if !(run.rate_hz.is_finite() && run.rate_hz > 0.0) {
            bail!("run.rate_hz must be a positive number, got {}", run.rate_hz);
        }
        if !(run.agent_timeout_secs.is_finite() && run.agent_timeout_secs > 0.0) {
            bail!(
                "run.agent_timeout_secs must be positive, got {}",
                run.agent_timeout_secs
            );
        }
        if !(run.status_period_secs.is_finite() && run.status_period_secs > 0.0) {
            bail!(
                "run.status_period_secs must be positive, got {}",
                run.status_period_secs
            );
        }
        if !(run.truth_rate_hz.is_finite() && run.truth_rate_hz >= 0.0) {
            bail!(
                "run.truth_rate_hz must be a rate >= 0 (0: every tick), got {}",
                run.truth_rate_hz
            );
        }
        if run.episode_ticks == 1 {
            bail!(
                "run.episode_ticks must be 0 (one continuing episode) or at least 2 (a first \
                 and a final observation), got 1"
            );
        }
        if run.flush_every_ticks == 0 || run.segment_ticks == 0 {
            bail!("run.flush_every_ticks and run.segment_ticks must be at least 1");
        }
        self.sim.validate().context("invalid [sim] config")?;
        Ok(())
    }

    /// The configuration as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the config is always representable as TOML")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_through_toml() {
        let config = ServerConfig::default();
        let text = config.to_toml();
        let back: ServerConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, config);
        config.validate().unwrap();
    }

    #[test]
    fn partial_file_keeps_defaults_and_unknown_keys_fail() {
        let config: ServerConfig = toml::from_str("[run]\nticks = 5\n[sim]\nseed = 9\n").unwrap();
        assert_eq!(config.run.ticks, 5);
        assert_eq!(config.sim.seed, 9);
        assert_eq!(config.sim.robot_count, SimConfig::default().robot_count);
        assert!(toml::from_str::<ServerConfig>("[run]\ntick = 5\n").is_err());
    }

    #[test]
    fn validation_names_the_key() {
        let mut config = ServerConfig::default();
        config.run.rate_hz = f64::NAN;
        let err = config.validate().unwrap_err().to_string();
        assert!(err.contains("rate_hz"), "{err}");
    }

    #[test]
    fn every_seed_is_valid_toml_and_round_trips() {
        // Study seeds are hashes: half of them are above what a TOML integer holds.
        for seed in [
            0,
            7,
            i64::MAX as u64,
            i64::MAX as u64 + 1,
            16774252387080269448,
            u64::MAX,
        ] {
            let mut config = ServerConfig::default();
            config.sim.seed = seed;
            let text = config.to_toml();
            let table: toml::Table = text.parse().unwrap_or_else(|e| panic!("{seed}: {e}"));
            let written = &table["sim"]["seed"];
            if seed <= i64::MAX as u64 {
                assert_eq!(
                    written.as_integer(),
                    Some(seed as i64),
                    "{seed}: an integer"
                );
            } else {
                assert_eq!(
                    written.as_str(),
                    Some(seed.to_string().as_str()),
                    "{seed}: a string"
                );
            }
            let back: ServerConfig = toml::from_str(&text).unwrap();
            assert_eq!(back.sim.seed, seed);
        }
        // Written by hand either way.
        let config: ServerConfig =
            toml::from_str("[sim]\nseed = \"18446744073709551615\"\n").unwrap();
        assert_eq!(config.sim.seed, u64::MAX);
        assert!(toml::from_str::<ServerConfig>("[sim]\nseed = -1\n").is_err());
        assert!(toml::from_str::<ServerConfig>("[sim]\nseed = \"x\"\n").is_err());
    }
}
