//! The protocol of `arena paper`: what it was asked for ([`PaperOptions`]), the plan written to
//! `paper.json` before anything runs ([`plan`]), and whether a directory's earlier plan can be
//! resumed ([`check_resumable`]).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Result};
use arena_records::{Choice, LstmSettings, PaperPlan, TestPlan};

use crate::config::ServerConfig;
use crate::run::AgentLaunch;

/// What `arena paper` was asked for.
pub struct PaperOptions {
    /// Turn rate of the agents' turning actions in rad/s (the paper's 0.15).
    pub turn_radps: f64,
    /// Number of seeds (0, 1, …, n−1).
    pub seeds: u64,
    /// Ticks per test; default 100 000 (20 000 with `quick`).
    pub ticks: Option<u64>,
    /// Small version.
    pub quick: bool,
    /// LSTM epochs; default 50 (5 with `quick`).
    pub epochs: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// Stages run at once.
    pub jobs: usize,
    /// How agents (and LSTM trainings) are started.
    pub agents: AgentLaunch,
    /// Base server configuration (seed and lengths are set per stage).
    pub config: ServerConfig,
    /// Draw the progress bar.
    pub progress_bar: bool,
}

/// The plan `opts` asks for.
pub fn plan(opts: &PaperOptions) -> PaperPlan {
    let ticks = opts
        .ticks
        .unwrap_or(if opts.quick { 20_000 } else { 100_000 });
    let paper_length = ticks == 100_000;
    let mut versions = BTreeMap::new();
    versions.insert(
        "arena".to_string(),
        serde_json::json!(env!("CARGO_PKG_VERSION")),
    );
    versions.insert(
        "commit".to_string(),
        serde_json::json!(env!("ARENA_GIT_COMMIT")),
    );
    versions.insert(
        "protocol".to_string(),
        serde_json::json!(arena_protocol::PROTOCOL_VERSION),
    );
    versions.insert(
        "zenoh".to_string(),
        serde_json::json!(env!("ARENA_ZENOH_VERSION")),
    );
    versions.insert(
        "rapier2d".to_string(),
        serde_json::json!(env!("ARENA_RAPIER_VERSION")),
    );
    PaperPlan {
        schema_version: arena_records::SCHEMA_VERSION,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        seeds: (0..opts.seeds).collect(),
        ticks,
        // The paper's 10 segments and its 40 % window, at any length.
        segment_ticks: if paper_length {
            10_000
        } else {
            (ticks / 10).max(1)
        },
        window_start_tick: if paper_length { 40_000 } else { ticks * 2 / 5 },
        quick: opts.quick,
        agents: opts.agents.kind.as_str().to_string(),
        turn_radps: opts.turn_radps,
        lstm: LstmSettings {
            epochs: opts.epochs.unwrap_or(if opts.quick { 5 } else { 50 }),
            ..LstmSettings::default()
        },
        tests: TestPlan::paper_tests(),
        versions,
        choices: choices(ticks, &opts.config, opts.turn_radps),
    }
}

/// Fails unless `previous` (the plan already in the directory) runs the same protocol as `plan`
/// (seeds, ticks, agents, turn rate, LSTM settings and tests), so that resuming cannot mix two
/// protocols in one directory.
pub fn check_resumable(
    previous: &PaperPlan,
    plan: &PaperPlan,
    dir: &std::path::Path,
) -> Result<()> {
    let comparable = |p: &PaperPlan| {
        (
            p.seeds.clone(),
            p.ticks,
            p.quick,
            p.agents.clone(),
            p.turn_radps,
            p.lstm.clone(),
            p.tests.clone(),
        )
    };
    if comparable(previous) != comparable(plan) {
        bail!(
            "{} holds a paper run with another protocol (seeds, ticks, agents, turn rate or LSTM \
             settings): resume it with the same flags or choose another --out",
            dir.display()
        );
    }
    Ok(())
}

fn choices(plan_ticks: u64, config: &ServerConfig, turn_radps: f64) -> Vec<Choice> {
    let c = |item: &str, value: String| Choice {
        item: item.to_string(),
        value,
    };
    let sim = &config.sim;
    vec![
        c("DQN optimizer", "Adam, lr 0.0075, betas (0.9, 0.999), eps 1e-8, no weight decay".into()),
        c("replay buffer / batch / warm-up", "10 000 transitions, batch 32, one update per tick after 1 000 transitions".into()),
        c("target network", "synced every 1 000 train steps".into()),
        c("DQN loss", "MSE on the taken action's Q".into()),
        c("DQN initialisation", "PyTorch default (Kaiming-uniform a = √5), seeded".into()),
        c("reward timing", "R_t of action a_{t-1} from the frontal minimum of observation t".into()),
        c("Cr timing", "Cr_t from the LSTM's prediction at t of the positions at t+1, in the transition (s_{t-1}, a_{t-1}, R_t, Cr_t, s_t); 0 until 20 ticks of history".into()),
        c("Cr weight k", "1".into()),
        c("state normalisation", "speed / 0.25 m/s, distances / 3.5 m, x and y / 2.5 m, θ / π".into()),
        c("frontal zones", "−70°..+70° split into thirds by ray angle (47 rays each)".into()),
        c("pose order", "self first, then the nearest other robot".into()),
        c("self-identification", "odometry tracking, bootstrapped at the first tick by matching the scan against the known walls".into()),
        c("actions", format!("0.25 m/s with turn rates [−{turn_radps}, 0, +{turn_radps}] rad/s{}", if turn_radps == arena_core::TURN_RADPS { " (the paper's)" } else { " — NOT the paper's 0.15" })),
        c("reflex", format!("frontal minimum < {} m at {} Hz: stop {} s, then turn on the spot at {} rad/s until clear", sim.reflex_threshold_m, sim.lidar_hz, sim.reflex_stop_secs, sim.reflex_turn_rate_radps)),
        c("lidar", format!("{} rays, {}–{} m, Gaussian noise σ = {} m, readings clamped to the range", sim.lidar_rays, sim.lidar_range_min_m, sim.lidar_range_max_m, sim.lidar_noise_std_m)),
        c("physics", format!("rapier2d dynamic bodies, {} substeps per second", sim.physics_hz)),
        c("LSTM data", format!("each robot's own test-1 history of the same seed ({plan_ticks} points; the paper used > 130 000)")),
        c("LSTM split and statistics", "chronological 80/20; inputs and targets standardised with the training split's mean and population std".into()),
        c("LSTM dropout masks", "seeded ChaCha8 (cannot match PyTorch's)".into()),
        c("seeds", crate::paper::stages::SEEDS_CHOICE.into()),
        c("collisions", "reflex triggers caused by the other robot, counted at onset".into()),
        c("optimum segment", "fewest collisions R1+R2; ties go to the earliest segment".into()),
        c("reward statistics", "agent-reported rewards, population standard deviation".into()),
    ]
}
