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
//! when its records are complete, `scheduler` in which order and how many at once.

mod plan;
pub mod scheduler;
mod stages;

pub use plan::{check_resumable, describe_variant, plan, StudyFile, StudyOptions, PAPER_STUDY};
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
    let plan = plan(&opts)?;
    for kind in crate::run::AgentKind::ALL {
        if plan.variants.iter().any(|v| v.agents == kind.as_str()) {
            crate::run::AgentLaunch {
                kind,
                ..opts.agents.clone()
            }
            .check()?;
        }
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let plan_path = opts.out.join("study.json");
    if let Some(previous) = arena_records::read_json_optional::<StudyPlan>(&plan_path)? {
        check_resumable(&previous, &plan, &opts.out)?;
    }
    write_json_atomic(&plan_path, &plan)?;
    let log = StageLog::open(opts.out.join("stages.json"))?;
    let study = Arc::new(Study {
        robots: opts.config.sim.robot_count,
        out: opts.out.clone(),
        config: opts.config.clone(),
        agents: opts.agents.clone(),
        secure: opts.secure,
        verbose: opts.verbose,
        plan,
    });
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
