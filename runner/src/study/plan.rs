//! The protocol of `arena study` (and `arena paper`, the paper's study): the study file
//! ([`StudyFile`], TOML), what the command was asked for ([`StudyOptions`]), the plan written to
//! `study.json` before anything runs ([`plan`]), and whether a directory's earlier plan can be
//! resumed ([`check_resumable`]).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use arena_records::{Choice, LstmSettings, StudyPlan, VariantPlan};
use serde::Deserialize;

use crate::run::AgentLaunch;
use arena_server::config::ServerConfig;

/// The paper's study file (tests 1–4), which `arena paper` runs.
pub const PAPER_STUDY: &str = include_str!("../../../studies/paper.toml");

/// A study file: a baseline and its variants (docs/design.md §7.5 documents every key).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// The study's name.
    pub name: String,
    /// What it asks.
    #[serde(default)]
    pub description: String,
    /// Default number of seeds (`--seeds` overrides; 1 if neither).
    pub seeds: Option<u64>,
    /// Ticks per run (default 100 000, the paper's).
    pub ticks: Option<u64>,
    /// Default turn rate of every variant in rad/s (default the paper's 0.15).
    pub turn_radps: Option<f64>,
    /// Default agents' language of every variant: rust, python or mixed (default rust).
    pub agents: Option<String>,
    /// LSTM training.
    #[serde(default)]
    pub lstm: LstmFile,
    /// The small version run by `--quick`.
    #[serde(default)]
    pub quick: QuickFile,
    /// The variants, baselines before the variants that name them.
    #[serde(rename = "variant", default)]
    pub variants: Vec<VariantFile>,
}

/// `[lstm]` of a study file.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmFile {
    /// Epochs (default 50, the paper's).
    pub epochs: Option<usize>,
}

/// `[quick]` of a study file: what `--quick` changes.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuickFile {
    /// Seeds (default 1; `--seeds` overrides).
    pub seeds: Option<u64>,
    /// Ticks per run (default 20 000).
    pub ticks: Option<u64>,
    /// LSTM epochs (default 5).
    pub epochs: Option<usize>,
    /// Only these variants (default all; their baselines are added).
    pub variants: Option<Vec<String>>,
}

/// `[[variant]]` of a study file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantFile {
    /// Directory name of its runs: letters, digits, `_` and `-`.
    pub name: String,
    /// The variant it is compared with and whose history trains its LSTMs (none: a baseline).
    pub baseline: Option<String>,
    /// `none` (default), `lstm` or `hindsight`.
    pub anticipation: Option<String>,
    /// Agents' language (default the study's).
    pub agents: Option<String>,
    /// Turn rate in rad/s (default the study's).
    pub turn_radps: Option<f64>,
    /// Agent options by long name with underscores: `metric`, `k`, `cr_credit`, thresholds, …
    #[serde(default)]
    pub agent: BTreeMap<String, toml::Value>,
    /// World settings as `"section.key" = value`.
    #[serde(default)]
    pub world: BTreeMap<String, toml::Value>,
    /// Draws (default 1: common random numbers with every other variant of draws 1).
    pub draws: Option<u32>,
    /// At most this many of the study's seeds.
    pub seeds: Option<u64>,
    /// The paper's Table 1 row of this configuration (`test1` … `test4`).
    pub paper_row: Option<String>,
    /// The agents' policy (default `dqn`): a scripted one (`avoid`, `orca`, `random`,
    /// `straight`) makes the variant a row of classical baselines, compared with its baseline.
    pub policy: Option<String>,
    /// A primary comparison (the study's correction is applied to the primaries only).
    pub primary: Option<bool>,
}

/// The policies a variant may run: the learning agent and the scripted baselines (the agent's
/// declaration).
pub use arena_agent_rs::options::POLICIES;

/// Agent options a study cannot set: the study sets them per stage.
const RESERVED_AGENT_OPTIONS: &[&str] = &[
    "robot",
    "policy",
    "seed",
    "turn_radps",
    "anticipation",
    "model",
    "record",
    "agent_record",
    "save_model",
    "load_model",
    "connect",
    "listen",
    "mode",
    "prefix",
    "cfg",
    "secure",
];

impl StudyFile {
    /// Parses a study file's text.
    pub fn parse(text: &str) -> Result<StudyFile> {
        let file: StudyFile = toml::from_str(text).context("not a valid study file")?;
        if file.variants.is_empty() {
            bail!("a study needs at least one [[variant]]");
        }
        Ok(file)
    }

    /// Reads and parses `path`.
    pub fn read(path: &std::path::Path) -> Result<(StudyFile, String)> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let file = StudyFile::parse(&text).with_context(|| path.display().to_string())?;
        Ok((file, text))
    }
}

/// What `arena study` (or `arena paper`) was asked for.
pub struct StudyOptions {
    /// The study file, parsed, and its text.
    pub study: StudyFile,
    /// The study file's text (recorded in `study.json`).
    pub study_text: String,
    /// Number of seeds (0, 1, …, n−1); `None`: the study file's.
    pub seeds: Option<u64>,
    /// Ticks per run; `None`: the study file's.
    pub ticks: Option<u64>,
    /// The study file's small version.
    pub quick: bool,
    /// LSTM epochs; `None`: the study file's.
    pub epochs: Option<usize>,
    /// The turn rate of every variant that does not set its own; `None`: the study file's.
    pub turn_radps: Option<f64>,
    /// The agents' language of every variant that does not set its own; `None`: the file's.
    pub agents_kind: Option<String>,
    /// Output directory.
    pub out: PathBuf,
    /// Stages run at once.
    pub jobs: usize,
    /// How agents (and LSTM trainings) are started (its kind is the study's default).
    pub agents: AgentLaunch,
    /// Base server configuration (seed and lengths are set per stage; variants add theirs).
    pub config: ServerConfig,
    /// Draw the progress bar.
    pub progress_bar: bool,
    /// Each run's INFO log on the terminal too (`--verbose`; it always goes to its
    /// `server.log`).
    pub verbose: bool,
    /// Every run under the secure profile, with credentials made per run (`--secure`,
    /// [`crate::run::RunOptions::secure`]).
    pub secure: bool,
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        && name != "lstm"
}

/// A TOML value as the command-line argument it stands for.
fn option_value(value: &toml::Value) -> Result<String> {
    Ok(match value {
        toml::Value::String(s) => s.clone(),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(f) => f.to_string(),
        toml::Value::Boolean(b) => b.to_string(),
        other => bail!("{other} is not a string, number or boolean"),
    })
}

/// The plan `opts` asks for, checked: names, baselines, languages, anticipation kinds, agent
/// options and world settings (applied to the base configuration once, so a bad key fails
/// before anything runs).
pub fn plan(opts: &StudyOptions) -> Result<StudyPlan> {
    let file = &opts.study;
    let quick = &file.quick;
    let ticks = opts.ticks.unwrap_or(if opts.quick {
        quick.ticks.unwrap_or(20_000)
    } else {
        file.ticks.unwrap_or(100_000)
    });
    if ticks == 0 {
        bail!("ticks must be at least 1");
    }
    let seed_count = opts
        .seeds
        .or(if opts.quick { quick.seeds } else { None })
        .or(file.seeds)
        .unwrap_or(1);
    if seed_count == 0 {
        bail!("--seeds must be at least 1");
    }
    let epochs = opts.epochs.unwrap_or(if opts.quick {
        quick.epochs.unwrap_or(5)
    } else {
        file.lstm.epochs.unwrap_or(50)
    });
    let default_turn = opts
        .turn_radps
        .or(file.turn_radps)
        .unwrap_or(arena_core::TURN_RADPS);
    let default_agents = opts
        .agents_kind
        .clone()
        .or(file.agents.clone())
        .unwrap_or_else(|| "rust".into());

    // Which variants: all, or --quick's subset with the baselines they need.
    let mut wanted: BTreeSet<String> = match (&quick.variants, opts.quick) {
        (Some(names), true) => names.iter().cloned().collect(),
        _ => file.variants.iter().map(|v| v.name.clone()).collect(),
    };
    for name in wanted.clone() {
        if !file.variants.iter().any(|v| v.name == name) {
            bail!("[quick] variants: no variant named {name:?}");
        }
    }
    loop {
        let needed: Vec<String> = file
            .variants
            .iter()
            .filter(|v| wanted.contains(&v.name))
            .filter_map(|v| v.baseline.clone())
            .filter(|b| !wanted.contains(b))
            .collect();
        if needed.is_empty() {
            break;
        }
        wanted.extend(needed);
    }

    let mut variants: Vec<VariantPlan> = Vec::new();
    for v in file.variants.iter().filter(|v| wanted.contains(&v.name)) {
        let at = |what: String| format!("variant {:?}: {what}", v.name);
        if !valid_name(&v.name) {
            bail!(at(
                "a name is 1–64 letters, digits, '_' or '-' (and not \"lstm\")".into()
            ));
        }
        if variants.iter().any(|p| p.name == v.name) {
            bail!(at("the name is used twice".into()));
        }
        let agents = v.agents.clone().unwrap_or_else(|| default_agents.clone());
        if crate::run::AgentKind::parse(&agents).is_none() {
            bail!(at(format!(
                "agents {agents:?}: expected rust, python or mixed"
            )));
        }
        let turn_radps = v.turn_radps.unwrap_or(default_turn);
        if !(turn_radps.is_finite() && turn_radps >= 0.0) {
            bail!(at("turn_radps must be a finite rate >= 0".into()));
        }
        let anticipation = v.anticipation.clone().unwrap_or_else(|| "none".into());
        if !arena_core::CrSource::CLI_CHOICES.contains(&anticipation.as_str()) {
            bail!(at(format!(
                "anticipation {anticipation:?}: expected one of {}",
                arena_core::CrSource::CLI_CHOICES.join(", ")
            )));
        }
        let policy = v.policy.clone().unwrap_or_else(|| "dqn".into());
        if !POLICIES.contains(&policy.as_str()) {
            bail!(at(format!(
                "policy {policy:?}: expected one of {}",
                POLICIES.join(", ")
            )));
        }
        if policy != "dqn" && (anticipation != "none" || !v.agent.is_empty()) {
            bail!(at(format!(
                "policy {policy:?} is scripted: it takes no anticipation and no agent options"
            )));
        }
        let mut agent_options = BTreeMap::new();
        for (key, value) in &v.agent {
            if RESERVED_AGENT_OPTIONS.contains(&key.as_str()) {
                bail!(at(format!(
                    "agent option {key:?} is set by the study itself (use the variant's own key \
                     where there is one: turn_radps, anticipation, agents)"
                )));
            }
            if !arena_agent_rs::options::is_run_option(key) {
                bail!(at(format!(
                    "agent option {key:?}: no option of the agent has that name (long names with \
                     underscores, as in `arena-agent --help`: metric, k, cr_credit, …)"
                )));
            }
            let value =
                option_value(value).map_err(|e| anyhow::anyhow!(at(format!("{key}: {e}"))))?;
            agent_options.insert(key.clone(), value);
        }
        let mut world = BTreeMap::new();
        for (key, value) in &v.world {
            world.insert(key.clone(), option_value(value)?);
        }
        let assignments: Vec<String> = world.iter().map(|(k, v)| format!("{k}={v}")).collect();
        arena_server::overrides::apply(&opts.config, &assignments)
            .map_err(|e| anyhow::anyhow!(at(format!("world: {e:#}"))))?;
        let seeds_here = v.seeds.map_or(seed_count, |n| n.min(seed_count));
        if seeds_here == 0 {
            bail!(at("seeds must be at least 1".into()));
        }
        if let Some(base) = &v.baseline {
            let Some(b) = variants.iter().find(|p| &p.name == base) else {
                bail!(at(format!(
                    "baseline {base:?} is not a variant listed before it"
                )));
            };
            if b.has_anticipation() {
                bail!(at(format!(
                    "baseline {base:?} has anticipation; a baseline runs without"
                )));
            }
            if anticipation == "lstm" && b.policy != "dqn" {
                bail!(at(format!(
                    "baseline {base:?} runs policy {:?}: LSTMs learn from a DQN's history",
                    b.policy
                )));
            }
            if (seeds_here as usize) > b.seeds.len() {
                bail!(at(format!(
                    "runs {seeds_here} seeds but its baseline {base:?} only {}",
                    b.seeds.len()
                )));
            }
        } else if anticipation == "lstm" {
            bail!(at(
                "LSTM anticipation needs a baseline (whose history trains the LSTMs)".into()
            ));
        }
        if let Some(row) = &v.paper_row {
            if arena_report::analysis::paper_row(row).is_none() {
                bail!(at(format!("paper_row {row:?}: expected test1 … test4")));
            }
        }
        let lstm_inputs = (anticipation == "lstm").then(|| {
            if agent_options.get("cr_credit").map(String::as_str) == Some("chosen_action") {
                "action".to_string()
            } else {
                "observed".to_string()
            }
        });
        variants.push(VariantPlan {
            name: v.name.clone(),
            agents,
            turn_radps,
            anticipation,
            agent_options,
            world,
            baseline: v.baseline.clone(),
            lstm_inputs,
            draws: v.draws.unwrap_or(1),
            seeds: (0..seeds_here).collect(),
            paper_row: v.paper_row.clone(),
            policy,
            primary: v.primary.unwrap_or(false),
        });
    }

    let paper_length = ticks == 100_000;
    let mut versions = BTreeMap::new();
    for (key, value) in arena_server::build::VERSIONS {
        versions.insert(key.to_string(), serde_json::json!(value));
    }
    versions.insert(
        "protocol".to_string(),
        serde_json::json!(arena_protocol::PROTOCOL_VERSION),
    );
    Ok(StudyPlan {
        schema_version: arena_records::SCHEMA_VERSION,
        command: arena_records::command_line(std::env::args()),
        name: file.name.clone(),
        description: file.description.trim().to_string(),
        study_file: opts.study_text.clone(),
        seeds: (0..seed_count).collect(),
        ticks,
        // The paper's 10 segments and its 40 % window, at any length.
        segment_ticks: if paper_length {
            10_000
        } else {
            (ticks / 10).max(1)
        },
        window_start_tick: if paper_length { 40_000 } else { ticks * 2 / 5 },
        quick: opts.quick,
        lstm: LstmSettings {
            epochs,
            ..LstmSettings::default()
        },
        choices: choices(ticks, &opts.config, &variants),
        variants,
        versions,
    })
}

/// Fails unless `previous` (the plan already in the directory) runs the same protocol as `plan`
/// (seeds, ticks, LSTM settings and variants — in any order: the order only says which stages
/// start first), so that resuming cannot mix two protocols in one directory.
pub fn check_resumable(
    previous: &StudyPlan,
    plan: &StudyPlan,
    dir: &std::path::Path,
) -> Result<()> {
    let comparable = |p: &StudyPlan| {
        let mut variants = p.variants.clone();
        variants.sort_by(|a, b| a.name.cmp(&b.name));
        (p.seeds.clone(), p.ticks, p.quick, p.lstm.clone(), variants)
    };
    if comparable(previous) != comparable(plan) {
        bail!(
            "{} holds a study with another protocol (seeds, ticks, LSTM settings or variants): \
             resume it with the same study file and flags, or choose another --out",
            dir.display()
        );
    }
    Ok(())
}

/// How one variant is configured, in words (the report's choices).
pub fn describe_variant(v: &VariantPlan) -> String {
    let mut parts = vec![format!(
        "{} agents, turns ±{} rad/s",
        v.agents, v.turn_radps
    )];
    if v.policy != "dqn" {
        parts.push(format!("scripted policy {}", v.policy));
    }
    if v.primary {
        parts.push("primary comparison".to_string());
    }
    parts.push(match v.anticipation.as_str() {
        "none" => "no anticipation".to_string(),
        "lstm" => format!(
            "LSTM anticipation (LSTMs trained on {}'s history, inputs {})",
            v.baseline.as_deref().unwrap_or("?"),
            v.lstm_inputs.as_deref().unwrap_or("observed")
        ),
        other => format!("{other} anticipation (no LSTM)"),
    });
    for (k, value) in &v.agent_options {
        parts.push(format!("{k} {value}"));
    }
    for (k, value) in &v.world {
        parts.push(format!("world {k} = {value}"));
    }
    if let Some(b) = &v.baseline {
        parts.push(format!("compared with {b}"));
    }
    parts.push(format!("draws {}", v.draws));
    parts.push(format!("{} seed(s)", v.seeds.len()));
    parts.join("; ")
}

fn choices(plan_ticks: u64, config: &ServerConfig, variants: &[VariantPlan]) -> Vec<Choice> {
    let c = |item: &str, value: String| Choice {
        item: item.to_string(),
        value,
    };
    let sim = &config.sim;
    let turns: BTreeSet<String> = variants.iter().map(|v| v.turn_radps.to_string()).collect();
    let paper_turn = variants
        .iter()
        .all(|v| v.turn_radps == arena_core::TURN_RADPS);
    let mut out = vec![
        c("DQN optimizer", "Adam, lr 0.0075, betas (0.9, 0.999), eps 1e-8, no weight decay".into()),
        c("replay buffer / batch / warm-up", "10 000 transitions, batch 32, one update per tick after 1 000 transitions".into()),
        c("target network", "synced every 1 000 train steps".into()),
        c("DQN loss", "MSE on the taken action's Q".into()),
        c("DQN initialisation", "PyTorch default (Kaiming-uniform a = √5), seeded".into()),
        c("reward timing", "R_t of action a_{t-1} from the frontal minimum of observation t".into()),
        c("Cr timing (cr_credit previous_action, the default)", "Cr_t from the LSTM's prediction at t of the positions at t+1, in the transition (s_{t-1}, a_{t-1}, R_t, Cr_t, s_t); 0 until 20 ticks of history".into()),
        c("Cr timing (cr_credit chosen_action)", "after a_t is chosen, the LSTM predicts the positions at t+1 from the window whose velocities are those that followed each row (the last one a_t's commanded velocity; trained on the measured ones); that Cr goes to a_t's transition".into()),
        c("hindsight anticipation", "the positions observed at the predicted tick (self and nearest other) instead of a prediction; with previous_action the transition waits one tick for them".into()),
        c("Cr weight k, thresholds, values", "the paper's (k 1; 0.225 / 0.45; −0.2 / 0 / +0.2) unless a variant sets them (see the variants)".into()),
        c("state normalisation", "speed / 0.25 m/s, distances / 3.5 m, x and y / 2.5 m, θ / π".into()),
        c("frontal zones", "−70°..+70° split into thirds by ray angle (47 rays each)".into()),
        c("pose order", "self first, then the nearest other robot".into()),
        c("self-identification", "odometry tracking, bootstrapped at the first tick by matching the scan against the known walls".into()),
        c("actions", format!("0.25 m/s with turn rates ±{} rad/s{}", turns.into_iter().collect::<Vec<_>>().join(" or "), if paper_turn { " (the paper's)" } else { " — the paper's is 0.15" })),
        c("reflex", format!("frontal minimum < {} m at {} Hz: stop {} s, then turn on the spot at {} rad/s until clear", sim.reflex_threshold_m, sim.lidar_hz, sim.reflex_stop_secs, sim.reflex_turn_rate_radps)),
        c("lidar", format!("{} rays, {}–{} m, Gaussian noise σ = {} m, readings clamped to the range", sim.lidar_rays, sim.lidar_range_min_m, sim.lidar_range_max_m, sim.lidar_noise_std_m)),
        c("physics", format!("rapier2d dynamic bodies, {} substeps per second", sim.physics_hz)),
        c("LSTM data", format!("each robot's own history of its baseline, same seed ({plan_ticks} points; the paper used > 130 000)")),
        c("LSTM split and statistics", "chronological 80/20; inputs and targets standardised with the training split's mean and population std".into()),
        c("LSTM dropout masks", "seeded ChaCha8 (cannot match PyTorch's)".into()),
        c("seeds", crate::study::stages::SEEDS_CHOICE.into()),
        c("collisions", "reflex triggers caused by the other robot, counted at onset".into()),
        c("optimum segment", "fewest collisions R1+R2; ties go to the earliest segment".into()),
        c("reward statistics", "agent-reported rewards, population standard deviation".into()),
    ];
    for v in variants {
        out.push(c(&format!("variant {}", v.name), describe_variant(v)));
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::run::AgentKind;

    pub(crate) fn options(text: &str, quick: bool) -> StudyOptions {
        StudyOptions {
            study: StudyFile::parse(text).unwrap(),
            study_text: text.into(),
            seeds: None,
            ticks: None,
            quick,
            epochs: None,
            turn_radps: None,
            agents_kind: None,
            out: PathBuf::from("/nonexistent"),
            jobs: 1,
            agents: AgentLaunch {
                kind: AgentKind::Rust,
                rust_bin: PathBuf::new(),
                python: PathBuf::new(),
            },
            config: ServerConfig::default(),
            progress_bar: false,
            verbose: false,
            secure: false,
        }
    }

    fn error(text: &str) -> String {
        match StudyFile::parse(text) {
            Err(e) => format!("{e:#}"),
            Ok(_) => format!("{:#}", plan(&options(text, false)).unwrap_err()),
        }
    }

    #[test]
    fn the_paper_study_is_the_papers_four_tests() {
        let plan = plan(&options(PAPER_STUDY, false)).unwrap();
        let names: Vec<&str> = plan.variants.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["test1", "test2", "test3", "test4"]);
        assert_eq!(plan.ticks, 100_000);
        assert_eq!(plan.lstm.epochs, 50);
        let v = &plan.variants;
        assert_eq!(v[0].anticipation, "none");
        assert_eq!(v[1].agent_options["metric"], "manhattan");
        assert_eq!(v[2].agent_options["metric"], "squared_euclidean");
        assert_eq!(v[3].agent_options, v[2].agent_options);
        assert_eq!(
            v.iter().map(|v| v.draws).collect::<Vec<_>>(),
            [1, 1, 1, 4],
            "tests 1-3 share their draws, test 4 is a replicate"
        );
        assert!(v[1..].iter().all(|t| t.baseline.as_deref() == Some("test1")
            && t.lstm_inputs.as_deref() == Some("observed")));
        assert_eq!(
            v[1].agent_args(),
            [
                "--policy",
                "dqn",
                "--turn-radps",
                "0.15",
                "--anticipation",
                "lstm",
                "--metric",
                "manhattan"
            ]
        );
        let quick = super::plan(&options(PAPER_STUDY, true)).unwrap();
        assert_eq!((quick.ticks, quick.lstm.epochs), (20_000, 5));
        assert_eq!(quick.window_start_tick, 8_000);
    }

    #[test]
    fn the_checked_in_anticipation_study_plans() {
        let text = include_str!("../../../studies/anticipation.toml");
        let full = plan(&options(text, false)).unwrap();
        assert_eq!(full.seeds.len(), 8);
        assert_eq!(full.ticks, 100_000);
        assert_eq!(full.lstm.epochs, 50);
        let by = |name: &str| full.variants.iter().find(|v| v.name == name).unwrap();
        assert_eq!(by("baseline").turn_radps, 0.5);
        assert_eq!(by("sqe_k1_015").turn_radps, 0.15);
        assert_eq!(by("sqe_k1_015").seeds.len(), 4);
        assert_eq!(by("sqe_k1_015").baseline.as_deref(), Some("baseline_015"));
        assert_eq!(by("sqe_k1_aware").lstm_inputs.as_deref(), Some("action"));
        assert_eq!(by("sqe_k1_hindsight").lstm_inputs, None);
        assert!(
            full.variants.iter().all(|v| v.draws == 1),
            "one paired design"
        );
        let quick = plan(&options(text, true)).unwrap();
        assert_eq!(
            (quick.seeds.len(), quick.ticks, quick.lstm.epochs),
            (2, 6000, 3)
        );
        assert_eq!(quick.variants.len(), 6, "five variants and their baseline");
    }

    #[test]
    fn overrides_and_quick_subsets() {
        let text = r#"
            name = "s"
            seeds = 8
            turn_radps = 0.5
            [quick]
            seeds = 2
            ticks = 3000
            variants = ["aware"]
            [[variant]]
            name = "base"
            [[variant]]
            name = "slow"
            turn_radps = 0.15
            seeds = 4
            [[variant]]
            name = "aware"
            baseline = "base"
            anticipation = "lstm"
            agent = { cr_credit = "chosen_action", k = 3, danger_threshold = 0.45 }
            world = { "sim.lidar_noise_std_m" = 0.02 }
        "#;
        let full = plan(&options(text, false)).unwrap();
        assert_eq!(full.seeds.len(), 8);
        assert_eq!(full.variants[1].seeds, [0, 1, 2, 3]);
        assert_eq!(full.variants[1].turn_radps, 0.15);
        let aware = &full.variants[2];
        assert_eq!(aware.turn_radps, 0.5);
        assert_eq!(aware.lstm_inputs.as_deref(), Some("action"));
        assert_eq!(aware.agent_options["k"], "3");
        assert_eq!(aware.agent_options["danger_threshold"], "0.45");
        assert_eq!(aware.world["sim.lidar_noise_std_m"], "0.02");
        assert!(aware
            .agent_args()
            .windows(2)
            .any(|w| w == ["--cr-credit", "chosen_action"]));
        let quick = plan(&options(text, true)).unwrap();
        let names: Vec<&str> = quick.variants.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["base", "aware"], "the subset and its baseline");
        assert_eq!((quick.seeds.len(), quick.ticks), (2, 3000));
        let mut opts = options(text, false);
        opts.turn_radps = Some(0.25);
        opts.seeds = Some(3);
        let over = plan(&opts).unwrap();
        assert_eq!(over.variants[0].turn_radps, 0.25);
        assert_eq!(
            over.variants[1].turn_radps, 0.15,
            "a variant's own rate stays"
        );
        assert_eq!(over.variants[1].seeds.len(), 3);
    }

    #[test]
    fn bad_study_files_say_what_is_wrong() {
        let v = |body: &str| format!("name = \"s\"\n[[variant]]\nname = \"base\"\n{body}");
        assert!(error("name = \"s\"").contains("at least one [[variant]]"));
        assert!(error(&v("colour = 1")).contains("colour"));
        assert!(
            error(&v("[[variant]]\nname = \"x\"\nanticipation = \"lstm\""))
                .contains("needs a baseline")
        );
        assert!(error(&v("[[variant]]\nname = \"x\"\nbaseline = \"nope\""))
            .contains("not a variant listed before it"));
        assert!(error(&v("[[variant]]\nname = \"base\"")).contains("used twice"));
        assert!(error(&v("agent = { seed = 3 }")).contains("set by the study itself"));
        assert!(error(&v("world = { \"sim.no_such_key\" = 3 }")).contains("no_such_key"));
        assert!(error(&v("agents = \"java\"")).contains("rust, python or mixed"));
        assert!(error(&v("anticipation = \"psychic\""))
            .contains("none, lstm, hindsight, present, constant_velocity"));
        assert!(error(&v("policy = \"telepathy\"")).contains("dqn, straight, random, avoid, orca"));
        // Agent options are the agent's own (`arena_agent_rs::options`), refused before any run.
        assert!(error(&v("agent = { metrics = \"manhattan\" }")).contains("no option of the agent"));
        assert!(error(&v("agent = { \"cr-credit\" = \"chosen_action\" }")).contains("no option"));
        assert!(error(&v("policy = \"avoid\"\nanticipation = \"present\"")).contains("scripted"));
        assert!(error(&v(
            "policy = \"avoid\"\n[[variant]]\nname = \"y\"\nbaseline = \"base\"\nanticipation = \"lstm\""
        ))
        .contains("LSTMs learn from a DQN's history"));
        assert!(error(
            &v("[[variant]]\nname = \"x\"\nbaseline = \"base\"\nanticipation = \"hindsight\"\n[[variant]]\nname = \"y\"\nbaseline = \"x\"")
        )
        .contains("has anticipation"));
        assert!(error("name = \"s\"\n[[variant]]\nname = \"a b\"").contains("letters"));
        assert!(error(&v("paper_row = \"test9\"")).contains("test1"));
    }

    #[test]
    fn only_the_same_protocol_resumes() {
        let a = plan(&options(PAPER_STUDY, false)).unwrap();
        let mut b = a.clone();
        b.command = "another command line".into();
        b.variants.swap(1, 2);
        check_resumable(&a, &b, std::path::Path::new("d")).unwrap();
        b.variants[2].agent_options.insert("k".into(), "3".into());
        assert!(check_resumable(&a, &b, std::path::Path::new("d")).is_err());
    }
}
