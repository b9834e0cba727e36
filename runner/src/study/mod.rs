//! `arena study FILE`: a baseline and its variants (a study file, TOML) for one or more seeds,
//! in one command; `arena paper` runs the paper's study file (`studies/paper.toml`).
//!
//! Per seed: each baseline (DQN, no anticipation; its agents record their history when a
//! variant needs LSTMs) → one LSTM per robot and kind of inputs, trained on its own history of
//! that baseline → every variant's run. Shared stages run once per seed and serve every variant
//! that needs them. Stages run in parallel up to `--jobs`, each as real processes (a server and
//! one agent per robot, or `train-lstm`). The protocol is written to `DIR/study.json` first; a
//! stage whose records are complete is not run again, so the command can be re-run on the same
//! directory to resume. Stage timings go to `DIR/stages.json`.
//!
//! `plan` says what runs (the records `study.json` holds), `stages` what each stage does and
//! when its records are complete, `scheduler` in which order and how many at once on this
//! machine (the local executor); `slurm` hands the same stage graph to a Slurm cluster, one
//! batch job per stage, each running one stage through the `arena` binary ([`run_stage`]).

mod plan;
pub mod scheduler;
pub mod slurm;
mod stages;

pub use plan::{check_resumable, describe_variant, plan, StudyFile, StudyOptions, PAPER_STUDY};
pub use slurm::SlurmOptions;
pub use stages::{Study, Task};

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use arena_records::{write_json_atomic, StudyPlan};

use scheduler::{Pool, StageLog};

/// Runs (or resumes) the study and writes the report. Fails if a stage failed, after doing
/// every stage that did not depend on it.
pub fn study(opts: StudyOptions, cancel: Arc<AtomicBool>) -> Result<PathBuf> {
    let study = prepare(&opts)?;
    let log = StageLog::open(opts.out.join("stages.json"))?;
    let bar = if opts.progress_bar {
        indicatif::ProgressBar::new(0)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {percent:>3}%  eta {eta}  {msg}",
        )
        .expect("valid template"),
    );
    let tasks = study.tasks();
    let study = Arc::new(study);
    let pool = Pool {
        jobs: opts.jobs,
        cancel: cancel.clone(),
        bar,
    };
    let failures = scheduler::run(study, &tasks, &log, &pool)?;
    let report = arena_report::write_report(&opts.out)
        .map(|r| r.markdown)
        .context("cannot write the report")?;
    if cancel.load(Ordering::Relaxed) {
        bail!(
            "interrupted; run the same command again to resume (report so far: {})",
            report.display()
        );
    }
    if !failures.is_empty() {
        bail!(
            "{} stage(s) failed: {}; report: {}",
            failures.len(),
            failures.join("; "),
            report.display()
        );
    }
    Ok(report)
}

/// The study `opts` asks for, ready to run in its directory: the agents checked, the directory
/// made, its earlier plan (if any) checked to be the same protocol, `study.json` written.
fn prepare(opts: &StudyOptions) -> Result<Study> {
    let plan = plan(opts)?;
    check_agents(opts, &plan)?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let plan_path = opts.out.join("study.json");
    if let Some(previous) = arena_records::read_json_optional::<StudyPlan>(&plan_path)? {
        check_resumable(&previous, &plan, &opts.out)?;
    }
    write_json_atomic(&plan_path, &plan)?;
    Ok(new_study(opts, plan))
}

/// The study of a directory whose `study.json` was written by the submitting command: the plan
/// `opts` asks for must be the one on disk. Writes nothing (many stages read it at once).
fn existing(opts: &StudyOptions) -> Result<Study> {
    let plan = plan(opts)?;
    let plan_path = opts.out.join("study.json");
    let Some(previous) = arena_records::read_json_optional::<StudyPlan>(&plan_path)? else {
        bail!(
            "{} is missing on {}: a study run through Slurm needs its directory on a filesystem \
             every node sees, and its `study.json` written by the submitting command",
            plan_path.display(),
            slurm::host_name()
        );
    };
    check_resumable(&previous, &plan, &opts.out)?;
    Ok(new_study(opts, plan))
}

/// Every agent language the plan uses can be started.
fn check_agents(opts: &StudyOptions, plan: &StudyPlan) -> Result<()> {
    for kind in crate::run::AgentKind::ALL {
        if plan.variants.iter().any(|v| v.agents == kind.as_str()) {
            crate::run::AgentLaunch {
                kind,
                ..opts.agents.clone()
            }
            .check()?;
        }
    }
    Ok(())
}

fn new_study(opts: &StudyOptions, plan: StudyPlan) -> Study {
    Study {
        robots: opts.config.sim.robot_count,
        out: opts.out.clone(),
        config: opts.config.clone(),
        agents: opts.agents.clone(),
        secure: opts.secure,
        verbose: opts.verbose,
        plan,
    }
}

/// `arena study … --executor slurm`: submits every stage of the study that is not complete
/// (and not already queued or running) as a Slurm batch job, after the jobs of the stages it
/// needs, then a last job that writes `stages.json` and the report; with `--wait`, waits for
/// it. Returns what it did, for the terminal.
pub fn submit(
    opts: StudyOptions,
    slurm: &SlurmOptions,
    cancel: Arc<AtomicBool>,
) -> Result<slurm::Submitted> {
    let study = if slurm.dry_run {
        let plan = plan(&opts)?;
        new_study(&opts, plan)
    } else {
        slurm::check_shared(&opts.out, slurm)?;
        prepare(&opts)?
    };
    slurm::submit(&study, slurm, &cancel)
}

/// `arena study … --stage SEED/NAME`: runs one stage of the study in its directory (what a
/// batch job of `--executor slurm` runs), recording its status, start, heartbeats and end in
/// `slurm/seed_<s>/<stage>/state.json`.
pub fn run_stage(opts: StudyOptions, stage: &str, cancel: Arc<AtomicBool>) -> Result<()> {
    let study = existing(&opts)?;
    slurm::run_stage(&study, stage, &cancel)
}

/// `arena study … --collect`: writes `stages.json` from the stages' records and the report (the
/// last batch job of `--executor slurm`, after every stage's job ended). Returns the report's
/// path and the records of the stages that did not complete.
pub fn collect(opts: StudyOptions) -> Result<(PathBuf, Vec<arena_records::StageRecord>)> {
    let study = existing(&opts)?;
    slurm::collect_job(&study)
}

/// `arena study … --status`: the progress of a study run through Slurm, from its directory
/// alone.
pub fn status(opts: StudyOptions) -> Result<String> {
    let study = existing(&opts)?;
    slurm::status(&study)
}
