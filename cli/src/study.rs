//! `arena paper` and `arena study FILE`: a study's stages per seed, then its report
//! (`arena_runner::study`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use arena_runner::run::{self, AgentKind, AgentLaunch};
use arena_runner::study::{SlurmOptions, StudyFile, StudyOptions, PAPER_STUDY};
use arena_server::config::ServerConfig;
use clap::{Args, ValueEnum};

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
    #[command(flatten)]
    executor: ExecutorFlags,
}

/// Where stages run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Executor {
    /// This machine, up to --jobs stages at once.
    Local,
    /// A Slurm cluster: one batch job per stage (docs/guide/slurm.md).
    Slurm,
}

/// `--executor` and the Slurm executor's flags.
#[derive(Args)]
struct ExecutorFlags {
    /// Where the stages run: `local` (this machine) or `slurm` (one `sbatch` job per stage,
    /// after the jobs of the stages it needs; the study directory must be on a filesystem
    /// every node sees).
    #[arg(long, value_enum, default_value = "local")]
    executor: Executor,
    /// Slurm: the partition of every job.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm: the account of every job.
    #[arg(long)]
    account: Option<String>,
    /// Slurm: the time limit of every job, in sbatch's formats (`MM`, `HH:MM:SS`, `D-HH`).
    #[arg(long, value_name = "TIME")]
    time_limit: Option<String>,
    /// Slurm: CPUs of a run's job (default: one per robot plus one for the server).
    #[arg(long, value_name = "N")]
    cpus_run: Option<usize>,
    /// Slurm: CPUs of an LSTM training's job (training is single-threaded).
    #[arg(long, value_name = "N", default_value_t = 1)]
    cpus_lstm: usize,
    /// Slurm: the memory of every job (`--mem`, e.g. 2G; default the cluster's).
    #[arg(long, value_name = "SIZE")]
    mem: Option<String>,
    /// Slurm: another sbatch option for every job, as one argument (`--sbatch-arg=--qos=long`;
    /// repeatable).
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// Slurm: print the job scripts and sbatch commands; submit and write nothing.
    #[arg(long)]
    dry_run: bool,
    /// Slurm: wait for every job, then end as the local executor does (the report, the
    /// failures). Ctrl-C stops waiting, never the jobs.
    #[arg(long)]
    wait: bool,
    /// Print each stage's status from the study directory alone (with the command's other
    /// flags, so that it finds the same study).
    #[arg(long)]
    status: bool,
    /// Run one stage, SEED/NAME, in the study directory (what each Slurm job runs).
    #[arg(long, value_name = "SEED/NAME", hide = true)]
    stage: Option<String>,
    /// Write stages.json and the report from the stages' records (the last Slurm job).
    #[arg(long, hide = true)]
    collect: bool,
}

/// What a study command was given, again, for the command line of its Slurm jobs.
enum Source<'a> {
    Paper,
    File(&'a std::path::Path),
}

fn absolute(path: &std::path::Path) -> Result<PathBuf> {
    std::path::absolute(path).with_context(|| format!("cannot resolve {}", path.display()))
}

/// `arena paper`.
pub fn paper(args: PaperArgs) -> Result<()> {
    let study = StudyFile::parse(PAPER_STUDY)?;
    run_study(
        Source::Paper,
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
        Source::File(&args.file),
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
    source: Source,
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
        args.agent_bin.clone(),
        args.python.clone(),
    )?;
    let exec = &args.executor;
    let one_stage = exec.stage.is_some() || exec.collect || exec.status;
    if one_stage && args.out.is_none() {
        bail!("--stage, --collect and --status need the study's --out DIR");
    }
    let out = args.out.clone().unwrap_or_else(|| {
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
    let slurm = exec.executor == Executor::Slurm;
    // A Slurm job runs elsewhere: every path it is given is absolute.
    let out = if slurm || one_stage {
        absolute(&out)?
    } else {
        out
    };
    if args.quick && !one_stage {
        eprintln!("--quick: the study's small version, NOT the paper's length");
    }
    let command = if slurm {
        stage_command(
            &source,
            seeds,
            turn_radps,
            agents_kind,
            &args,
            &agents,
            &out,
        )?
    } else {
        Vec::new()
    };
    let started = std::time::Instant::now();
    let opts = StudyOptions {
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
        progress_bar: !args.quiet && !one_stage,
        verbose: args.verbose,
        secure: args.secure,
    };
    if let Some(stage) = &exec.stage {
        return arena_runner::study::run_stage(opts, stage, crate::cancel_on_ctrl_c());
    }
    if exec.collect {
        let (report, failed) = arena_runner::study::collect(opts)?;
        for r in &failed {
            println!(
                "seed {} {} {}: {}",
                r.seed,
                r.stage,
                r.status,
                r.error.as_deref().unwrap_or("")
            );
        }
        println!("report: {}", report.display());
        return Ok(());
    }
    if exec.status {
        print!("{}", arena_runner::study::status(opts)?);
        return Ok(());
    }
    if !slurm {
        if exec.dry_run || exec.wait {
            bail!("--dry-run and --wait are for --executor slurm");
        }
        let report = arena_runner::study::study(opts, crate::cancel_on_ctrl_c())?;
        println!(
            "done in {:.1} s; report: {}",
            started.elapsed().as_secs_f64(),
            report.display()
        );
        return Ok(());
    }
    let options = SlurmOptions {
        partition: exec.partition.clone(),
        account: exec.account.clone(),
        time_limit: exec.time_limit.clone(),
        cpus_run: exec.cpus_run,
        cpus_lstm: exec.cpus_lstm,
        mem: exec.mem.clone(),
        sbatch_args: exec.sbatch_args.clone(),
        dry_run: exec.dry_run,
        wait: exec.wait,
        command,
    };
    let submitted = arena_runner::study::submit(opts, &options, crate::cancel_on_ctrl_c())?;
    println!("{}", submitted.message);
    if let Some(report) = submitted.report {
        if !submitted.failures.is_empty() {
            bail!(
                "{} stage(s) did not complete: {}; report: {}",
                submitted.failures.len(),
                submitted.failures.join("; "),
                report.display()
            );
        }
        println!(
            "done in {:.1} s; report: {}",
            started.elapsed().as_secs_f64(),
            report.display()
        );
    }
    Ok(())
}

/// The command line that runs a piece of this study in a Slurm job: this `arena` binary, the
/// same study and flags, every path absolute (`--stage SEED/NAME` or `--collect` is appended).
fn stage_command(
    source: &Source,
    seeds: Option<u64>,
    turn_radps: Option<f64>,
    agents_kind: Option<AgentKind>,
    args: &StudyFlags,
    agents: &AgentLaunch,
    out: &std::path::Path,
) -> Result<Vec<String>> {
    let exe = std::env::current_exe().context("cannot find the arena binary")?;
    let mut c = vec![exe.display().to_string()];
    match source {
        Source::Paper => c.push("paper".into()),
        Source::File(file) => {
            c.push("study".into());
            c.push(absolute(file)?.display().to_string());
        }
    }
    let mut flag = |name: &str, value: String| {
        c.push(name.to_string());
        c.push(value);
    };
    if let Some(n) = seeds {
        flag("--seeds", n.to_string());
    }
    if let Some(t) = turn_radps {
        flag("--turn-radps", t.to_string());
    }
    if let Some(k) = agents_kind {
        flag("--agents", k.as_str().to_string());
    }
    if let Some(t) = args.ticks {
        flag("--ticks", t.to_string());
    }
    if let Some(e) = args.epochs {
        flag("--epochs", e.to_string());
    }
    flag("--out", out.display().to_string());
    if let Some(config) = &args.config {
        flag("--config", absolute(config)?.display().to_string());
    }
    for item in &args.set {
        flag("--set", item.clone());
    }
    if !agents.rust_bin.as_os_str().is_empty() {
        flag(
            "--agent-bin",
            absolute(&agents.rust_bin)?.display().to_string(),
        );
    }
    if !agents.python.as_os_str().is_empty() {
        flag("--python", absolute(&agents.python)?.display().to_string());
    }
    for (on, name) in [
        (args.quick, "--quick"),
        (args.mcap, "--mcap"),
        (args.verbose, "--verbose"),
        (args.secure, "--secure"),
    ] {
        if on {
            c.push(name.into());
        }
    }
    c.push("--quiet".into());
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn study_args<S: AsRef<str>>(line: &[S]) -> StudyArgs {
        let line: Vec<&str> = line.iter().map(AsRef::as_ref).collect();
        match crate::Cli::try_parse_from(line).unwrap().command {
            crate::Cmd::Study(args) => args,
            _ => panic!("not arena study"),
        }
    }

    /// A job's command line asks for the same study as the submitting one: every flag that
    /// changes a stage comes through (a forgotten `--set` would change the records without
    /// changing the plan that the job checks), every path absolute, the job itself local.
    #[test]
    fn a_jobs_command_line_is_the_same_study() {
        let line = [
            "arena",
            "study",
            "s.toml",
            "--seeds",
            "3",
            "--turn-radps",
            "0.3",
            "--agents",
            "mixed",
            "--ticks",
            "500",
            "--quick",
            "--epochs",
            "2",
            "--out",
            "runs/x",
            "--config",
            "c.toml",
            "--set",
            "sim.lidar_noise_std_m=0.02",
            "--set",
            "run.flush_every_ticks=10",
            "--mcap",
            "--verbose",
            "--secure",
            "--executor",
            "slurm",
            "--partition",
            "p",
            "--jobs",
            "2",
        ];
        let args = study_args(&line);
        let agents = AgentLaunch {
            kind: AgentKind::Mixed,
            rust_bin: "bin/arena-agent".into(),
            python: "venv/python".into(),
        };
        let abs = |p: &str| absolute(std::path::Path::new(p)).unwrap();
        let command = stage_command(
            &Source::File(&args.file),
            args.seeds,
            args.turn_radps,
            args.agents,
            &args.common,
            &agents,
            &abs("runs/x"),
        )
        .unwrap();
        assert!(std::path::Path::new(&command[0]).is_absolute());
        let job = study_args(&command);
        assert_eq!(job.file, abs("s.toml"));
        assert_eq!(
            (job.seeds, job.turn_radps, job.agents),
            (Some(3), Some(0.3), Some(AgentKind::Mixed))
        );
        let (a, b) = (&args.common, &job.common);
        assert_eq!((b.ticks, b.quick, b.epochs), (a.ticks, a.quick, a.epochs));
        assert_eq!(b.out, Some(abs("runs/x")));
        assert_eq!(b.config, Some(abs("c.toml")));
        assert_eq!(b.set, a.set);
        assert_eq!(b.agent_bin, Some(abs("bin/arena-agent")));
        assert_eq!(b.python, Some(abs("venv/python")));
        assert_eq!(
            (b.mcap, b.verbose, b.secure, b.quiet),
            (true, true, true, true)
        );
        assert_eq!(
            b.executor.executor,
            Executor::Local,
            "a job runs its stage where it is"
        );
        assert_eq!(b.executor.partition, None);
    }
}
