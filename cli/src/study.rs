//! `arena paper` and `arena study FILE`: a study's stages per seed, then its report
//! (`arena_runner::study`).

use std::path::PathBuf;

use anyhow::Result;
use arena_runner::run::{self, AgentKind, AgentLaunch};
use arena_runner::study::{StudyFile, StudyOptions, PAPER_STUDY};
use arena_server::config::ServerConfig;
use clap::Args;

#[derive(Args)]
pub struct PaperArgs {
    /// Number of seeds (0 … N−1); each changes spawn poses, lidar noise and agents' draws.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Turn rate of the agents' turning actions in rad/s: [-turn, 0, +turn] (default the
    /// paper's 0.15; at 0.25 m/s that is a 1.67 m turning radius in a 2.5 m arena).
    #[arg(long, default_value_t = arena_core::TURN_RADPS)]
    turn_radps: f64,
    /// Agents' language: rust, python, or mixed.
    #[arg(long, value_enum, default_value = "rust")]
    agents: AgentKind,
    #[command(flatten)]
    pub common: StudyFlags,
}

#[derive(Args)]
pub struct StudyArgs {
    /// The study file (TOML: a baseline and variants; see studies/ and docs/design.md §7.5).
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Number of seeds (0 … N−1; default the study file's).
    #[arg(long)]
    seeds: Option<u64>,
    /// Turn rate in rad/s of every variant that does not set its own (default the file's).
    #[arg(long)]
    turn_radps: Option<f64>,
    /// Agents' language of every variant that does not set its own: rust, python, or mixed.
    #[arg(long, value_enum)]
    agents: Option<AgentKind>,
    #[command(flatten)]
    pub common: StudyFlags,
}

/// The flags of `arena paper` and `arena study` alike.
#[derive(Args)]
pub struct StudyFlags {
    /// Ticks per run (default the study file's: 100 000, the paper's; 20 000 with --quick).
    #[arg(long)]
    ticks: Option<u64>,
    /// The study file's small version (20 000 ticks, 5 LSTM epochs unless it says otherwise):
    /// minutes, not the paper's length.
    #[arg(long)]
    quick: bool,
    /// LSTM epochs (default 50, the paper's; 5 with --quick).
    #[arg(long)]
    epochs: Option<usize>,
    /// Output directory (default runs/<study>-<id>); run again with the same one to resume.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Stages at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// TOML configuration file for the world (`[sim]`); lengths and seeds are set per stage.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Any world parameter, as SECTION.KEY=VALUE (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// The `arena-agent` executable (default: next to `arena`).
    #[arg(long, value_name = "FILE")]
    agent_bin: Option<PathBuf>,
    /// Python interpreter with `arena_agent` installed (default: the `python` beside `arena`, as
    /// in the virtual environment the wheel installed it in, else <repo>/.venv/bin/python).
    #[arg(long, value_name = "FILE")]
    python: Option<PathBuf>,
    /// Write each run's run.mcap (the run as a ROS 2 bag): off by default in a study, where
    /// 100 000-tick runs would take hundreds of MB each.
    #[arg(long)]
    mcap: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Show every stage's INFO log on the terminal too (it always goes to the stage's
    /// directory: `server.log` of a run, `train.log` of an LSTM).
    #[arg(long)]
    pub verbose: bool,
    /// Every run under the secure profile, with credentials made per run (see `arena run
    /// --secure`).
    #[arg(long)]
    secure: bool,
}

/// `arena paper`.
pub fn paper(args: PaperArgs) -> Result<()> {
    let study = StudyFile::parse(PAPER_STUDY)?;
    run_study(
        study,
        PAPER_STUDY.to_string(),
        Some(args.seeds),
        Some(args.turn_radps),
        Some(args.agents),
        args.common,
    )
}

/// `arena study FILE`.
pub fn study(args: StudyArgs) -> Result<()> {
    let (study, text) = StudyFile::read(&args.file)?;
    run_study(
        study,
        text,
        args.seeds,
        args.turn_radps,
        args.agents,
        args.common,
    )
}

/// Checks the flags, runs (or resumes) the study, prints where the report is.
fn run_study(
    study: StudyFile,
    study_text: String,
    seeds: Option<u64>,
    turn_radps: Option<f64>,
    agents_kind: Option<AgentKind>,
    args: StudyFlags,
) -> Result<()> {
    if turn_radps.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
        anyhow::bail!("--turn-radps must be a finite rate >= 0");
    }
    // A study's runs write no run.mcap unless asked (`--mcap`, or `--set run.mcap=true`).
    let config = ServerConfig::resolve(args.config.as_deref(), &args.set, |config| {
        config.run.mcap = args.mcap
    })?;
    // The launch's kind is only a default: each variant's language is in the plan.
    let agents = AgentLaunch::resolve(
        agents_kind.unwrap_or(AgentKind::Rust),
        args.agent_bin,
        args.python,
    )?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-{}",
            study.name,
            run::run_id(0).trim_end_matches("-seed0")
        ))
    });
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if args.quick {
        eprintln!("--quick: the study's small version, NOT the paper's length");
    }
    let started = std::time::Instant::now();
    let report = arena_runner::study::study(
        StudyOptions {
            study,
            study_text,
            seeds,
            ticks: args.ticks,
            quick: args.quick,
            epochs: args.epochs,
            turn_radps,
            agents_kind: agents_kind.map(|k| k.as_str().to_string()),
            out,
            jobs,
            agents,
            config,
            progress_bar: !args.quiet,
            verbose: args.verbose,
            secure: args.secure,
        },
        crate::cancel_on_ctrl_c(),
    )?;
    println!(
        "done in {:.1} s; report: {}",
        started.elapsed().as_secs_f64(),
        report.display()
    );
    Ok(())
}
