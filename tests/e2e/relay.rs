//! Network faults through a fault-injecting TCP relay (the kernels here have no netem): the
//! agents reach the server only through a relay that delays every chunk it forwards and, in
//! the middle of the run, stalls both directions for 2 s. A lockstep run through it completes
//! and its records are byte for byte those of the same run on a clean link.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use arena_records::RunStatus;
use arena_tests::{free_port, summary, Proc};

use crate::support::{start_agent, start_server};

/// What the relay does to the bytes it forwards.
#[derive(Default)]
pub struct Faults {
    /// Each chunk waits this long before it is forwarded.
    pub delay: Duration,
    /// While set, nothing is forwarded.
    pub stalled: AtomicBool,
    /// Bytes forwarded, both directions.
    pub forwarded: AtomicU64,
    /// With `Some`, every byte forwarded (both directions, chunk by chunk, as they came): what
    /// an eavesdropper on the link sees.
    pub captured: Option<Mutex<Vec<u8>>>,
}

/// Copies `from` to `to` chunk by chunk, each after `faults.delay`, holding while stalled.
fn pump(mut from: TcpStream, mut to: TcpStream, faults: Arc<Faults>) {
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
            let _ = client.set_nodelay(true);
            let _ = server.set_nodelay(true);
            let (c2, s2) = (client.try_clone().unwrap(), server.try_clone().unwrap());
            let (f1, f2) = (faults.clone(), faults.clone());
            std::thread::spawn(move || pump(client, server, f1));
            std::thread::spawn(move || pump(s2, c2, f2));
        }
    });
}

/// `arena serve` on `server_port` (120 ticks, seed 21, records in `dir/name`) and two
/// random-policy agents connecting to `agent_port` (the server's own port, or a relay in front
/// of it). Returns them, started.
fn arena(dir: &Path, name: &str, server_port: u16, agent_port: u16) -> Vec<Proc> {
    let out = dir.join(name);
    let mut procs = vec![start_server(server_port, &out, 120, 21, &["--no-mcap"]).unwrap()];
    for robot in 0..2 {
        procs.push(start_agent(agent_port, robot, 70 + robot as u64, dir, name).unwrap());
    }
    procs
}

#[test]
fn a_slow_and_stalling_link_leaves_the_records_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = Arc::new(Faults {
        delay: Duration::from_millis(50),
        ..Faults::default()
    });
    let (server_port, relay_port) = (free_port(), free_port());
    start_relay(relay_port, server_port, faults.clone());
    let clean_port = free_port();
    let mut faulty = arena(tmp.path(), "faulty", server_port, relay_port);
    let mut clean = arena(tmp.path(), "clean", clean_port, clean_port);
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
    for p in faulty.iter_mut().chain(clean.iter_mut()) {
        let status = p.wait(Duration::from_secs(180)).unwrap();
        assert!(status.success(), "{} failed:\n{}", p.name, p.log_text());
    }
    let s = summary(&tmp.path().join("faulty")).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, 120);
    for file in ["ticks.csv", "telemetry.csv", "segments.csv"] {
        let through = std::fs::read(tmp.path().join("faulty").join(file)).unwrap();
        let clean = std::fs::read(tmp.path().join("clean").join(file)).unwrap();
        assert!(through == clean, "{file} differs through the faulty link");
    }
}
