//! Reading the records of a study directory: `study.json`, `stages.json`, each run's
//! `summary.json`, `telemetry.csv`, `ticks.csv` and `config.toml`, and the LSTM stage's files.
//!
//! The record types are `arena-records`' (the writers use the same ones). A missing file is
//! `Ok(None)` (the run may be in progress, or its stage failed); a file that is present but of
//! another schema version, missing a field or a column, or with a line that does not parse, is
//! an error naming the file and the field. A torn last CSV line (a killed writer) is skipped.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::Result;
use arena_records::{read_csv, read_json, read_json_optional, TelemetryRow};

pub use arena_records::{
    EpochLoss, EventTotals, LstmOutcome, Metrics, RobotSegment, RunStatus, RunSummary, Segment,
    SelfIdScore, StageRecord, StageStatus, StagesFile, StudyPlan, TickRow, VariantPlan, Window,
    LOSSES_FILE_SUFFIX,
};

/// One robot's rewards over a run: (tick, reward), in tick order.
pub type RewardSeries = Vec<(u64, f64)>;

/// Paths of a run directory.
pub fn run_dir(dir: &Path, seed: u64, test: &str) -> PathBuf {
    dir.join(format!("seed_{seed}")).join(test)
}

/// A seed's directory of LSTMs, `group` being [`arena_records::lstm_dir_name`]'s
/// `lstm/<baseline>-<inputs>` (as [`VariantPlan::lstm_dir`] gives it).
pub fn lstm_dir(dir: &Path, seed: u64, group: &str) -> PathBuf {
    dir.join(format!("seed_{seed}")).join(group)
}

/// `DIR/study.json` (required: `arena study` and `arena paper` write it before anything runs).
pub fn read_study(dir: &Path) -> Result<StudyPlan> {
    Ok(read_json(&dir.join("study.json"))?)
}

/// `DIR/stages.json`, if present.
pub fn read_stages(dir: &Path) -> Result<Option<Vec<StageRecord>>> {
    Ok(read_json_optional::<StagesFile>(&dir.join("stages.json"))?.map(|f| f.stages))
}

/// A run's `summary.json`, if present.
pub fn read_summary(run: &Path) -> Result<Option<RunSummary>> {
    Ok(read_json_optional(&run.join("summary.json"))?)
}

/// The outcome record `lstm/robot_<k>.json`, if present.
pub fn read_lstm_outcome(lstm: &Path, robot: usize) -> Result<Option<LstmOutcome>> {
    Ok(read_json_optional(
        &lstm.join(format!("robot_{robot}.json")),
    )?)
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

/// `lstm/robot_<k>.safetensors.losses.csv`, if present.
pub fn read_losses(lstm: &Path, robot: usize) -> Result<Option<Vec<EpochLoss>>> {
    let path = lstm.join(format!("robot_{robot}.safetensors{LOSSES_FILE_SUFFIX}"));
    Ok(read_csv(&path)?)
}

/// Groups rows by robot, in file order.
fn per_robot<T>(rows: Vec<T>, robot: impl Fn(&T) -> usize) -> Vec<Vec<T>> {
    let mut out: Vec<Vec<T>> = Vec::new();
    for row in rows {
        let k = robot(&row);
        if out.len() <= k {
            out.resize_with(k + 1, Vec::new);
        }
        out[k].push(row);
    }
    out
}

/// What one robot's agent reported over a run (`telemetry.csv`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotTelemetry {
    /// (tick, reward), in tick order.
    pub rewards: RewardSeries,
    /// Every Cr the agent reported, in tick order.
    pub cr: Vec<f64>,
}

/// Per robot, the rewards and Cr values its agent reported. `None` when the file is missing.
pub fn read_telemetry(run: &Path) -> Result<Option<Vec<RobotTelemetry>>> {
    let Some(rows) = read_csv::<TelemetryRow>(&run.join("telemetry.csv"))? else {
        return Ok(None);
    };
    let mut out: Vec<RobotTelemetry> = Vec::new();
    for row in rows {
        if out.len() <= row.robot {
            out.resize_with(row.robot + 1, RobotTelemetry::default);
        }
        let robot = &mut out[row.robot];
        if let Some(r) = row.telemetry.reward {
            robot.rewards.push((row.telemetry.tick, r));
        }
        if let Some(cr) = row.telemetry.cr {
            robot.cr.push(cr);
        }
    }
    Ok(Some(out))
}

/// Per robot, its rows of `ticks.csv` in tick order. `None` when the file is missing.
pub fn read_ticks(run: &Path) -> Result<Option<Vec<Vec<TickRow>>>> {
    Ok(read_csv::<TickRow>(&run.join("ticks.csv"))?.map(|rows| per_robot(rows, |r| r.robot)))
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

/// A run's `config.toml` (`arena_records::read_config`, the file's one reader): defaults for
/// whatever it lacks, or for a run without the file (a stage that never started); an
/// unreadable file is an error naming it.
pub fn read_run_config(run: &Path) -> Result<RunConfig> {
    let defaults = RunConfig::default();
    let Some(config) = arena_records::read_config_optional(&run.join(arena_records::CONFIG_FILE))?
    else {
        return Ok(defaults);
    };
    Ok(RunConfig {
        arena_side_m: config.arena_side_m.unwrap_or(defaults.arena_side_m),
        reward_collision_m: config
            .reward_collision_m
            .unwrap_or(defaults.reward_collision_m),
        reward_near_m: config.reward_near_m.unwrap_or(defaults.reward_near_m),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_with_a_seed_toml_cannot_hold_still_gives_its_own_numbers() {
        let dir = std::env::temp_dir().join(format!("arena-report-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let config = |seed: &str| {
            format!(
                "[run]\nreward_collision_m = 0.3\nreward_near_m = 0.6\n\n[sim]\nseed = {seed}\n\
                 arena_side_m = 5.0\n"
            )
        };
        let expected = RunConfig {
            arena_side_m: 5.0,
            reward_collision_m: 0.3,
            reward_near_m: 0.6,
        };
        // As servers wrote it before (invalid TOML), as they write it now, and a small seed.
        for seed in ["16774252387080269448", "\"16774252387080269448\"", "7"] {
            std::fs::write(dir.join("config.toml"), config(seed)).unwrap();
            assert_eq!(read_run_config(&dir).unwrap(), expected, "seed = {seed}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
