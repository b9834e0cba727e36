//! A cable pulled for 5 s (issue 14, item 2): the server on one "host", the agents on another
//! (the network namespaces of [`crate::distributed`]), and in the middle of the runs the veth
//! between them is taken down (`ip link set … down`) for 5 s, then brought back up. Needs root
//! and iproute2's `ip`; without them the test says SKIPPED and passes, as the distributed one.
//!
//! Three arenas cross the link at once, and a fourth, the reference, runs on the server host's
//! loopback, untouched:
//!
//! * **lockstep, Zenoh's default lease (10 s)**: the outage is shorter than the lease, so no
//!   session ends: TCP holds the unsent bytes and retransmits them once the link is back. The
//!   run pauses and resumes by itself; the agents never lose the server.
//! * **lockstep, a 1 s lease** (`transport/link/tx/lease`, on every process of that arena): the
//!   lease expires during the outage, both ends close the session, the agents see the server's
//!   token go and wait for it (`agent-rs/src/link.rs`), Zenoh re-connects them once the link is
//!   back (`connect/retry`), the server sees their tokens again and re-sends the current tick.
//! * **real time, 20 Hz, default lease**: the server keeps ticking with the link down; every
//!   tick without a fresh command keeps the robot's previous one and is counted in
//!   `summary.json` (`robots[k].missed_deadlines`), and the run completes on time.
//!
//! Both lockstep runs' `ticks.csv`, `telemetry.csv` and `segments.csv` are byte for byte the
//! reference's.

use std::path::Path;
use std::time::{Duration, Instant};

use arena_records::RunStatus;
use arena_tests::{bin, strings, summary, Proc};

use crate::distributed::{TwoHosts, SERVER_ADDR};

/// Ticks of each lockstep run: enough that the outage falls in the middle.
const LOCKSTEP_TICKS: u64 = 2000;
/// The outage starts once both lockstep runs recorded this many ticks.
const OUTAGE_AT_TICK: u64 = 200;
/// How long the link is down.
const OUTAGE: Duration = Duration::from_secs(5);
/// The real-time run: 20 Hz for 12 s.
const REALTIME_HZ: u64 = 20;
const REALTIME_TICKS: u64 = 240;

/// One arena: its name (the directory of its records) and its processes (server first).
struct Arena {
    name: &'static str,
    procs: Vec<Proc>,
}

/// Starts an arena named `name`: `arena serve` (seed 4, `ticks`, `extra` flags, records in
/// `dir/name`) in the server's namespace listening on `endpoint`, and two random-policy agents in
/// `agent_ns` connecting to it, every process with the Zenoh settings `cfg`.
#[allow(clippy::too_many_arguments)]
fn start_arena(
    hosts: &TwoHosts,
    dir: &Path,
    name: &'static str,
    (endpoint, agent_ns): (&str, &str),
    ticks: u64,
    extra: &[&str],
    cfg: &[&str],
) -> Arena {
    let out = dir.join(name);
    let cfg_args: Vec<String> = cfg
        .iter()
        .flat_map(|c| ["--cfg".into(), c.to_string()])
        .collect();
    let mut args = strings(&[
        "serve",
        "--listen",
        endpoint,
        "--ticks",
        &ticks.to_string(),
        "--seed",
        "4",
        "--no-mcap",
        "--set",
        "run.flush_every_ticks=20",
        "--out",
        &out.display().to_string(),
    ]);
    args.extend(strings(extra));
    args.extend(cfg_args.iter().cloned());
    let mut procs = vec![hosts.start(
        &hosts.server_ns,
        &format!("server ({name})"),
        &bin("arena"),
        &args,
        &dir.join(format!("{name}-server.log")),
    )];
    for robot in 0..2 {
        let mut args = strings(&[
            "--robot",
            &robot.to_string(),
            "--policy",
            "random",
            "--seed",
            &(40 + robot).to_string(),
            "--connect",
            endpoint,
            "--wait-server-secs",
            "30",
        ]);
        args.extend(cfg_args.iter().cloned());
        procs.push(hosts.start(
            agent_ns,
            &format!("agent {robot} ({name})"),
            &bin("arena-agent"),
            &args,
            &dir.join(format!("{name}-agent-{robot}.log")),
        ));
    }
    Arena { name, procs }
}

impl Arena {
    /// Ticks recorded so far (`ticks.csv` is flushed every 20 ticks).
    fn ticks_recorded(&self, dir: &Path) -> u64 {
        let text =
            std::fs::read_to_string(dir.join(self.name).join("ticks.csv")).unwrap_or_default();
        (text.lines().count().saturating_sub(1) / 2) as u64
    }

    /// Waits (bounded) for every process, each must succeed.
    fn expect_success(&mut self) {
        for p in &mut self.procs {
            p.expect_success(Duration::from_secs(60));
        }
    }

    /// How many of its agents logged that they lost the server.
    fn agents_that_lost_the_server(&self) -> usize {
        self.procs[1..]
            .iter()
            .filter(|p| p.log_text().contains("lost the server"))
            .count()
    }
}

#[test]
fn a_link_down_for_5_s_pauses_lockstep_runs_and_costs_real_time_ones_their_deadlines() {
    let Some(hosts) = TwoHosts::create("o").unwrap() else {
        eprintln!("SKIPPED: network namespaces need root and iproute2's `ip`");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let across = |port: u16| format!("tcp/{SERVER_ADDR}:{port}");
    let (long, short, realtime) = (across(7447), across(7448), across(7449));
    let started = Instant::now();
    let mut reference = start_arena(
        &hosts,
        dir,
        "reference",
        ("tcp/127.0.0.1:7450", &hosts.server_ns),
        LOCKSTEP_TICKS,
        &[],
        &[],
    );
    let agent_ns = hosts.agent_ns.clone();
    let mut long_lease = start_arena(
        &hosts,
        dir,
        "long-lease",
        (&long, &agent_ns),
        LOCKSTEP_TICKS,
        &[],
        &[],
    );
    let lease_1_s = ["transport/link/tx/lease:1000"];
    let mut short_lease = start_arena(
        &hosts,
        dir,
        "short-lease",
        (&short, &agent_ns),
        LOCKSTEP_TICKS,
        &[],
        &lease_1_s,
    );
    let mut realtime = start_arena(
        &hosts,
        dir,
        "realtime",
        (&realtime, &agent_ns),
        REALTIME_TICKS,
        &["--realtime", "--set", &format!("run.rate_hz={REALTIME_HZ}")],
        &[],
    );

    // Bounded: 60 s for both lockstep runs to get going.
    let deadline = Instant::now() + Duration::from_secs(60);
    while long_lease.ticks_recorded(dir) < OUTAGE_AT_TICK
        || short_lease.ticks_recorded(dir) < OUTAGE_AT_TICK
    {
        assert!(
            Instant::now() < deadline,
            "the lockstep runs did not reach tick {OUTAGE_AT_TICK}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    hosts.set_link(false).unwrap();
    let down_at = Instant::now();
    let realtime_before = realtime.ticks_recorded(dir);
    // The lockstep runs stop where they are (give in-flight answers 1 s to land or not)...
    std::thread::sleep(Duration::from_secs(1));
    let frozen = [
        long_lease.ticks_recorded(dir),
        short_lease.ticks_recorded(dir),
    ];
    std::thread::sleep(OUTAGE - down_at.elapsed());
    assert_eq!(
        [
            long_lease.ticks_recorded(dir),
            short_lease.ticks_recorded(dir)
        ],
        frozen,
        "a lockstep run went on without its agents"
    );
    // ... while the real-time one goes on.
    let realtime_during = realtime.ticks_recorded(dir);
    hosts.set_link(true).unwrap();
    let up_at = Instant::now();
    assert!(
        frozen.iter().all(|&t| t < LOCKSTEP_TICKS),
        "a lockstep run completed before the outage: {frozen:?}"
    );
    assert!(
        realtime_during >= realtime_before + 3 * REALTIME_HZ,
        "the real-time run stopped with the link: {realtime_before} → {realtime_during} ticks"
    );

    for arena in [
        &mut reference,
        &mut long_lease,
        &mut short_lease,
        &mut realtime,
    ] {
        arena.expect_success();
    }
    eprintln!(
        "outage: lockstep frozen at {frozen:?} ticks; all done {:.1} s after the link came back, \
         {:.1} s in all",
        up_at.elapsed().as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    for arena in [&long_lease, &short_lease] {
        let s = summary(&dir.join(arena.name)).unwrap();
        assert_eq!(s.status, RunStatus::Completed, "{}", arena.name);
        assert_eq!(s.ticks_completed, LOCKSTEP_TICKS, "{}", arena.name);
        for file in ["ticks.csv", "telemetry.csv", "segments.csv"] {
            let across = std::fs::read(dir.join(arena.name).join(file)).unwrap();
            let clean = std::fs::read(dir.join("reference").join(file)).unwrap();
            assert!(
                across == clean,
                "{file} of {} differs from the reference",
                arena.name
            );
        }
        eprintln!(
            "{}: joins {:?}, leaves {:?}, agents that lost the server: {}",
            arena.name,
            s.robots.iter().map(|r| r.joins).collect::<Vec<_>>(),
            s.robots.iter().map(|r| r.leaves).collect::<Vec<_>>(),
            arena.agents_that_lost_the_server()
        );
    }
    // Within its lease, a session outlives the outage; past it, it ends and is re-made.
    assert_eq!(long_lease.agents_that_lost_the_server(), 0);
    assert_eq!(short_lease.agents_that_lost_the_server(), 2);
    let s = summary(&dir.join("short-lease")).unwrap();
    assert!(
        s.robots.iter().all(|r| r.joins == 2 && r.leaves == 1),
        "{:?}",
        s.robots
    );

    let s = summary(&dir.join("realtime")).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, REALTIME_TICKS);
    let missed: Vec<u64> = s.robots.iter().map(|r| r.missed_deadlines).collect();
    eprintln!(
        "realtime: missed deadlines {missed:?}, late ticks {}",
        s.late_ticks
    );
    // 5 s at 20 Hz is 100 ticks; the first second after the link is back may be lost too.
    for &m in &missed {
        assert!(
            (3 * REALTIME_HZ..=REALTIME_TICKS / 2 + 40).contains(&m),
            "missed {missed:?}"
        );
    }
}
