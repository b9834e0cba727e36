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
//! * **real time, 20 Hz, the default lease and a 1 s lease**: the server ticks on while the
//!   link is down — its loop hands publications to a conflating outbox whose thread alone waits
//!   for the link (`server/src/net/outbox.rs`): sessions use Zenoh's low-latency transport, whose
//!   `put` writes to the TCP socket itself, and before the outbox the loop blocked with the
//!   socket once its buffer was full (17 s for a 12 s run). Every tick without a fresh command
//!   keeps the robot's previous one (`ticks.csv`'s `cmd_*` columns repeat it) and is counted in
//!   `summary.json` (`robots[k].missed_deadlines`); the run completes on time. Measured on an
//!   idle machine: both 12.0 s, 0 late ticks; the default lease 132–133 missed deadlines per
//!   robot (TCP's retransmission back-off resumes the session about 1.2 s after the link) and
//!   511 superseded publications; the 1 s lease 101–102 missed and none superseded (the lease
//!   ends the session before the socket fills; a put with no subscriber left sends nothing).
//!
//! The real-time arenas start first and the lockstep ones once those are under way: an idle
//! machine serves a lockstep run's 2000 ticks in about a second.
//!
//! Both lockstep runs' `ticks.csv`, `telemetry.csv` and `segments.csv` are byte for byte the
//! reference's.

use std::path::Path;
use std::time::{Duration, Instant};

use arena_records::RunStatus;
use arena_tests::{summary, Launch, Proc};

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

/// What one arena of the test runs.
struct Plan<'a> {
    /// Its name, the directory of its records.
    name: &'static str,
    /// The server's port (on the veth address, or on loopback for agents in the server's host).
    port: u16,
    /// The namespace its agents run in.
    agent_ns: &'a str,
    /// Ticks of the run.
    ticks: u64,
    /// More `arena serve` flags.
    extra: &'a [&'a str],
    /// Zenoh settings (`--cfg`) of every process of the arena.
    cfg: &'a [&'a str],
}

/// Starts `plan`'s arena: `arena serve` (seed 4, records in `dir/<name>`) in the server's
/// namespace, and two random-policy agents in `plan.agent_ns` connecting to it; agents in the
/// server's own namespace use its loopback, the others the veth.
fn start_arena(hosts: &TwoHosts, dir: &Path, plan: &Plan) -> Arena {
    let (name, agent_ns) = (plan.name, plan.agent_ns);
    let host = if agent_ns == hosts.server_ns {
        "127.0.0.1"
    } else {
        SERVER_ADDR
    };
    let endpoint = format!("tcp/{host}:{}", plan.port);
    let out = dir.join(name);
    let server = Launch::serve()
        .listen(&endpoint)
        .ticks(plan.ticks)
        .seed(4)
        .no_mcap()
        .set("run.flush_every_ticks=20")
        .out(&out)
        .args(plan.extra)
        .cfg(plan.cfg)
        .netns(&hosts.server_ns)
        .name(format!("server ({name})"))
        .start(&dir.join(format!("{name}-server.log")));
    let mut procs = vec![server.unwrap()];
    for robot in 0..2 {
        let agent = Launch::random_agent(robot, 40 + robot as u64, &endpoint)
            .cfg(plan.cfg)
            .netns(agent_ns)
            .name(format!("agent {robot} ({name})"))
            .start(&dir.join(format!("{name}-agent-{robot}.log")));
        procs.push(agent.unwrap());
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

    /// Whether the server logged both agents' attaching.
    fn agents_attached(&self) -> bool {
        let log = self.procs[0].log_text();
        (0..2).all(|robot| log.contains(&format!("agent of robot {robot} attached")))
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
    let started = Instant::now();
    let rate = format!("run.rate_hz={REALTIME_HZ}");
    let realtime_flags = ["--realtime", "--set", rate.as_str()];
    let lease_1_s = ["transport/link/tx/lease:1000"];
    let (server_ns, agent_ns) = (hosts.server_ns.clone(), hosts.agent_ns.clone());
    let plan = |name, port, agent_ns, ticks, extra, cfg| Plan {
        name,
        port,
        agent_ns,
        ticks,
        extra,
        cfg,
    };
    let plans = [
        // The reference runs on the server host's loopback: the outage cannot touch it.
        plan("reference", 7450, &server_ns, LOCKSTEP_TICKS, &[], &[]),
        plan("long-lease", 7447, &agent_ns, LOCKSTEP_TICKS, &[], &[]),
        plan(
            "short-lease",
            7448,
            &agent_ns,
            LOCKSTEP_TICKS,
            &[],
            &lease_1_s,
        ),
        plan(
            "realtime",
            7449,
            &agent_ns,
            REALTIME_TICKS,
            &realtime_flags,
            &[],
        ),
        plan(
            "realtime-short-lease",
            7451,
            &agent_ns,
            REALTIME_TICKS,
            &realtime_flags,
            &lease_1_s,
        ),
    ];
    let (lockstep, realtime) = (1..3, 3..5);
    let ticks =
        |arenas: &[Arena]| -> Vec<u64> { arenas.iter().map(|a| a.ticks_recorded(dir)).collect() };
    // The real-time runs first: they take 12 s whatever the machine, while an idle machine
    // serves the lockstep ones' 2000 ticks in about a second, so these start only once the
    // real-time ones are under way, their agents attached.
    let mut arenas: Vec<Arena> = plans[realtime.clone()]
        .iter()
        .map(|p| start_arena(&hosts, dir, p))
        .collect();
    // Bounded: 60 s for the real-time runs across the link to get going.
    let deadline = Instant::now() + Duration::from_secs(60);
    while !arenas
        .iter()
        .all(|a| a.ticks_recorded(dir) >= REALTIME_HZ && a.agents_attached())
    {
        assert!(
            Instant::now() < deadline,
            "the real-time runs did not get going: {:?} ticks",
            ticks(&arenas)
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut first: Vec<Arena> = plans[..realtime.start]
        .iter()
        .map(|p| start_arena(&hosts, dir, p))
        .collect();
    first.append(&mut arenas);
    let mut arenas = first;
    // Bounded: 60 s for the lockstep runs across the link to get going.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let now = ticks(&arenas);
        if now[lockstep.clone()].iter().all(|&t| t >= OUTAGE_AT_TICK) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the lockstep runs did not get going: {now:?} ticks"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    hosts.set_link(false).unwrap();
    let down_at = Instant::now();
    let at_start = ticks(&arenas);
    // The lockstep runs stop where they are (in-flight answers get 1 s to land or not)...
    std::thread::sleep(Duration::from_secs(1));
    let frozen = ticks(&arenas);
    std::thread::sleep(OUTAGE - down_at.elapsed());
    let at_end = ticks(&arenas);
    hosts.set_link(true).unwrap();
    let up_at = Instant::now();
    eprintln!(
        "ticks recorded: outage starts {at_start:?}, 1 s into it {frozen:?}, ends {at_end:?}"
    );
    assert_eq!(
        at_end[lockstep.clone()],
        frozen[lockstep.clone()],
        "a lockstep run went on without its agents"
    );
    assert!(
        frozen[lockstep.clone()].iter().all(|&t| t < LOCKSTEP_TICKS),
        "a lockstep run completed before the outage"
    );

    for arena in &mut arenas {
        arena.expect_success();
    }
    eprintln!(
        "all done {:.1} s after the link came back, {:.1} s in all",
        up_at.elapsed().as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    for arena in &arenas {
        let s = summary(&dir.join(arena.name)).unwrap();
        eprintln!(
            "{}: {:?}, {} ticks in {:.1} s, missed deadlines {:?}, late ticks {}, superseded \
             publications {:?}, joins {:?}, leaves {:?}, agents that lost the server: {}",
            arena.name,
            s.status,
            s.ticks_completed,
            s.wall_secs,
            s.robots
                .iter()
                .map(|r| r.missed_deadlines)
                .collect::<Vec<_>>(),
            s.late_ticks,
            s.superseded_publications,
            s.robots.iter().map(|r| r.joins).collect::<Vec<_>>(),
            s.robots.iter().map(|r| r.leaves).collect::<Vec<_>>(),
            arena.agents_that_lost_the_server()
        );
        assert_eq!(s.status, RunStatus::Completed, "{}", arena.name);
    }
    for arena in &arenas[lockstep.clone()] {
        let s = summary(&dir.join(arena.name)).unwrap();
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
    }
    // Within its lease a session outlives the outage; past it, it ends and is made again.
    let lost: Vec<usize> = arenas
        .iter()
        .map(Arena::agents_that_lost_the_server)
        .collect();
    assert_eq!(lost, [0, 0, 2, 0, 2], "agents that lost the server");
    // Real time: the server ticks on while the link is down (its outbox, not its loop, waits for
    // the link: server/src/net/outbox.rs), every tick without a fresh command is a missed
    // deadline, and the run completes on time.
    for (k, arena) in arenas.iter().enumerate().skip(realtime.start) {
        let s = summary(&dir.join(arena.name)).unwrap();
        assert_eq!(s.ticks_completed, REALTIME_TICKS, "{}", arena.name);
        // 4 s of the outage at 20 Hz are 80 ticks; half of them, for a loaded machine and
        // `ticks.csv` flushed every 20 ticks.
        let during = at_end[k] - frozen[k];
        assert!(
            during >= 2 * REALTIME_HZ,
            "{}: {during} ticks in the last 4 s of the outage: the server stalled with the link",
            arena.name
        );
        let on_time_secs = (REALTIME_TICKS / REALTIME_HZ) as f64;
        assert!(
            s.wall_secs < on_time_secs + 2.5,
            "{} took {:.1} s: the outage delayed it",
            arena.name,
            s.wall_secs
        );
        for r in &s.robots {
            // At least the outage's last 4 s; at most all but the 2 s before it and 2 s after.
            assert!(
                (4 * REALTIME_HZ..=REALTIME_TICKS - 4 * REALTIME_HZ).contains(&r.missed_deadlines),
                "{}: {} missed deadlines",
                arena.name,
                r.missed_deadlines
            );
        }
        assert!(
            s.superseded_publications.is_some(),
            "{}: a real-time summary counts superseded publications",
            arena.name
        );
    }
    for arena in &arenas[..realtime.start] {
        let s = summary(&dir.join(arena.name)).unwrap();
        assert_eq!(s.superseded_publications, None, "{}: lockstep", arena.name);
    }
}
