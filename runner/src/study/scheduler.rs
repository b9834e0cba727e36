//! A dependency-ordered pool of stages, resumable from the records on disk.
//!
//! The scheduler knows nothing of runs or LSTMs: a [`Stages`] implementation says what each
//! task needs, whether its records are already complete on disk, and how to run it. Tasks whose
//! records are complete are not run again (resume); a task whose records are incomplete is run
//! from scratch (its executor clears what a killed or failed attempt left); a task whose
//! dependency failed or was skipped is not run and is recorded `skipped`, naming the stage it
//! needed. Every ending is written to `stages.json` at once (atomically), so an interrupted
//! command leaves an accurate record.

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use arena_records::{write_json_atomic, StageRecord, StageStatus, StagesFile};

/// What a scheduler needs to know of a set of stages.
pub trait Stages: Send + Sync + 'static {
    /// One unit of work.
    type Task: Copy + Ord + Debug + Send + 'static;
    /// The tasks that must be done before `task` can start.
    fn deps(&self, task: Self::Task) -> Vec<Self::Task>;
    /// The stage's (seed, name) in `stages.json`.
    fn label(&self, task: Self::Task) -> (u64, String);
    /// Relative cost, for the progress bar.
    fn weight(&self, task: Self::Task) -> u64;
    /// The wall time of `task` if its records are complete on disk; `None` if it must run.
    fn finished(&self, task: Self::Task) -> Option<f64>;
    /// Runs `task`, storing progress (out of [`Stages::weight`]) in `progress`.
    fn execute(
        &self,
        task: Self::Task,
        progress: &Arc<AtomicU64>,
        cancel: &Arc<AtomicBool>,
    ) -> Result<()>;
}

/// The record of every stage that ended, kept in memory and on disk.
pub struct StageLog {
    path: PathBuf,
    stages: Mutex<Vec<StageRecord>>,
}

impl StageLog {
    /// The log at `path`, starting from what it already holds (a file of another schema version
    /// is an error; a missing one is empty).
    pub fn open(path: PathBuf) -> Result<StageLog> {
        let stages = arena_records::read_json_optional::<StagesFile>(&path)?
            .map(|f| f.stages)
            .unwrap_or_default();
        Ok(StageLog {
            path,
            stages: Mutex::new(stages),
        })
    }

    /// Records (or replaces) one stage's ending and rewrites the file.
    pub fn record(&self, record: StageRecord) -> Result<()> {
        let mut stages = self
            .stages
            .lock()
            .map_err(|_| anyhow!("stage list poisoned"))?;
        stages.retain(|r| !(r.seed == record.seed && r.stage == record.stage));
        stages.push(record);
        let file = StagesFile::new(std::mem::take(&mut *stages));
        let written = write_json_atomic(&self.path, &file);
        *stages = file.stages;
        Ok(written?)
    }

    /// Every record so far, sorted by (seed, stage).
    pub fn records(&self) -> Vec<StageRecord> {
        self.stages.lock().map(|s| s.clone()).unwrap_or_default()
    }

    fn is_done(&self, seed: u64, stage: &str) -> bool {
        self.stages
            .lock()
            .map(|s| {
                s.iter()
                    .any(|r| r.seed == seed && r.stage == stage && r.status == StageStatus::Done)
            })
            .unwrap_or(false)
    }
}

/// How the pool runs.
pub struct Pool {
    /// Stages at once (at least 1).
    pub jobs: usize,
    /// Set to stop starting stages (running ones see it too).
    pub cancel: Arc<AtomicBool>,
    /// The progress bar (hidden when not wanted).
    pub bar: indicatif::ProgressBar,
}

#[derive(PartialEq)]
enum State {
    Pending,
    Running(Instant),
    Done,
    Failed,
}

/// Runs every task of `tasks` not complete on disk, in dependency order, up to `pool.jobs` at
/// once. Returns one line per failed stage (empty when all went well); errors only when the
/// log cannot be written.
pub fn run<S: Stages>(
    stages: Arc<S>,
    tasks: &[S::Task],
    log: &StageLog,
    pool: &Pool,
) -> Result<Vec<String>> {
    let name = |t: S::Task| {
        let (seed, stage) = stages.label(t);
        format!("seed {seed} {stage}")
    };
    let progress: BTreeMap<S::Task, Arc<AtomicU64>> =
        tasks.iter().map(|&t| (t, Arc::default())).collect();
    let total: u64 = tasks.iter().map(|&t| stages.weight(t)).sum();
    pool.bar.set_length(total);
    let mut state: BTreeMap<S::Task, State> = tasks.iter().map(|&t| (t, State::Pending)).collect();
    for &task in tasks {
        if let Some(wall_secs) = stages.finished(task) {
            progress[&task].store(stages.weight(task), Ordering::Relaxed);
            state.insert(task, State::Done);
            let (seed, stage) = stages.label(task);
            if !log.is_done(seed, &stage) {
                log.record(StageRecord {
                    seed,
                    stage,
                    status: StageStatus::Done,
                    wall_secs,
                    error: None,
                })?;
            }
            tracing::info!("{} already done", name(task));
        }
    }
    let (tx, rx) = mpsc::channel::<(S::Task, Result<()>)>();
    let jobs = pool.jobs.max(1);
    let mut failures = Vec::new();
    loop {
        // Dependents of a failed (or skipped) stage are skipped, and say which stage they needed.
        loop {
            let skip = tasks.iter().copied().find_map(|t| {
                if state[&t] != State::Pending {
                    return None;
                }
                let failed = stages
                    .deps(t)
                    .into_iter()
                    .find(|d| state.get(d) == Some(&State::Failed))?;
                Some((t, failed))
            });
            let Some((task, failed)) = skip else { break };
            state.insert(task, State::Failed);
            let (seed, stage) = stages.label(task);
            log.record(StageRecord {
                seed,
                stage,
                status: StageStatus::Skipped,
                wall_secs: 0.0,
                error: Some(format!("needs {}, which did not complete", name(failed))),
            })?;
        }
        let running = state
            .values()
            .filter(|s| matches!(s, State::Running(_)))
            .count();
        if !pool.cancel.load(Ordering::Relaxed) {
            let ready: Vec<S::Task> = tasks
                .iter()
                .copied()
                .filter(|&t| {
                    state[&t] == State::Pending
                        && stages
                            .deps(t)
                            .iter()
                            .all(|d| state.get(d) == Some(&State::Done))
                })
                .take(jobs.saturating_sub(running))
                .collect();
            for task in ready {
                state.insert(task, State::Running(Instant::now()));
                let (stages, tx, counter, cancel) = (
                    stages.clone(),
                    tx.clone(),
                    progress[&task].clone(),
                    pool.cancel.clone(),
                );
                std::thread::spawn(move || {
                    let result = stages.execute(task, &counter, &cancel);
                    let _ = tx.send((task, result));
                });
            }
        }
        if !state.values().any(|s| matches!(s, State::Running(_))) {
            break;
        }
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok((task, result)) => {
                let wall_secs = match state[&task] {
                    State::Running(started) => started.elapsed().as_secs_f64(),
                    _ => 0.0,
                };
                let error = result.as_ref().err().map(|e| format!("{e:#}"));
                if let Some(e) = &error {
                    tracing::error!("{} failed: {e}", name(task));
                    failures.push(format!("{}: {e}", name(task)));
                }
                state.insert(
                    task,
                    if error.is_none() {
                        State::Done
                    } else {
                        State::Failed
                    },
                );
                let (seed, stage) = stages.label(task);
                log.record(StageRecord {
                    seed,
                    stage,
                    status: if error.is_none() {
                        StageStatus::Done
                    } else {
                        StageStatus::Failed
                    },
                    wall_secs,
                    error,
                })?;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        let done: u64 = progress.values().map(|p| p.load(Ordering::Relaxed)).sum();
        pool.bar.set_position(done.min(total));
        let names: Vec<String> = state
            .iter()
            .filter(|(_, s)| matches!(s, State::Running(_)))
            .map(|(&t, _)| name(t))
            .collect();
        pool.bar.set_message(names.join(", "));
    }
    pool.bar.finish_and_clear();
    Ok(failures)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stages 0..n with given dependencies; `fail` fails when run; `on_disk` are complete.
    struct Fake {
        deps: Vec<Vec<usize>>,
        fail: Vec<usize>,
        on_disk: Vec<usize>,
        ran: Mutex<Vec<usize>>,
    }

    impl Stages for Fake {
        type Task = usize;
        fn deps(&self, task: usize) -> Vec<usize> {
            self.deps[task].clone()
        }
        fn label(&self, task: usize) -> (u64, String) {
            (0, format!("stage{task}"))
        }
        fn weight(&self, _: usize) -> u64 {
            1
        }
        fn finished(&self, task: usize) -> Option<f64> {
            self.on_disk.contains(&task).then_some(7.0)
        }
        fn execute(
            &self,
            task: usize,
            progress: &Arc<AtomicU64>,
            _: &Arc<AtomicBool>,
        ) -> Result<()> {
            self.ran.lock().unwrap().push(task);
            progress.store(1, Ordering::Relaxed);
            if self.fail.contains(&task) {
                anyhow::bail!("stage{task} broke");
            }
            Ok(())
        }
    }

    fn run_fake(fake: Fake, dir: &std::path::Path) -> (Vec<usize>, Vec<String>, Vec<StageRecord>) {
        let log = StageLog::open(dir.join("stages.json")).unwrap();
        let fake = Arc::new(fake);
        let tasks: Vec<usize> = (0..fake.deps.len()).collect();
        let pool = Pool {
            jobs: 2,
            cancel: Arc::default(),
            bar: indicatif::ProgressBar::hidden(),
        };
        let failures = run(fake.clone(), &tasks, &log, &pool).unwrap();
        let mut ran = fake.ran.lock().unwrap().clone();
        ran.sort_unstable();
        let on_disk: StagesFile = arena_records::read_json(&dir.join("stages.json")).unwrap();
        assert_eq!(on_disk.stages, log.records());
        (ran, failures, on_disk.stages)
    }

    fn status(records: &[StageRecord], stage: &str) -> (StageStatus, Option<String>) {
        let r = records.iter().find(|r| r.stage == stage).unwrap();
        (r.status, r.error.clone())
    }

    /// 0 → 1 → 2, and 3 alone.
    fn chain() -> Vec<Vec<usize>> {
        vec![vec![], vec![0], vec![1], vec![]]
    }

    #[test]
    fn a_failed_stage_skips_its_dependents_and_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let (ran, failures, records) = run_fake(
            Fake {
                deps: chain(),
                fail: vec![0],
                on_disk: vec![],
                ran: Mutex::default(),
            },
            dir.path(),
        );
        assert_eq!(ran, vec![0, 3], "1 and 2 must not run");
        assert_eq!(failures.len(), 1);
        assert!(failures[0].contains("stage0 broke"), "{failures:?}");
        assert_eq!(status(&records, "stage0").0, StageStatus::Failed);
        assert_eq!(
            status(&records, "stage1"),
            (
                StageStatus::Skipped,
                Some("needs seed 0 stage0, which did not complete".into())
            )
        );
        assert_eq!(
            status(&records, "stage2"),
            (
                StageStatus::Skipped,
                Some("needs seed 0 stage1, which did not complete".into())
            )
        );
        assert_eq!(status(&records, "stage3").0, StageStatus::Done);
    }

    #[test]
    fn resume_skips_completed_stages_and_runs_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let (ran, failures, records) = run_fake(
            Fake {
                deps: chain(),
                fail: vec![],
                on_disk: vec![0, 3],
                ran: Mutex::default(),
            },
            dir.path(),
        );
        assert_eq!(ran, vec![1, 2]);
        assert!(failures.is_empty());
        assert!(records.iter().all(|r| r.status == StageStatus::Done));
        let r0 = records.iter().find(|r| r.stage == "stage0").unwrap();
        assert_eq!(
            r0.wall_secs, 7.0,
            "the wall time comes from the records on disk"
        );
    }

    #[test]
    fn a_failed_stage_is_retried_on_the_next_run_and_its_record_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let fake = |fail: Vec<usize>| Fake {
            deps: chain(),
            fail,
            on_disk: vec![],
            ran: Mutex::default(),
        };
        let (_, failures, _) = run_fake(fake(vec![1]), dir.path());
        assert_eq!(failures.len(), 1);
        let (ran, failures, records) = run_fake(fake(vec![]), dir.path());
        assert_eq!(ran, vec![0, 1, 2, 3]);
        assert!(failures.is_empty());
        assert_eq!(records.len(), 4);
        assert!(records
            .iter()
            .all(|r| r.status == StageStatus::Done && r.error.is_none()));
    }

    #[test]
    fn cancel_starts_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let log = StageLog::open(dir.path().join("stages.json")).unwrap();
        let fake = Arc::new(Fake {
            deps: chain(),
            fail: vec![],
            on_disk: vec![],
            ran: Mutex::default(),
        });
        let pool = Pool {
            jobs: 2,
            cancel: Arc::new(AtomicBool::new(true)),
            bar: indicatif::ProgressBar::hidden(),
        };
        let failures = run(fake.clone(), &[0, 1, 2, 3], &log, &pool).unwrap();
        assert!(failures.is_empty());
        assert!(fake.ran.lock().unwrap().is_empty());
    }
}
