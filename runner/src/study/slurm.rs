//! The Slurm executor of `arena study` (`--executor slurm`): the study's stage graph as batch
//! jobs, one per stage, each submitted with `sbatch --parsable` after the jobs of the stages it
//! needs (`--dependency=afterok:…`), each running that one stage through the `arena` binary
//! (`arena study FILE --out DIR --stage SEED/NAME`, [`run_stage`]); a last job, after every
//! other has ended (`afterany`), writes `stages.json` and the report ([`collect_job`]).
//!
//! **State lives in the study directory, not in the scheduler** (Slurm forgets a job minutes
//! after it ends): per stage, `slurm/seed_<s>/<stage>/` holds its script (`job.sh`), the job
//! submitted for it (`job.json`, [`StageJob`], written by the submitter), what its process said
//! (`state.json`, [`StageState`]: started, a heartbeat every [`HEARTBEAT_SECS`], ended, the
//! error) and Slurm's output (`slurm-<id>.out`). [`progress`] reads a stage's status from those
//! files and the records alone: complete records are `done`; a state of the stage's current job
//! says `running`, `failed`, or — its heartbeat silent for [`LOST_AFTER_SECS`] — `lost` (the
//! job died: killed, cancelled, out of time); a job without a state is `queued`, or `skipped`
//! when a stage it needs did not complete. Running the submitting command again submits only
//! the stages that are not complete and not queued or running in a job still alive (`squeue`
//! is asked only that), so a lost stage is redone. A failed stage cancels (`scancel`) the jobs
//! of the stages that need it; Slurm does too with `DependencyParameters=kill_invalid_depend`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context, Result};
use arena_records::{
    read_json_optional, write_json_atomic, StageJob, StageRecord, StageRunStatus, StageState,
    StageStatus, StagesFile, SCHEMA_VERSION,
};

use super::scheduler::Stages;
use super::stages::{Study, Task};

/// How often a running stage rewrites its `state.json` to say it is alive.
pub const HEARTBEAT_SECS: u64 = 20;
/// A running stage silent this long is `lost` (its job died) in `--status`.
pub const LOST_AFTER_SECS: f64 = 3.0 * HEARTBEAT_SECS as f64;
/// How often `--wait` reads the directory.
const WAIT_POLL_SECS: u64 = 2;
/// How often `--wait` asks `squeue` whether the report job is still alive.
const WAIT_SQUEUE_SECS: f64 = 30.0;

/// What `--executor slurm` was asked for.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--time` of every job (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH`, …).
    pub time_limit: Option<String>,
    /// CPUs of a run's job (default: one per robot plus one for the server).
    pub cpus_run: Option<usize>,
    /// CPUs of an LSTM training's job (it is single-threaded: 1).
    pub cpus_lstm: usize,
    /// `--mem` of every job (e.g. `2G`; default the cluster's).
    pub mem: Option<String>,
    /// More `sbatch` options, each as one argument (`--qos=high`), in every script.
    pub sbatch_args: Vec<String>,
    /// Print the scripts and the `sbatch` commands; submit and write nothing.
    pub dry_run: bool,
    /// Wait for the report job, then end as the local executor would.
    pub wait: bool,
    /// The command line (program first) that runs one stage of this study in its directory
    /// when `--stage SEED/NAME` is appended, and writes its report when `--collect` is.
    pub command: Vec<String>,
}

/// What [`submit`] did.
#[derive(Debug)]
pub struct Submitted {
    /// What to print.
    pub message: String,
    /// The report, when it is written (`--wait`, or nothing left to run).
    pub report: Option<PathBuf>,
    /// One line per stage that did not complete (when the report is written).
    pub failures: Vec<String>,
}

fn now_unix_secs() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// This machine's name as Slurm calls a node: `SLURMD_NODENAME` in a job, else the short host
/// name.
pub fn host_name() -> String {
    if let Ok(name) = std::env::var("SLURMD_NODENAME") {
        return name;
    }
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().split('.').next().unwrap_or("").to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

/// `DIR/slurm/seed_<s>/<stage>/`: a stage's script, job, state and Slurm output.
pub fn stage_dir(out: &Path, seed: u64, stage: &str) -> PathBuf {
    out.join("slurm").join(format!("seed_{seed}")).join(stage)
}

/// `DIR/slurm/collect/`: the report job's.
pub fn collect_dir(out: &Path) -> PathBuf {
    out.join("slurm").join("collect")
}

fn quote(arg: &str) -> String {
    if !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', "'\\''"))
    }
}

/// The batch script of one job: its `#SBATCH` options, then `exec` of `command`.
fn script(
    job_name: &str,
    dir: &Path,
    cpus: usize,
    slurm: &SlurmOptions,
    what: &str,
    command: &[String],
) -> String {
    let mut s = String::from("#!/bin/sh\n");
    let mut opt = |o: String| s.push_str(&format!("#SBATCH {o}\n"));
    opt(format!("--job-name={job_name}"));
    opt(format!("--output={}", dir.join("slurm-%j.out").display()));
    opt("--nodes=1".into());
    opt("--ntasks=1".into());
    opt(format!("--cpus-per-task={cpus}"));
    if let Some(p) = &slurm.partition {
        opt(format!("--partition={p}"));
    }
    if let Some(a) = &slurm.account {
        opt(format!("--account={a}"));
    }
    if let Some(t) = &slurm.time_limit {
        opt(format!("--time={t}"));
    }
    if let Some(m) = &slurm.mem {
        opt(format!("--mem={m}"));
    }
    for a in &slurm.sbatch_args {
        opt(a.clone());
    }
    s.push_str(&format!(
        "# {what}: written by `arena study --executor slurm`\n"
    ));
    let line: Vec<String> = command.iter().map(|a| quote(a)).collect();
    s.push_str(&format!("exec {}\n", line.join(" ")));
    s
}

/// CPUs of `task`'s job: a run needs its server and one process per robot, an LSTM training
/// one core.
pub fn cpus(study: &Study, task: Task, slurm: &SlurmOptions) -> usize {
    match task {
        Task::Run { variant, .. } => slurm
            .cpus_run
            .unwrap_or_else(|| study.robots_of(variant) + 1),
        Task::Lstm { .. } => slurm.cpus_lstm.max(1),
    }
}

/// A stage's status, from the study directory alone.
#[derive(Clone, Debug, PartialEq)]
pub enum Progress {
    /// Its records are complete.
    Done {
        /// Wall time (from its records).
        wall_secs: f64,
    },
    /// Its process runs (its heartbeat is recent).
    Running {
        /// Its job.
        job_id: Option<String>,
        /// Its node.
        host: String,
        /// When it started.
        started_unix_secs: f64,
        /// Seconds since its last heartbeat.
        heard_secs_ago: f64,
    },
    /// It started and its process died without a word (killed, cancelled, out of time).
    Lost {
        /// Its job.
        job_id: Option<String>,
        /// Its node.
        host: String,
        /// When it started.
        started_unix_secs: f64,
    },
    /// It ended with an error.
    Failed {
        /// Its job.
        job_id: Option<String>,
        /// Why.
        error: String,
        /// How long it ran.
        wall_secs: f64,
    },
    /// A stage it needs did not complete: it will not run (its job is or will be cancelled).
    Skipped {
        /// That stage, as `seed S NAME`.
        needs: String,
    },
    /// Submitted and not started.
    Queued {
        /// Its job.
        job_id: String,
    },
    /// Its job ended without starting it (only said once every job has ended).
    NeverStarted {
        /// Its job.
        job_id: String,
    },
    /// Never submitted.
    NotSubmitted,
}

impl Progress {
    fn did_not_complete(&self) -> bool {
        matches!(
            self,
            Progress::Lost { .. }
                | Progress::Failed { .. }
                | Progress::Skipped { .. }
                | Progress::NeverStarted { .. }
        )
    }

    fn word(&self) -> &'static str {
        match self {
            Progress::Done { .. } => "done",
            Progress::Running { .. } => "running",
            Progress::Lost { .. } => "lost",
            Progress::Failed { .. } => "failed",
            Progress::Skipped { .. } => "skipped",
            Progress::Queued { .. } => "queued",
            Progress::NeverStarted { .. } => "never started",
            Progress::NotSubmitted => "not submitted",
        }
    }
}

fn stage_name(study: &Study, task: Task) -> String {
    let (seed, stage) = study.label(task);
    format!("seed {seed} {stage}")
}

fn task_dir(study: &Study, task: Task) -> PathBuf {
    let (seed, stage) = study.label(task);
    stage_dir(&study.out, seed, &stage)
}

fn read_job(dir: &Path) -> Result<Option<StageJob>> {
    Ok(read_json_optional(&dir.join("job.json"))?)
}

/// The state of the current job in `dir`: `state.json` if it is that job's (a state left by an
/// earlier job is not this one's).
fn read_state(dir: &Path, job: Option<&StageJob>) -> Result<Option<StageState>> {
    let state: Option<StageState> = read_json_optional(&dir.join("state.json"))?;
    Ok(state.filter(|s| match job {
        Some(job) => s.job_id.as_deref() == Some(job.job_id.as_str()),
        None => true,
    }))
}

/// Every task's status at `now`, in the order of `tasks` (each after what it needs). With
/// `all_ended` (the report job: every other job has ended), a stage still `running` is `lost`
/// and a `queued` one never started.
pub fn progress(
    study: &Study,
    tasks: &[Task],
    now: f64,
    all_ended: bool,
) -> Result<Vec<(Task, Progress)>> {
    let mut out: BTreeMap<Task, Progress> = BTreeMap::new();
    let mut ordered = Vec::new();
    for &task in tasks {
        let p = if let Some(wall_secs) = study.finished(task) {
            Progress::Done { wall_secs }
        } else {
            let dir = task_dir(study, task);
            let job = read_job(&dir)?;
            let state = read_state(&dir, job.as_ref())?;
            let failed_dep = study
                .deps(task)
                .into_iter()
                .find(|d| out.get(d).is_some_and(Progress::did_not_complete));
            match (state, job) {
                (Some(s), _) => match s.status {
                    StageRunStatus::Running
                        if all_ended || now - s.heartbeat_unix_secs > LOST_AFTER_SECS =>
                    {
                        Progress::Lost {
                            job_id: s.job_id,
                            host: s.host,
                            started_unix_secs: s.started_unix_secs,
                        }
                    }
                    StageRunStatus::Running => Progress::Running {
                        job_id: s.job_id,
                        host: s.host,
                        started_unix_secs: s.started_unix_secs,
                        heard_secs_ago: (now - s.heartbeat_unix_secs).max(0.0),
                    },
                    // Done by its process, yet its records are not complete: removed since.
                    StageRunStatus::Done => Progress::NotSubmitted,
                    StageRunStatus::Failed => Progress::Failed {
                        job_id: s.job_id,
                        error: s.error.unwrap_or_else(|| "no error recorded".into()),
                        wall_secs: s.ended_unix_secs.unwrap_or(s.heartbeat_unix_secs)
                            - s.started_unix_secs,
                    },
                },
                (None, job) => match (failed_dep, job) {
                    (Some(dep), _) => Progress::Skipped {
                        needs: stage_name(study, dep),
                    },
                    (None, Some(job)) if all_ended => Progress::NeverStarted { job_id: job.job_id },
                    (None, Some(job)) => Progress::Queued { job_id: job.job_id },
                    (None, None) => Progress::NotSubmitted,
                },
            }
        };
        out.insert(task, p.clone());
        ordered.push((task, p));
    }
    Ok(ordered)
}

/// `stages.json`'s records of `progress`, in the local executor's words: a stage that never
/// ran has no record.
pub fn stage_records(study: &Study, progress: &[(Task, Progress)]) -> Vec<StageRecord> {
    progress
        .iter()
        .filter_map(|(task, p)| {
            let (seed, stage) = study.label(*task);
            let record = |status, wall_secs, error| StageRecord {
                seed,
                stage: stage.clone(),
                status,
                wall_secs,
                error,
            };
            let job = |id: &Option<String>| {
                id.as_ref()
                    .map_or_else(|| "its process".to_string(), |id| format!("job {id}"))
            };
            Some(match p {
                Progress::Done { wall_secs } => record(StageStatus::Done, *wall_secs, None),
                Progress::Failed {
                    error, wall_secs, ..
                } => record(StageStatus::Failed, *wall_secs, Some(error.clone())),
                Progress::Lost {
                    job_id,
                    host,
                    started_unix_secs,
                } => record(
                    StageStatus::Failed,
                    0.0,
                    Some(format!(
                        "{} died on {host} after starting at {:.0} (killed, cancelled, out of \
                         time or memory); run the command again to redo it",
                        job(job_id),
                        started_unix_secs
                    )),
                ),
                Progress::NeverStarted { job_id } => record(
                    StageStatus::Failed,
                    0.0,
                    Some(format!(
                        "job {job_id} ended without starting the stage (cancelled, or its node \
                         cannot see the study directory: see its slurm-{job_id}.out)"
                    )),
                ),
                Progress::Skipped { needs } => record(
                    StageStatus::Skipped,
                    0.0,
                    Some(format!("needs {needs}, which did not complete")),
                ),
                Progress::Running { .. } | Progress::Queued { .. } | Progress::NotSubmitted => {
                    return None
                }
            })
        })
        .collect()
}

fn run_tool(program: &str, args: &[String]) -> Result<String> {
    let output = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .with_context(|| {
            format!(
                "cannot run `{program}`: --executor slurm needs Slurm's client commands \
                 (sbatch, squeue, scancel, sinfo) on this machine"
            )
        })?;
    if !output.status.success() {
        bail!(
            "`{program} {}` failed ({}): {}",
            args.join(" "),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&output.stdout).into_owned())
}

/// The ids of this user's jobs that may still run (pending, running, suspended, requeued).
fn alive_jobs() -> Result<BTreeSet<String>> {
    let text = run_tool(
        "squeue",
        &["--noheader".into(), "--me".into(), "--format=%i %T".into()],
    )?;
    Ok(parse_alive(&text))
}

fn parse_alive(squeue: &str) -> BTreeSet<String> {
    const ALIVE: [&str; 7] = [
        "PENDING",
        "RUNNING",
        "CONFIGURING",
        "SUSPENDED",
        "REQUEUED",
        "REQUEUE_HOLD",
        "RESIZING",
    ];
    squeue
        .lines()
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            let (id, state) = (f.next()?, f.next()?);
            ALIVE.contains(&state).then(|| id.to_string())
        })
        .collect()
}

fn scancel(ids: &[String]) {
    if ids.is_empty() {
        return;
    }
    if let Err(e) = run_tool("scancel", ids) {
        tracing::warn!("cannot cancel jobs {}: {e:#}", ids.join(" "));
    }
}

/// The `sbatch` command line of `script`, after `after` (`afterok` or `afterany`) of `deps`.
fn sbatch_args(script: &Path, kind: &str, deps: &[String]) -> Vec<String> {
    let mut args = vec!["--parsable".to_string()];
    if !deps.is_empty() {
        args.push(format!("--dependency={kind}:{}", deps.join(":")));
    }
    args.push(script.display().to_string());
    args
}

/// `sbatch --parsable` prints `id` or `id;cluster`.
fn parse_job_id(stdout: &str) -> Result<String> {
    let id = stdout.trim().split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit() || c == '_') {
        bail!("sbatch printed {stdout:?}, not a job id");
    }
    Ok(id.to_string())
}

/// Whether `path` is one a compute node cannot see: a RAM filesystem or a node-local
/// temporary directory.
fn node_local(path: &Path) -> Option<String> {
    for local in ["/tmp", "/var/tmp", "/dev/shm", "/run"] {
        if path.starts_with(local) {
            return Some(format!("under {local}, which is each node's own"));
        }
    }
    let fs = Command::new("stat")
        .args(["-f", "-c", "%T"])
        .arg(path)
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())?;
    ["tmpfs", "ramfs"]
        .contains(&fs.as_str())
        .then(|| format!("on a {fs}, which is this machine's memory"))
}

/// Refuses a study directory the cluster's nodes cannot see, when that can be told: the
/// partition has a node other than this machine, and the directory is node-local
/// ([`node_local`]). A shared filesystem cannot be proven from here; a job whose node does not
/// see the directory fails, and `--status` says so.
pub fn check_shared(out: &Path, slurm: &SlurmOptions) -> Result<()> {
    if slurm.dry_run {
        return Ok(());
    }
    let mut args = vec![
        "--noheader".to_string(),
        "--Node".into(),
        "--format=%N".into(),
    ];
    if let Some(p) = &slurm.partition {
        args.push(format!("--partition={p}"));
    }
    let nodes = run_tool("sinfo", &args)?;
    let here = host_name();
    let others: BTreeSet<&str> = nodes
        .lines()
        .map(str::trim)
        .filter(|n| !n.is_empty() && *n != here && *n != "localhost")
        .collect();
    if others.is_empty() {
        return Ok(());
    }
    let dir = if out.exists() {
        out.to_path_buf()
    } else {
        out.parent().unwrap_or(out).to_path_buf()
    };
    if let Some(why) = node_local(&dir) {
        bail!(
            "{} is {why}: the nodes ({}) cannot see it. A study run through Slurm needs its \
             directory, the binaries and (for Python agents) the environment on a filesystem \
             every node sees; choose another --out",
            out.display(),
            others.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}

/// The most CPUs a node of the partition has (`sinfo --format=%c`: `2`, or `2+` when nodes
/// differ), if it says.
fn parse_max_cpus(sinfo: &str) -> Option<usize> {
    sinfo
        .split_whitespace()
        .filter_map(|w| w.trim_end_matches('+').parse().ok())
        .max()
}

/// Refuses a stage that needs more CPUs than any node of the partition has: Slurm accepts such a
/// job and leaves it pending for ever.
fn check_cpus(study: &Study, progress: &[(Task, Progress)], slurm: &SlurmOptions) -> Result<()> {
    let mut args = vec!["--noheader".to_string(), "--format=%c".into()];
    if let Some(p) = &slurm.partition {
        args.push(format!("--partition={p}"));
    }
    let Some(most) = parse_max_cpus(&run_tool("sinfo", &args)?) else {
        return Ok(());
    };
    for (task, p) in progress {
        let needed = cpus(study, *task, slurm);
        if !matches!(p, Progress::Done { .. }) && needed > most {
            bail!(
                "{} needs {needed} CPUs ({}), and the partition's nodes have at most {most}: \
                 give --cpus-run {most} (its processes then share them) or another --partition",
                stage_name(study, *task),
                match task {
                    Task::Run { .. } => "its server and one agent per robot",
                    Task::Lstm { .. } => "--cpus-lstm",
                }
            );
        }
    }
    Ok(())
}

/// Submits the study's incomplete stages (see the module's documentation) and the report job.
pub fn submit(study: &Study, slurm: &SlurmOptions, cancel: &AtomicBool) -> Result<Submitted> {
    let tasks = study.tasks();
    let progress = progress(study, &tasks, now_unix_secs(), false)?;
    let stage_command = |task: Task| {
        let (seed, stage) = study.label(task);
        let mut c = slurm.command.clone();
        c.extend(["--stage".into(), format!("{seed}/{stage}")]);
        c
    };
    let collect_command = {
        let mut c = slurm.command.clone();
        c.push("--collect".into());
        c
    };
    let job_name = |what: &str| format!("arena-{}-{what}", study.plan.name);
    if slurm.dry_run {
        let mut text = String::new();
        let mut waits_for = Vec::new();
        for (task, p) in &progress {
            if matches!(p, Progress::Done { .. }) {
                continue;
            }
            let (seed, stage) = study.label(*task);
            let dir = stage_dir(&study.out, seed, &stage);
            let deps: Vec<String> = study
                .deps(*task)
                .into_iter()
                .filter(|d| study.finished(*d).is_none())
                .map(|d| format!("<job of {}>", stage_name(study, d)))
                .collect();
            waits_for.push(format!("<job of {}>", stage_name(study, *task)));
            let script_path = dir.join("job.sh");
            text.push_str(&format!(
                "# sbatch {}\n{}\n",
                sbatch_args(&script_path, "afterok", &deps).join(" "),
                script(
                    &job_name(&format!("s{seed}-{stage}")),
                    &dir,
                    cpus(study, *task, slurm),
                    slurm,
                    &format!("seed {seed}, stage {stage}"),
                    &stage_command(*task),
                )
            ));
        }
        let dir = collect_dir(&study.out);
        text.push_str(&format!(
            "# sbatch {}\n{}",
            sbatch_args(&dir.join("job.sh"), "afterany", &waits_for).join(" "),
            script(
                &job_name("report"),
                &dir,
                1,
                slurm,
                "stages.json and the report",
                &collect_command
            )
        ));
        return Ok(Submitted {
            message: text,
            report: None,
            failures: Vec::new(),
        });
    }

    check_cpus(study, &progress, slurm)?;
    let alive = alive_jobs()?;
    let mut ids: BTreeMap<Task, String> = BTreeMap::new();
    let (mut kept, mut submitted, mut done) = (Vec::new(), Vec::new(), 0usize);
    let mut interrupted = false;
    for (task, p) in &progress {
        let task = *task;
        if matches!(p, Progress::Done { .. }) {
            done += 1;
            continue;
        }
        let dir = task_dir(study, task);
        let deps: Vec<Task> = study
            .deps(task)
            .into_iter()
            .filter(|d| study.finished(*d).is_none())
            .collect();
        if let Some(job) = read_job(&dir)?.filter(|j| alive.contains(&j.job_id)) {
            // Still queued or running: kept, unless a stage it waits for is submitted again
            // (its dependency names the old job).
            let deps_kept = deps.iter().all(|d| kept.contains(d));
            if deps_kept && !matches!(p, Progress::Lost { .. }) {
                ids.insert(task, job.job_id.clone());
                kept.push(task);
                continue;
            }
            scancel(std::slice::from_ref(&job.job_id));
        }
        if cancel.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        let after: Vec<String> = deps
            .iter()
            .map(|d| {
                ids.get(d)
                    .cloned()
                    .ok_or_else(|| anyhow!("{} has no job", stage_name(study, *d)))
            })
            .collect::<Result<_>>()?;
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let (seed, stage) = study.label(task);
        let script_path = dir.join("job.sh");
        std::fs::write(
            &script_path,
            script(
                &job_name(&format!("s{seed}-{stage}")),
                &dir,
                cpus(study, task, slurm),
                slurm,
                &format!("seed {seed}, stage {stage}"),
                &stage_command(task),
            ),
        )
        .with_context(|| format!("cannot write {}", script_path.display()))?;
        let job_id = match run_tool("sbatch", &sbatch_args(&script_path, "afterok", &after))
            .and_then(|out| parse_job_id(&out))
        {
            Ok(id) => id,
            Err(e) => {
                let so_far: Vec<String> = submitted
                    .iter()
                    .map(|(_, id): &(Task, String)| id.clone())
                    .collect();
                return Err(e.context(format!(
                    "submitting {} failed{}",
                    stage_name(study, task),
                    cancel_hint(&so_far)
                )));
            }
        };
        write_json_atomic(
            &dir.join("job.json"),
            &StageJob {
                schema_version: SCHEMA_VERSION,
                job_id: job_id.clone(),
                submitted_unix_secs: now_unix_secs(),
                after_job_ids: after,
            },
        )?;
        ids.insert(task, job_id.clone());
        submitted.push((task, job_id));
    }
    let new_ids: Vec<String> = submitted.iter().map(|(_, id)| id.clone()).collect();
    if interrupted {
        bail!(
            "interrupted: the {} job(s) submitted keep running{}; run the same command again \
             to submit the rest",
            new_ids.len(),
            cancel_hint(&new_ids)
        );
    }
    let mut all_ids: Vec<String> = ids.values().cloned().collect();
    all_ids.sort_by_key(|id| (id.len(), id.clone()));
    if all_ids.is_empty() {
        let (report, failures) = collect(study)?;
        return Ok(Submitted {
            message: format!("every stage is complete ({done})"),
            report: Some(report),
            failures,
        });
    }
    // The report job, after every stage's job ended however it ended.
    let dir = collect_dir(&study.out);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    if let Some(old) = read_job(&dir)?.filter(|j| alive.contains(&j.job_id)) {
        scancel(&[old.job_id]);
    }
    let script_path = dir.join("job.sh");
    std::fs::write(
        &script_path,
        script(
            &job_name("report"),
            &dir,
            1,
            slurm,
            "stages.json and the report",
            &collect_command,
        ),
    )?;
    let collect_id = parse_job_id(&run_tool(
        "sbatch",
        &sbatch_args(&script_path, "afterany", &all_ids),
    )?)?;
    write_json_atomic(
        &dir.join("job.json"),
        &StageJob {
            schema_version: SCHEMA_VERSION,
            job_id: collect_id.clone(),
            submitted_unix_secs: now_unix_secs(),
            after_job_ids: all_ids.clone(),
        },
    )?;
    let mut every = all_ids.clone();
    every.push(collect_id.clone());
    let mut message = format!(
        "{} stage(s) submitted ({}), {} still queued or running from before, {done} complete; \
         job {collect_id} writes {} when they end.\nWatch: the same command with --status \
         (reads {} alone). Cancel: scancel {}",
        submitted.len(),
        id_range(&new_ids),
        kept.len(),
        study.out.join("report.md").display(),
        study.out.display(),
        every.join(" ")
    );
    if !slurm.wait {
        return Ok(Submitted {
            message,
            report: None,
            failures: Vec::new(),
        });
    }
    eprintln!("{message}");
    wait_for(study, &collect_id, &every, cancel)?;
    let records = arena_records::read_json::<StagesFile>(&study.out.join("stages.json"))?.stages;
    message = format!("{} stage(s) ran through Slurm", submitted.len());
    Ok(Submitted {
        message,
        report: Some(study.out.join("report.md")),
        failures: failures_of(&records),
    })
}

fn id_range(ids: &[String]) -> String {
    match ids {
        [] => "no new job".into(),
        [one] => format!("job {one}"),
        [first, .., last] => format!("jobs {first}…{last}"),
    }
}

fn cancel_hint(ids: &[String]) -> String {
    if ids.is_empty() {
        String::new()
    } else {
        format!(" (cancel them with: scancel {})", ids.join(" "))
    }
}

fn failures_of(records: &[StageRecord]) -> Vec<String> {
    records
        .iter()
        .filter(|r| r.status != StageStatus::Done)
        .map(|r| {
            format!(
                "seed {} {} {}: {}",
                r.seed,
                r.stage,
                r.status,
                r.error.as_deref().unwrap_or("")
            )
        })
        .collect()
}

/// Waits until the report job `collect_id` recorded its end; Ctrl-C stops waiting, never the
/// jobs.
fn wait_for(study: &Study, collect_id: &str, every: &[String], cancel: &AtomicBool) -> Result<()> {
    let dir = collect_dir(&study.out);
    let tasks = study.tasks();
    let mut last_line = String::new();
    let mut last_squeue = now_unix_secs();
    loop {
        if cancel.load(Ordering::Relaxed) {
            bail!(
                "stopped waiting; the jobs keep running (cancel them with: scancel {}). Watch \
                 them with --status; run the same command again to resume",
                every.join(" ")
            );
        }
        let job = StageJob {
            schema_version: SCHEMA_VERSION,
            job_id: collect_id.into(),
            submitted_unix_secs: 0.0,
            after_job_ids: Vec::new(),
        };
        if let Some(state) = read_state(&dir, Some(&job))? {
            match state.status {
                StageRunStatus::Done => return Ok(()),
                StageRunStatus::Failed => bail!(
                    "the report job {collect_id} failed: {}",
                    state.error.unwrap_or_default()
                ),
                StageRunStatus::Running => {}
            }
        } else if now_unix_secs() - last_squeue > WAIT_SQUEUE_SECS {
            last_squeue = now_unix_secs();
            if !alive_jobs()?.contains(collect_id) && read_state(&dir, Some(&job))?.is_none() {
                bail!(
                    "the report job {collect_id} ended without a record: see {}",
                    dir.join(format!("slurm-{collect_id}.out")).display()
                );
            }
        }
        let p = progress(study, &tasks, now_unix_secs(), false)?;
        let line = counts(&p);
        if line != last_line {
            eprintln!("{line}");
            last_line = line;
        }
        // Ctrl-C is seen within 200 ms.
        for _ in 0..WAIT_POLL_SECS * 5 {
            if cancel.load(Ordering::Relaxed) {
                break;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

fn counts(progress: &[(Task, Progress)]) -> String {
    let mut by: BTreeMap<&str, usize> = BTreeMap::new();
    for (_, p) in progress {
        *by.entry(p.word()).or_default() += 1;
    }
    let parts: Vec<String> = by.iter().map(|(w, n)| format!("{n} {w}")).collect();
    format!("{} stages: {}", progress.len(), parts.join(", "))
}

/// The task labelled `SEED/NAME`.
fn find_task(study: &Study, label: &str) -> Result<Task> {
    let (seed, name) = label
        .split_once('/')
        .and_then(|(s, n)| Some((s.parse::<u64>().ok()?, n)))
        .ok_or_else(|| anyhow!("--stage {label:?}: expected SEED/NAME, e.g. 0/base"))?;
    study
        .tasks()
        .into_iter()
        .find(|&t| study.label(t) == (seed, name.to_string()))
        .ok_or_else(|| anyhow!("the study has no stage {name:?} on seed {seed}"))
}

/// Writes `state.json` of `dir` every [`HEARTBEAT_SECS`] until `stop`.
fn heartbeat(path: PathBuf, mut state: StageState, stop: Arc<AtomicBool>) {
    loop {
        for _ in 0..HEARTBEAT_SECS * 5 {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        state.heartbeat_unix_secs = now_unix_secs();
        if let Err(e) = write_json_atomic(&path, &state) {
            tracing::warn!("cannot write {}: {e}", path.display());
        }
    }
}

/// Runs `work` with its `state.json` at `path` ([`StageState`]): written as running when it
/// starts, its heartbeat renewed every [`HEARTBEAT_SECS`] by a thread while it runs, and as done
/// or failed (with the error) when it ends. Returns what `work` returned.
fn with_state<T>(path: &Path, work: impl FnOnce() -> Result<T>) -> Result<T> {
    let started = now_unix_secs();
    let mut state = StageState {
        schema_version: SCHEMA_VERSION,
        job_id: std::env::var("SLURM_JOB_ID").ok(),
        host: host_name(),
        status: StageRunStatus::Running,
        started_unix_secs: started,
        heartbeat_unix_secs: started,
        ended_unix_secs: None,
        error: None,
    };
    write_json_atomic(path, &state)?;
    let stop = Arc::new(AtomicBool::new(false));
    let beat = {
        let (path, state, stop) = (path.to_path_buf(), state.clone(), stop.clone());
        std::thread::spawn(move || heartbeat(path, state, stop))
    };
    let result = work();
    stop.store(true, Ordering::Relaxed);
    let _ = beat.join();
    let ended = now_unix_secs();
    state.heartbeat_unix_secs = ended;
    state.ended_unix_secs = Some(ended);
    match &result {
        Ok(_) => state.status = StageRunStatus::Done,
        Err(e) => {
            state.status = StageRunStatus::Failed;
            state.error = Some(format!("{e:#}"));
        }
    }
    write_json_atomic(path, &state)?;
    result
}

/// Runs the stage labelled `SEED/NAME` (in a batch job), its state in its `state.json`; a
/// failure cancels the jobs of the stages that need it.
pub fn run_stage(study: &Study, label: &str, cancel: &Arc<AtomicBool>) -> Result<()> {
    let task = find_task(study, label)?;
    let (seed, stage) = study.label(task);
    let dir = stage_dir(&study.out, seed, &stage);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let result = with_state(&dir.join("state.json"), || {
        study.execute(task, &Arc::new(AtomicU64::new(0)), cancel)
    });
    if result.is_err() {
        let doomed = dependents_jobs(study, task)?;
        if !doomed.is_empty() {
            eprintln!(
                "{} failed: cancelling the jobs of the stages that need it: {}",
                stage_name(study, task),
                doomed.join(" ")
            );
            scancel(&doomed);
        }
    }
    result
}

/// The jobs (from their `job.json`) of every stage that needs `task`, directly or not.
fn dependents_jobs(study: &Study, task: Task) -> Result<Vec<String>> {
    let tasks = study.tasks();
    let mut doomed: BTreeSet<Task> = BTreeSet::from([task]);
    // `tasks` lists each task after what it needs: one pass finds every dependent.
    for &t in &tasks {
        if study.deps(t).iter().any(|d| doomed.contains(d)) {
            doomed.insert(t);
        }
    }
    doomed.remove(&task);
    let mut ids = Vec::new();
    for t in doomed {
        if let Some(job) = read_job(&task_dir(study, t))? {
            ids.push(job.job_id);
        }
    }
    Ok(ids)
}

/// Writes `stages.json` (every stage's record, from the directory) and the report; returns the
/// report's path and one line per stage that did not complete.
pub fn collect(study: &Study) -> Result<(PathBuf, Vec<String>)> {
    let tasks = study.tasks();
    let p = progress(study, &tasks, now_unix_secs(), true)?;
    let records = stage_records(study, &p);
    write_json_atomic(
        &study.out.join("stages.json"),
        &StagesFile::new(records.clone()),
    )?;
    let report = arena_report::write_report(&study.out)
        .map(|r| r.markdown)
        .context("cannot write the report")?;
    Ok((report, failures_of(&records)))
}

/// [`collect`] as the report job: its own `state.json` in `DIR/slurm/collect/`. Returns the
/// report and the records of the stages that did not complete.
pub fn collect_job(study: &Study) -> Result<(PathBuf, Vec<StageRecord>)> {
    let dir = collect_dir(&study.out);
    std::fs::create_dir_all(&dir)?;
    let result = with_state(&dir.join("state.json"), || collect(study));
    let (report, _) = result?;
    let records = arena_records::read_json::<StagesFile>(&study.out.join("stages.json"))?.stages;
    Ok((
        report,
        records
            .into_iter()
            .filter(|r| r.status != StageStatus::Done)
            .collect(),
    ))
}

/// `--status`: one line per stage and one for the report, from the directory alone.
pub fn status(study: &Study) -> Result<String> {
    let tasks = study.tasks();
    let now = now_unix_secs();
    // The report job starts once every stage's job ended: after it, nothing runs.
    let dir = collect_dir(&study.out);
    let collect_job = read_job(&dir)?;
    let collect_state = read_state(&dir, collect_job.as_ref())?;
    let all_ended = collect_state
        .as_ref()
        .is_some_and(|s| s.status != StageRunStatus::Running);
    let p = progress(study, &tasks, now, all_ended)?;
    let width = tasks
        .iter()
        .map(|&t| study.label(t).1.len())
        .max()
        .unwrap_or(0);
    let mut text = format!("study {} in {}\n", study.plan.name, study.out.display());
    for (task, p) in &p {
        let (seed, stage) = study.label(*task);
        let job = |id: &Option<String>| id.as_ref().map_or(String::new(), |i| format!("job {i} "));
        let detail = match p {
            Progress::Done { wall_secs } => format!("{wall_secs:.1} s"),
            Progress::Running {
                job_id,
                host,
                started_unix_secs,
                heard_secs_ago,
            } => format!(
                "{}on {host} for {:.0} s (heard {:.0} s ago)",
                job(job_id),
                now - started_unix_secs,
                heard_secs_ago
            ),
            Progress::Lost {
                job_id,
                host,
                started_unix_secs,
            } => format!(
                "{}on {host}: silent since {:.0} s after its start; its job died? run the \
                 command again to redo it",
                job(job_id),
                now - started_unix_secs
            ),
            Progress::Failed { job_id, error, .. } => format!("{}{error}", job(job_id)),
            Progress::Skipped { needs } => format!("needs {needs}, which did not complete"),
            Progress::Queued { job_id } | Progress::NeverStarted { job_id } => {
                format!("job {job_id}")
            }
            Progress::NotSubmitted => String::new(),
        };
        text.push_str(&format!(
            "seed {seed:<3} {stage:<width$}  {:<13} {detail}\n",
            p.word()
        ));
    }
    text.push_str(&format!("{}\n", counts(&p)));
    let report = match (collect_state, collect_job) {
        (Some(s), _) if s.status == StageRunStatus::Done => format!(
            "report: {} (written by job {})",
            study.out.join("report.md").display(),
            s.job_id.unwrap_or_default()
        ),
        (Some(s), _) => format!("report: {} {}", s.status, s.error.unwrap_or_default()),
        (None, Some(job)) => format!("report: job {} (after every stage's job)", job.job_id),
        (None, None) => "report: not submitted".into(),
    };
    text.push_str(&report);
    text.push('\n');
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_server::config::ServerConfig;

    const STUDY: &str = r#"
name = "t"
seeds = 1
ticks = 100
[[variant]]
name = "base"
[[variant]]
name = "sqe"
baseline = "base"
anticipation = "lstm"
[[variant]]
name = "hind"
baseline = "base"
anticipation = "hindsight"
"#;

    fn study(out: &Path) -> Study {
        let mut opts = crate::study::plan::tests::options(STUDY, false);
        opts.out = out.to_path_buf();
        Study {
            plan: crate::study::plan(&opts).unwrap(),
            out: out.to_path_buf(),
            config: ServerConfig::default(),
            agents: opts.agents.clone(),
            robots: 2,
            secure: false,
            verbose: false,
        }
    }

    fn job(study: &Study, task: Task, id: &str) {
        let dir = task_dir(study, task);
        std::fs::create_dir_all(&dir).unwrap();
        write_json_atomic(
            &dir.join("job.json"),
            &StageJob {
                schema_version: SCHEMA_VERSION,
                job_id: id.into(),
                submitted_unix_secs: 1.0,
                after_job_ids: vec![],
            },
        )
        .unwrap();
    }

    fn state(study: &Study, task: Task, id: &str, status: StageRunStatus, heartbeat: f64) {
        write_json_atomic(
            &task_dir(study, task).join("state.json"),
            &StageState {
                schema_version: SCHEMA_VERSION,
                job_id: Some(id.into()),
                host: "node7".into(),
                status,
                started_unix_secs: 100.0,
                heartbeat_unix_secs: heartbeat,
                ended_unix_secs: (status != StageRunStatus::Running).then_some(130.0),
                error: (status == StageRunStatus::Failed).then(|| "agent refused".into()),
            },
        )
        .unwrap();
    }

    const BASE: Task = Task::Run {
        seed: 0,
        variant: 0,
    };
    const SQE: Task = Task::Run {
        seed: 0,
        variant: 1,
    };
    const HIND: Task = Task::Run {
        seed: 0,
        variant: 2,
    };
    const LSTM0: Task = Task::Lstm {
        seed: 0,
        baseline: 0,
        action: false,
        robot: 0,
    };

    fn word(p: &[(Task, Progress)], task: Task) -> Progress {
        p.iter().find(|(t, _)| *t == task).unwrap().1.clone()
    }

    #[test]
    fn the_directory_alone_says_how_far_each_stage_got() {
        let dir = tempfile::tempdir().unwrap();
        let s = study(dir.path());
        let tasks = s.tasks();
        let p = progress(&s, &tasks, 200.0, false).unwrap();
        assert!(p.iter().all(|(_, p)| *p == Progress::NotSubmitted));

        job(&s, BASE, "11");
        job(&s, LSTM0, "12");
        job(&s, HIND, "14");
        state(&s, BASE, "11", StageRunStatus::Running, 190.0);
        let p = progress(&s, &tasks, 200.0, false).unwrap();
        assert!(
            matches!(word(&p, BASE), Progress::Running { heard_secs_ago, .. } if heard_secs_ago == 10.0)
        );
        assert_eq!(
            word(&p, LSTM0),
            Progress::Queued {
                job_id: "12".into()
            }
        );
        assert_eq!(word(&p, SQE), Progress::NotSubmitted);

        // Silent too long: its job died; what needs it will not run.
        let late = 190.0 + LOST_AFTER_SECS + 1.0;
        let p = progress(&s, &tasks, late, false).unwrap();
        assert!(matches!(word(&p, BASE), Progress::Lost { .. }));
        assert_eq!(
            word(&p, LSTM0),
            Progress::Skipped {
                needs: "seed 0 base".into()
            }
        );
        assert_eq!(
            word(&p, SQE),
            Progress::Skipped {
                needs: "seed 0 lstm_base_observed_robot_0".into()
            }
        );

        // A new job for the stage: the old job's state is not its state.
        job(&s, BASE, "21");
        let p = progress(&s, &tasks, late, false).unwrap();
        assert_eq!(
            word(&p, BASE),
            Progress::Queued {
                job_id: "21".into()
            }
        );
        state(&s, BASE, "21", StageRunStatus::Failed, 130.0);
        let p = progress(&s, &tasks, late, true).unwrap();
        assert!(
            matches!(word(&p, BASE), Progress::Failed { ref error, wall_secs, .. } if error == "agent refused" && wall_secs == 30.0)
        );
        let records = stage_records(&s, &p);
        let by = |name: &str| records.iter().find(|r| r.stage == name).cloned();
        assert_eq!(by("base").unwrap().status, StageStatus::Failed);
        let hind = by("hind").unwrap();
        assert_eq!(hind.status, StageStatus::Skipped);
        assert_eq!(
            hind.error.as_deref(),
            Some("needs seed 0 base, which did not complete"),
            "the local executor's words"
        );
        assert_eq!(by("sqe").unwrap().status, StageStatus::Skipped);
    }

    #[test]
    fn at_the_end_a_running_stage_is_lost_and_a_queued_one_never_started() {
        let dir = tempfile::tempdir().unwrap();
        let s = study(dir.path());
        let tasks = s.tasks();
        job(&s, BASE, "11");
        state(&s, BASE, "11", StageRunStatus::Running, 199.0);
        job(&s, HIND, "14");
        let p = progress(&s, &tasks, 200.0, true).unwrap();
        assert!(matches!(word(&p, BASE), Progress::Lost { .. }));
        let records = stage_records(&s, &p);
        let base = records.iter().find(|r| r.stage == "base").unwrap();
        assert!(base
            .error
            .as_deref()
            .unwrap()
            .contains("job 11 died on node7"));
        assert_eq!(
            records.iter().find(|r| r.stage == "hind").unwrap().status,
            StageStatus::Skipped
        );
    }

    #[test]
    fn scripts_carry_the_options_and_run_one_stage() {
        let slurm = SlurmOptions {
            partition: Some("cpu".into()),
            account: Some("lab".into()),
            time_limit: Some("02:00:00".into()),
            mem: Some("2G".into()),
            sbatch_args: vec!["--qos=long".into()],
            cpus_lstm: 1,
            ..SlurmOptions::default()
        };
        let text = script(
            "arena-t-s0-base",
            Path::new("/shared/s/slurm/seed_0/base"),
            3,
            &slurm,
            "seed 0, stage base",
            &[
                "/opt/arena".into(),
                "study".into(),
                "/shared/my study.toml".into(),
                "--stage".into(),
                "0/base".into(),
            ],
        );
        for line in [
            "#SBATCH --job-name=arena-t-s0-base",
            "#SBATCH --output=/shared/s/slurm/seed_0/base/slurm-%j.out",
            "#SBATCH --cpus-per-task=3",
            "#SBATCH --partition=cpu",
            "#SBATCH --account=lab",
            "#SBATCH --time=02:00:00",
            "#SBATCH --mem=2G",
            "#SBATCH --qos=long",
            "exec /opt/arena study '/shared/my study.toml' --stage 0/base",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} not in\n{text}");
        }
        let dir = tempfile::tempdir().unwrap();
        let s = study(dir.path());
        assert_eq!(cpus(&s, BASE, &slurm), 3, "server and two robots");
        assert_eq!(cpus(&s, LSTM0, &slurm), 1);
        assert_eq!(
            sbatch_args(Path::new("j.sh"), "afterok", &["4".into(), "5".into()]),
            ["--parsable", "--dependency=afterok:4:5", "j.sh"]
        );
        assert_eq!(quote("it's"), "'it'\\''s'");
    }

    #[test]
    fn sbatch_and_squeue_outputs_parse() {
        assert_eq!(parse_job_id("42\n").unwrap(), "42");
        assert_eq!(parse_job_id("42;cluster\n").unwrap(), "42");
        assert!(parse_job_id("Submitted batch job 42").is_err());
        assert_eq!(parse_max_cpus("2\n"), Some(2));
        assert_eq!(parse_max_cpus("4+\n64\n"), Some(64));
        assert_eq!(parse_max_cpus(""), None);
        let alive = parse_alive("7 RUNNING\n8 PENDING\n9 COMPLETED\n10 CANCELLED\n11 COMPLETING\n");
        assert_eq!(alive, BTreeSet::from(["7".to_string(), "8".to_string()]));
    }

    #[test]
    fn a_stage_is_named_by_seed_and_name() {
        let dir = tempfile::tempdir().unwrap();
        let s = study(dir.path());
        assert_eq!(
            find_task(&s, "0/lstm_base_observed_robot_0").unwrap(),
            LSTM0
        );
        assert!(find_task(&s, "1/base").is_err());
        assert!(find_task(&s, "base").is_err());
    }

    #[test]
    fn node_local_directories_are_named() {
        assert!(node_local(Path::new("/tmp/study")).is_some());
        assert!(node_local(Path::new("/dev/shm/x")).is_some());
    }
}
