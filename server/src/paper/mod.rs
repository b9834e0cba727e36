//! `arena paper`: the paper's protocol (Table 1) for one or more seeds, in one command.
//!
//! Per seed: test 1 (DQN, no anticipation, every agent records its history) → one LSTM per robot
//! trained on its own test-1 history → tests 2 (Manhattan), 3 and 4 (squared Euclidean, twice for
//! repeatability) with LSTM anticipation. Stages run in parallel up to `--jobs`, each as real
//! processes (a server and one agent per robot, or `train-lstm`). The protocol is written to
//! `DIR/paper.json` first; a stage whose records are complete is not run again, so the command
//! can be re-run on the same directory to resume. Stage timings go to `DIR/stages.json`.
//!
//! `plan` says what runs (the records `paper.json` holds), `stages` what each stage does and
//! when its records are complete, `scheduler` in which order and how many at once.

mod plan;
pub mod scheduler;
mod stages;

pub use plan::{check_resumable, plan, PaperOptions};
pub use stages::{Paper, Task};

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use arena_records::{write_json_atomic, PaperPlan};

use scheduler::{Pool, StageLog};

/// Runs (or resumes) the protocol and writes the report. Fails if a stage failed, after doing
/// every stage that did not depend on it.
pub fn paper(opts: PaperOptions, cancel: Arc<AtomicBool>) -> Result<PathBuf> {
    if opts.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    opts.agents.check()?;
    let plan = plan(&opts);
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let plan_path = opts.out.join("paper.json");
    if let Some(previous) = arena_records::read_json_optional::<PaperPlan>(&plan_path)? {
        check_resumable(&previous, &plan, &opts.out)?;
    }
    write_json_atomic(&plan_path, &plan)?;
    let log = StageLog::open(opts.out.join("stages.json"))?;
    let paper = Arc::new(Paper {
        robots: opts.config.sim.robot_count,
        out: opts.out.clone(),
        config: opts.config.clone(),
        agents: opts.agents.clone(),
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
    let tasks = paper.tasks();
    let pool = Pool {
        jobs: opts.jobs,
        cancel: cancel.clone(),
        bar,
    };
    let failures = scheduler::run(paper, &tasks, &log, &pool)?;
    let report = crate::report::write(&opts.out).context("cannot write the report")?;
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
