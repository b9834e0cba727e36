//! Network faults through a fault-injecting TCP relay (the kernels here have no netem): the
//! agents reach the server only through a relay that delays every chunk it forwards and, in
//! the middle of the run, stalls both directions for 2 s; or one that drops every connection
//! after so many bytes, so that the agents lose the server mid-run, again and again, and
//! re-connect through it (Zenoh's own `connect/retry`). A lockstep run through either completes
//! and its records are byte for byte those of the same run on a clean link.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use arena_records::RunStatus;
use arena_tests::{endpoint, free_port, python, summary, Launch, Proc};

/// What the relay does to the bytes it forwards.
#[derive(Default)]
pub struct Faults {
    /// Each chunk waits this long before it is forwarded.
    pub delay: Duration,
    /// While set, nothing is forwarded.
    pub stalled: AtomicBool,
    /// Bytes forwarded, both directions.
    pub forwarded: AtomicU64,
    /// A connection is closed (both directions, both sides) once it forwarded this many bytes.
    pub drop_after_bytes: Option<u64>,
    /// Connections accepted.
    pub connections: AtomicU64,
    /// With `Some`, every byte forwarded (both directions, chunk by chunk, as they came): what
    /// an eavesdropper on the link sees.
    pub captured: Option<Mutex<Vec<u8>>>,
}

impl Faults {
    fn new(delay: Duration, drop_after_bytes: Option<u64>) -> Arc<Faults> {
        Arc::new(Faults {
            delay,
            drop_after_bytes,
            ..Faults::default()
        })
    }
}

/// Copies `from` to `to` chunk by chunk, each after `faults.delay`, holding while stalled, until
/// either side closes or the connection (`carried`: both directions) reaches
/// `faults.drop_after_bytes`.
fn pump(mut from: TcpStream, mut to: TcpStream, faults: Arc<Faults>, carried: Arc<AtomicU64>) {
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        std::thread::sleep(faults.delay);
        // Bounded: a stall is set for 2 s by the test.
        for _ in 0..1000 {
            if !faults.stalled.load(Ordering::Relaxed) {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        if let Some(captured) = &faults.captured {
            captured.lock().unwrap().extend_from_slice(&buf[..n]);
        }
        if to.write_all(&buf[..n]).is_err() {
            break;
        }
        faults.forwarded.fetch_add(n as u64, Ordering::Relaxed);
        let total = carried.fetch_add(n as u64, Ordering::Relaxed) + n as u64;
        if faults.drop_after_bytes.is_some_and(|limit| total >= limit) {
            break;
        }
    }
    let _ = to.shutdown(Shutdown::Both);
    let _ = from.shutdown(Shutdown::Both);
}

/// A relay on `127.0.0.1:<port>` to `127.0.0.1:<upstream>`: every accepted connection gets a
/// connection to the upstream and two pumps. Runs until the process ends (the test's threads).
pub fn start_relay(port: u16, upstream: u16, faults: Arc<Faults>) {
    let listener = TcpListener::bind(("127.0.0.1", port)).expect("the relay's port");
    std::thread::spawn(move || {
        for client in listener.incoming() {
            let Ok(client) = client else { continue };
            let Ok(server) = TcpStream::connect(("127.0.0.1", upstream)) else {
                continue;
            };
            faults.connections.fetch_add(1, Ordering::Relaxed);
            let _ = client.set_nodelay(true);
            let _ = server.set_nodelay(true);
            let (c2, s2) = (client.try_clone().unwrap(), server.try_clone().unwrap());
            let (f1, f2) = (faults.clone(), faults.clone());
            let carried = Arc::new(AtomicU64::new(0));
            let c1 = carried.clone();
            std::thread::spawn(move || pump(client, server, f1, c1));
            std::thread::spawn(move || pump(s2, c2, f2, carried));
        }
    });
}

/// `arena serve` on `server_port` (`ticks` ticks, seed 21, records in `dir/name`) and two
/// random-policy agents connecting to `agent_port` (the server's own port, or a relay in front
/// of it): both Rust, or with `python` robot 1 is the Python agent ([`Launch::python_agent`]).
/// Returns them, started.
fn arena(
    dir: &Path,
    name: &str,
    (server_port, agent_port): (u16, u16),
    ticks: u64,
    python: bool,
) -> Vec<Proc> {
    let out = dir.join(name);
    let server = Launch::serve()
        .listen(&endpoint(server_port))
        .ticks(ticks)
        .seed(21)
        .out(&out)
        .no_mcap()
        .start(&out.with_extension("server.log"));
    let mut procs = vec![server.unwrap()];
    for robot in 0..2 {
        let (agent, kind) = if python && robot == 1 {
            (Launch::python_agent(robot).unwrap(), "python agent")
        } else {
            (Launch::agent(robot), "agent")
        };
        let agent = agent
            .policy("random")
            .seed(70 + robot as u64)
            .connect(&endpoint(agent_port))
            .wait_server_secs(30)
            .name(format!("{kind} {robot} ({name})"))
            .start(&dir.join(format!("agent_{robot}_{name}.log")));
        procs.push(agent.unwrap());
    }
    procs
}

/// Waits for every process (bounded), each must succeed; then `dir/faulty`'s run completed
/// `ticks` ticks and its records are those of `dir/clean`.
fn expect_same_records(dir: &Path, procs: &mut [Proc], ticks: u64) {
    for k in 0..procs.len() {
        let status = procs[k].wait(Duration::from_secs(180)).unwrap();
        if !status.success() {
            let logs: Vec<String> = procs
                .iter()
                .map(|p| format!("--- {}:\n{}", p.name, p.log_text()))
                .collect();
            panic!("{} failed; logs:\n{}", procs[k].name, logs.join("\n"));
        }
    }
    let s = summary(&dir.join("faulty")).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, ticks);
    for file in ["ticks.csv", "telemetry.csv", "segments.csv"] {
        let through = std::fs::read(dir.join("faulty").join(file)).unwrap();
        let clean = std::fs::read(dir.join("clean").join(file)).unwrap();
        assert!(through == clean, "{file} differs through the faulty link");
    }
}

#[test]
fn a_slow_and_stalling_link_leaves_the_records_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = Faults::new(Duration::from_millis(50), None);
    let (server_port, relay_port) = (free_port(), free_port());
    start_relay(relay_port, server_port, faults.clone());
    let clean_port = free_port();
    let mut procs = arena(tmp.path(), "faulty", (server_port, relay_port), 120, false);
    procs.extend(arena(
        tmp.path(),
        "clean",
        (clean_port, clean_port),
        120,
        false,
    ));
    // Once the faulty run is under way, stall the link for 2 s.
    let started = Instant::now();
    while faults.forwarded.load(Ordering::Relaxed) < 20_000 {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no traffic through the relay"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    faults.stalled.store(true, Ordering::Relaxed);
    let before = faults.forwarded.load(Ordering::Relaxed);
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        faults.forwarded.load(Ordering::Relaxed),
        before,
        "the stall held everything"
    );
    faults.stalled.store(false, Ordering::Relaxed);
    expect_same_records(tmp.path(), &mut procs, 120);
}

/// Every connection through the relay is closed after `DROP_AFTER_BYTES`: each agent's session
/// breaks several times in the run (the server's token goes, the server sees the agent's go),
/// Zenoh re-connects it through the relay, the agent waits for the server's token to come back
/// and goes on. Rust agents, then a Rust and a Python agent.
#[test]
fn dropped_connections_are_reconnected_and_leave_the_records_unchanged() {
    const TICKS: u64 = 300;
    const DROP_AFTER_BYTES: u64 = 200_000;
    let mut variants = vec![false];
    match python() {
        Ok(_) => variants.push(true),
        Err(_) => {
            eprintln!("SKIPPED (the Python agent's half): no .venv, see scripts/setup-python.sh")
        }
    }
    for python in variants {
        let tmp = tempfile::tempdir().unwrap();
        let faults = Faults::new(Duration::ZERO, Some(DROP_AFTER_BYTES));
        let (server_port, relay_port, clean_port) = (free_port(), free_port(), free_port());
        start_relay(relay_port, server_port, faults.clone());
        let mut procs = arena(
            tmp.path(),
            "faulty",
            (server_port, relay_port),
            TICKS,
            python,
        );
        procs.extend(arena(
            tmp.path(),
            "clean",
            (clean_port, clean_port),
            TICKS,
            python,
        ));
        expect_same_records(tmp.path(), &mut procs, TICKS);
        let connections = faults.connections.load(Ordering::Relaxed);
        let losses = procs
            .iter()
            .filter(|p| p.log_text().contains("lost the server"))
            .count();
        eprintln!(
            "{}: {connections} connections, {} bytes through the relay",
            if python { "mixed" } else { "rust" },
            faults.forwarded.load(Ordering::Relaxed)
        );
        assert!(
            connections >= 6,
            "the relay dropped too little: {connections} connections"
        );
        assert_eq!(
            losses, 2,
            "both agents of the faulty run lost the server and stayed"
        );
    }
}
