//! `arena study --executor slurm` on a real one-node Slurm cluster that the test starts on this
//! machine: Debian's `munged`, `slurmctld` and `slurmd` in the foreground as root, with a
//! minimal configuration written here (loopback only, `proctrack/linuxproc`, `task/none`, no
//! accounting, `kill_invalid_depend`, the node's real CPUs from `slurmd -C`). The cluster's
//! jobs are cancelled, its daemons killed by PID and its files removed when the test ends,
//! whatever happens ([`Cluster`]'s `Drop`).
//!
//! Slurm's packages are needed (`.ci/run` installs them): without them the tests fail and say
//! so. The daemons run as root: as another user the tests say SKIPPED and pass, as
//! `distributed.rs` does for network namespaces (CI runs as root).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use std::os::unix::fs::PermissionsExt;

use anyhow::{bail, Context, Result};
use arena_records::{StageJob, StageRunStatus, StageState, StageStatus, StagesFile, StudyPlan};
use arena_tests::{free_port, wait_until, Launch, Proc};

/// One cluster at a time: both tests' jobs would share the node's CPUs.
static ONE_CLUSTER: Mutex<()> = Mutex::new(());

/// The Slurm and MUNGE programs the cluster needs, in `PATH` or `/usr/sbin`.
fn program(name: &str) -> PathBuf {
    let dirs = std::env::var("PATH").unwrap_or_default();
    std::env::split_paths(&dirs)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/usr/bin")])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!(
                "`{name}` is not installed: the Slurm tests need Debian's slurmctld, slurmd, \
                 slurm-client and munge (apt-get install slurmctld slurmd slurm-client munge; \
                 .ci/run installs them)"
            )
        })
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .map(|l| l.split_whitespace().nth(1) == Some("0"))
        })
        .unwrap_or(false)
}

/// A one-node Slurm cluster on loopback, for the life of the value.
struct Cluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
    /// munged, slurmctld, slurmd: stopped in the reverse order.
    daemons: Vec<Proc>,
}

impl Cluster {
    /// Starts it and waits (at most 60 s) until its node is idle; `None` when not root.
    fn start() -> Result<Option<Cluster>> {
        let (munged, slurmctld, slurmd) =
            (program("munged"), program("slurmctld"), program("slurmd"));
        for tool in ["sbatch", "squeue", "scancel", "sinfo", "scontrol"] {
            program(tool);
        }
        if !is_root() {
            eprintln!("SKIPPED: the Slurm cluster's daemons run as root");
            return Ok(None);
        }
        let dir = tempfile::Builder::new().prefix("arena-slurm-").tempdir()?;
        let d = dir.path();
        for sub in ["state", "spool", "log"] {
            std::fs::create_dir_all(d.join(sub))?;
        }
        let key: Vec<u8> = (0..1024).map(|i| (i * 7919 % 251) as u8).collect();
        let key_file = d.join("munge.key");
        std::fs::write(&key_file, key)?;
        std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600))?;
        let socket = d.join("munge.sock");
        let mut cluster = Cluster {
            conf: d.join("slurm.conf"),
            daemons: Vec::new(),
            dir,
        };
        let d = cluster.dir.path().to_path_buf();
        cluster.daemons.push(
            Launch::new("munged", munged)
                .args(["--foreground", "--force"])
                .arg(format!("--socket={}", socket.display()))
                .arg(format!("--key-file={}", key_file.display()))
                .arg(format!("--log-file={}", d.join("log/munged.log").display()))
                .arg(format!("--pid-file={}", d.join("munged.pid").display()))
                .arg(format!("--seed-file={}", d.join("munged.seed").display()))
                .start(&d.join("log/munged.out"))?,
        );
        wait_until(Duration::from_secs(10), "munged's socket", || {
            socket.exists()
        })?;
        // The node as slurmd sees it (CPUs, sockets, cores, memory), named localhost.
        let hardware = Launch::new("slurmd -C", &slurmd)
            .arg("-C")
            .output(Duration::from_secs(30))?;
        let node = String::from_utf8_lossy(&hardware.stdout)
            .lines()
            .find(|l| l.starts_with("NodeName="))
            .context("slurmd -C printed no NodeName line")?
            .split_whitespace()
            .skip(1)
            .collect::<Vec<_>>()
            .join(" ");
        let (ctld_port, d_port) = (free_port(), free_port());
        let conf = format!(
            "ClusterName=arena-e2e\n\
             SlurmctldHost=localhost(127.0.0.1)\n\
             SlurmctldPort={ctld_port}\n\
             SlurmdPort={d_port}\n\
             CommunicationParameters=NoCtldInAddrAny,NoInAddrAny\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={socket}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             StateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/log/slurmctld.log\n\
             SlurmdLogFile={d}/log/slurmd.log\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             SwitchType=switch/none\n\
             MpiDefault=none\n\
             ReturnToService=2\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\n\
             SchedulerType=sched/backfill\n\
             # Slurm 22.05 reads kill_invalid_depend here (SchedulerParameters no longer has it).\n\
             DependencyParameters=kill_invalid_depend\n\
             NodeName=localhost NodeAddr=127.0.0.1 {node} State=UNKNOWN\n\
             PartitionName=arena Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
            d = d.display(),
        );
        std::fs::write(&cluster.conf, conf)?;
        let conf = cluster.conf.display().to_string();
        cluster.daemons.push(
            Launch::new("slurmctld", slurmctld)
                .args(["-D", "-c", "-f", &conf])
                .start(&d.join("log/slurmctld.out"))?,
        );
        cluster.daemons.push(
            Launch::new("slurmd", slurmd)
                .args(["-D", "-N", "localhost", "-f", &conf])
                .start(&d.join("log/slurmd.out"))?,
        );
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let out = cluster
                .tool("sinfo")
                .args(["--noheader", "--Node", "--format=%T"])
                .output(Duration::from_secs(10));
            if out.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle") {
                return Ok(Some(cluster));
            }
            if Instant::now() >= deadline {
                bail!(
                    "the cluster's node is not idle after 60 s:\n{}",
                    cluster.logs()
                );
            }
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    /// A Slurm command of this cluster.
    fn tool(&self, name: &str) -> Launch {
        Launch::new(name, program(name)).env("SLURM_CONF", self.conf.display().to_string())
    }

    /// `arena study FILE --executor slurm`, with this cluster's configuration.
    fn study(&self, file: &Path, out: &Path) -> Launch {
        Launch::arena("study")
            .env("SLURM_CONF", self.conf.display().to_string())
            .arg(file.display().to_string())
            .out(out)
            .args(["--executor", "slurm", "--cpus-run", "1"])
    }

    /// The ids of the jobs the cluster still knows as queued or running.
    fn jobs(&self) -> Vec<String> {
        self.tool("squeue")
            .args(["--noheader", "--format=%i %T"])
            .output(Duration::from_secs(10))
            .map(|o| {
                String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .filter(|l| {
                        ["PENDING", "RUNNING", "SUSPENDED"]
                            .iter()
                            .any(|s| l.contains(s))
                    })
                    .filter_map(|l| l.split_whitespace().next().map(String::from))
                    .collect()
            })
            .unwrap_or_default()
    }

    fn logs(&self) -> String {
        ["slurmctld.log", "slurmd.log"]
            .iter()
            .map(|f| {
                let text = std::fs::read_to_string(self.dir.path().join("log").join(f))
                    .unwrap_or_default();
                let tail: Vec<&str> = text.lines().rev().take(30).collect();
                format!(
                    "== {f}\n{}",
                    tail.into_iter().rev().collect::<Vec<_>>().join("\n")
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Every job of this cluster (its SLURM_CONF: no other cluster's), then the daemons.
        let _ = self
            .tool("scancel")
            .arg("--user=root")
            .output(Duration::from_secs(10));
        let _ = wait_until(Duration::from_secs(30), "the cluster's jobs to end", || {
            self.jobs().is_empty()
        });
        while let Some(mut daemon) = self.daemons.pop() {
            daemon.kill();
        }
    }
}

fn write_study(dir: &Path, name: &str, text: &str) -> PathBuf {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    file
}

fn stages(out: &Path) -> Vec<arena_records::StageRecord> {
    arena_records::read_json::<StagesFile>(&out.join("stages.json"))
        .unwrap()
        .stages
}

fn stage_of(out: &Path, seed: u64, name: &str) -> arena_records::StageRecord {
    stages(out)
        .into_iter()
        .find(|s| s.seed == seed && s.stage == name)
        .unwrap_or_else(|| panic!("no record of seed {seed} {name} in {}", out.display()))
}

fn slurm_dir(out: &Path, stage: &str) -> PathBuf {
    out.join("slurm/seed_0").join(stage)
}

/// The report's JSON without what differs between two executions of one study: the command
/// line, the time it was written, wall times and speeds, the directory's own path.
fn comparable_report(out: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value, dir: &str) {
        match v {
            serde_json::Value::Object(map) => {
                for key in [
                    "generated_at",
                    "command",
                    "wall_secs",
                    "total_stage_secs",
                    "ticks_per_sec",
                ] {
                    map.remove(key);
                }
                map.values_mut().for_each(|x| strip(x, dir));
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(|x| strip(x, dir)),
            serde_json::Value::String(s) => *s = s.replace(dir, "<DIR>"),
            _ => {}
        }
    }
    let mut report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    strip(&mut report, &out.display().to_string());
    report
}

/// The paths at which `a` and `b` differ (`/tests/0/seeds`), for a short message.
fn differences(at: &str, a: &serde_json::Value, b: &serde_json::Value) -> Vec<String> {
    use serde_json::Value::{Array, Object};
    match (a, b) {
        (Object(x), Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter()
                .flat_map(|k| match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => differences(&format!("{at}/{k}"), p, q),
                    _ => vec![format!("{at}/{k}")],
                })
                .collect()
        }
        (Array(x), Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .flat_map(|(i, (p, q))| differences(&format!("{at}/{i}"), p, q))
            .collect(),
        _ if a == b => Vec::new(),
        _ => vec![at.to_string()],
    }
}

const SAME: &str = r#"
name = "slurm_same"
description = "A baseline, its LSTMs and an LSTM variant, tiny."
seeds = 1
ticks = 600
turn_radps = 0.5
[lstm]
epochs = 1

[[variant]]
name = "base"

[[variant]]
name = "sqe"
baseline = "base"
anticipation = "lstm"
agent = { metric = "squared_euclidean" }
"#;

/// The same study through the local executor and through Slurm: byte-identical records and
/// LSTMs, the same stages and the same report (but for wall times); each stage's job, start and
/// end in its own directory; `--status` from the directory; a second submission submits
/// nothing.
#[test]
fn a_study_through_slurm_gives_the_local_records_and_report() {
    let _one = ONE_CLUSTER.lock().unwrap_or_else(|e| e.into_inner());
    let Some(cluster) = Cluster::start().unwrap() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let file = write_study(tmp.path(), "same", SAME);
    let local = tmp.path().join("local");
    Launch::arena("study")
        .arg(file.display().to_string())
        .out(&local)
        .jobs(2)
        .quiet()
        .start(&local.with_extension("log"))
        .unwrap()
        .expect_success(Duration::from_secs(300));

    // A stage no node can hold is refused before anything is submitted (Slurm would keep it
    // pending for ever).
    let too_big = tmp.path().join("too_big");
    let refused = Launch::arena("study")
        .env("SLURM_CONF", cluster.conf.display().to_string())
        .arg(file.display().to_string())
        .out(&too_big)
        .args(["--executor", "slurm", "--cpus-run", "100000"])
        .output(Duration::from_secs(60))
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "{stderr}");
    assert!(stderr.contains("seed 0 base needs 100000 CPUs"), "{stderr}");
    assert!(!slurm_dir(&too_big, "base").join("job.json").exists());
    assert!(cluster.jobs().is_empty());

    let slurm = tmp.path().join("slurm");
    let mut submit = cluster
        .study(&file, &slurm)
        .arg("--wait")
        .start(&slurm.with_extension("log"))
        .unwrap();
    let status = submit.wait(Duration::from_secs(300)).unwrap();
    assert!(
        status.success(),
        "{}\n{}",
        submit.log_text(),
        cluster.logs()
    );
    crate::records::every_record_round_trips(&slurm);

    let plan: StudyPlan = arena_records::read_json(&slurm.join("study.json")).unwrap();
    for v in &plan.variants {
        for file in ["ticks.csv", "telemetry.csv", "segments.csv"] {
            let read = |out: &Path| std::fs::read(out.join("seed_0").join(&v.name).join(file));
            assert!(
                read(&slurm).unwrap() == read(&local).unwrap(),
                "{}/{file} differs between the executors",
                v.name
            );
        }
    }
    for robot in 0..2 {
        let model = format!("seed_0/lstm/base-observed/robot_{robot}.safetensors");
        assert!(
            std::fs::read(slurm.join(&model)).unwrap()
                == std::fs::read(local.join(&model)).unwrap(),
            "{model} differs"
        );
    }
    let names = |out: &Path| -> Vec<(u64, String, StageStatus)> {
        stages(out)
            .into_iter()
            .map(|s| (s.seed, s.stage, s.status))
            .collect()
    };
    assert_eq!(names(&slurm), names(&local));
    assert_eq!(names(&slurm).len(), 4);
    let differences = differences("", &comparable_report(&slurm), &comparable_report(&local));
    assert!(
        differences.is_empty(),
        "report.json differs at {differences:?}"
    );

    // Each stage: its job and its own account of it, in its directory.
    for stage in [
        "base",
        "lstm_base_observed_robot_0",
        "lstm_base_observed_robot_1",
        "sqe",
    ] {
        let dir = slurm_dir(&slurm, stage);
        let job: StageJob = arena_records::read_json(&dir.join("job.json")).unwrap();
        let state: StageState = arena_records::read_json(&dir.join("state.json")).unwrap();
        assert_eq!(
            state.job_id.as_deref(),
            Some(job.job_id.as_str()),
            "{stage}"
        );
        assert_eq!(state.status, StageRunStatus::Done, "{stage}");
        assert_eq!(state.host, "localhost");
        let ended = state.ended_unix_secs.unwrap();
        assert!(
            job.submitted_unix_secs <= state.started_unix_secs && state.started_unix_secs <= ended
        );
        assert!(dir.join(format!("slurm-{}.out", job.job_id)).is_file());
    }
    let sqe: StageJob =
        arena_records::read_json(&slurm_dir(&slurm, "sqe").join("job.json")).unwrap();
    assert_eq!(
        sqe.after_job_ids.len(),
        2,
        "the variant waits for its two LSTMs"
    );

    let status = cluster
        .study(&file, &slurm)
        .arg("--status")
        .output(Duration::from_secs(60))
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "{text}");
    assert!(text.contains("4 stages: 4 done"), "{text}");
    assert!(text.contains("report: "), "{text}");

    // Nothing left to do: nothing submitted, the records untouched.
    let base_job = std::fs::read(slurm_dir(&slurm, "base").join("job.json")).unwrap();
    let again = cluster
        .study(&file, &slurm)
        .output(Duration::from_secs(60))
        .unwrap();
    let text = String::from_utf8_lossy(&again.stdout);
    assert!(again.status.success(), "{text}");
    assert!(text.contains("every stage is complete (4)"), "{text}");
    assert_eq!(
        std::fs::read(slurm_dir(&slurm, "base").join("job.json")).unwrap(),
        base_job
    );
}

const FAULTS: &str = r#"
name = "slurm_faults"
seeds = 1
ticks = 12000
turn_radps = 0.5

[[variant]]
name = "base"
policy = "avoid"

[[variant]]
name = "after_base"
baseline = "base"
policy = "random"

[[variant]]
name = "refused"
agent = { danger_threshold = 0.9, caution_threshold = 0.1 }

[[variant]]
name = "after_refused"
baseline = "refused"
policy = "avoid"
"#;

/// A stage whose agents refuse their options fails, its dependent is cancelled and the report
/// says which and why; a job killed with `scancel` while its stage runs is lost, and the next
/// invocation redoes it and what needs it, and only those. Ctrl-C of a waiting submitter leaves
/// the jobs alone and says how to cancel them.
#[test]
fn a_failed_stage_cancels_its_dependents_and_a_killed_job_is_redone() {
    let _one = ONE_CLUSTER.lock().unwrap_or_else(|e| e.into_inner());
    let Some(cluster) = Cluster::start().unwrap() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let file = write_study(tmp.path(), "faults", FAULTS);
    let out = tmp.path().join("study");
    let mut first = cluster
        .study(&file, &out)
        .arg("--wait")
        .start(&tmp.path().join("first.log"))
        .unwrap();
    let job_of = |stage: &str| -> String {
        arena_records::read_json::<StageJob>(&slurm_dir(&out, stage).join("job.json"))
            .unwrap()
            .job_id
    };
    let base_state = slurm_dir(&out, "base").join("state.json");
    wait_until(
        Duration::from_secs(120),
        "the baseline's stage to start",
        || {
            arena_records::read_json::<StageState>(&base_state)
                .is_ok_and(|s| s.status == StageRunStatus::Running)
        },
    )
    .unwrap_or_else(|e| panic!("{e}\n{}\n{}", first.log_text(), cluster.logs()));
    // Suspended, the baseline's run cannot end before it is killed, however fast the machine.
    let base_job = job_of("base");
    let suspend = cluster
        .tool("scontrol")
        .args(["suspend", &base_job])
        .output(Duration::from_secs(10))
        .unwrap();
    assert!(
        suspend.status.success(),
        "{}",
        String::from_utf8_lossy(&suspend.stderr)
    );
    // Ctrl-C of the waiting submitter: it stops waiting, says how to cancel, the jobs go on.
    Launch::new("kill -INT", "kill")
        .args(["-INT", &first.pid().to_string()])
        .output(Duration::from_secs(10))
        .unwrap();
    let status = first.wait(Duration::from_secs(30)).unwrap();
    let log = first.log_text();
    assert!(!status.success(), "{log}");
    assert!(
        log.contains("stopped waiting; the jobs keep running (cancel them with: scancel "),
        "{log}"
    );
    assert!(cluster.jobs().contains(&job_of("base")), "{log}");
    // Kill the baseline's job while it runs.
    let killed = job_of("base");
    cluster
        .tool("scancel")
        .arg(&killed)
        .output(Duration::from_secs(10))
        .unwrap();
    // The report job runs once every other job ended.
    let collect_state = out.join("slurm/collect/state.json");
    wait_until(Duration::from_secs(180), "the report job", || {
        arena_records::read_json::<StageState>(&collect_state)
            .is_ok_and(|s| s.status == StageRunStatus::Done)
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", cluster.logs()));
    let refused = stage_of(&out, 0, "refused");
    assert_eq!(refused.status, StageStatus::Failed);
    assert!(
        refused.error.as_deref().unwrap().contains("exited with"),
        "{refused:?}"
    );
    let skipped = stage_of(&out, 0, "after_refused");
    assert_eq!(skipped.status, StageStatus::Skipped);
    assert_eq!(
        skipped.error.as_deref(),
        Some("needs seed 0 refused, which did not complete")
    );
    assert!(
        !slurm_dir(&out, "after_refused").join("state.json").exists(),
        "the dependent of a failed stage never started"
    );
    let base = stage_of(&out, 0, "base");
    assert_eq!(base.status, StageStatus::Failed);
    assert!(
        base.error
            .as_deref()
            .unwrap()
            .contains(&format!("job {killed} died")),
        "{base:?}"
    );
    assert_eq!(stage_of(&out, 0, "after_base").status, StageStatus::Skipped);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("after_refused"), "{report}");
    let status = cluster
        .study(&file, &out)
        .arg("--status")
        .output(Duration::from_secs(60))
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    let line = |stage: &str| {
        text.lines()
            .find(|l| l.split_whitespace().nth(2) == Some(stage))
            .unwrap_or_else(|| panic!("--status has no line of {stage}:\n{text}"))
            .to_string()
    };
    assert!(line("refused").contains(" failed "), "{text}");
    let after = line("after_refused");
    assert!(
        after.contains(" skipped ")
            && after.contains("needs seed 0 refused, which did not complete"),
        "{text}"
    );
    assert!(line("base").contains(" lost "), "{text}");
    assert!(text.contains("4 stages: "), "{text}");

    // Again, waiting: the killed stage and its dependent are redone; the refused one fails again.
    let refused_job = job_of("refused");
    let mut second = cluster
        .study(&file, &out)
        .arg("--wait")
        .start(&out.with_extension("log"))
        .unwrap();
    let status = second.wait(Duration::from_secs(300)).unwrap();
    let log = second.log_text();
    assert!(
        !status.success(),
        "a study with a failed stage succeeded:\n{log}"
    );
    assert!(log.contains("2 stage(s) did not complete"), "{log}");
    assert!(
        log.contains("seed 0 after_refused skipped: needs seed 0 refused, which did not complete"),
        "{log}"
    );
    assert_ne!(
        job_of("base"),
        killed,
        "the killed stage was submitted again"
    );
    assert_ne!(job_of("refused"), refused_job);
    for stage in ["base", "after_base"] {
        assert_eq!(
            stage_of(&out, 0, stage).status,
            StageStatus::Done,
            "{stage}"
        );
        let summary = arena_tests::summary(&out.join("seed_0").join(stage)).unwrap();
        assert_eq!(summary.ticks_completed, 12000);
    }
}
