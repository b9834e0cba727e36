//! Fault injection: garbage on command keys, an agent killed and restarted, missing agents.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys::{self, ControlOp, DEFAULT_PREFIX};
use arena_protocol::msg::{Header, Time, Twist, TwistStamped};
use arena_records::RunStatus;
use arena_tests::{endpoint, free_port, summary, test_session, tick_rows, wait_until, Launch};
use zenoh::Wait;

use crate::support::{control, plain_run, plain_server};

const INJECTED_PER_KIND: u64 = 50;

fn twist(stamp: Time, linear_mps: f64, angular_radps: f64) -> Vec<u8> {
    TwistStamped {
        header: Header {
            stamp,
            frame_id: "intruder".into(),
        },
        twist: Twist::planar(linear_mps, angular_radps),
    }
    .encode()
}

#[test]
fn garbage_nan_and_wrong_stamps_are_counted_and_change_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let (ticks, seed) = (3000, 21);
    plain_run(&tmp.path().join("reference"), ticks, seed).unwrap();

    let dir = tmp.path().join("injected");
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let out = dir.join("run");
    let mut server = plain_server(&out, port, ticks, seed).unwrap();
    let session = test_session(port).unwrap();
    arena_transport::wait_for_token(
        &session,
        &keys::server_token(DEFAULT_PREFIX),
        Duration::from_secs(30),
    )
    .unwrap();
    // Pause before any agent is attached (tick 0), so every injected message is seen while the
    // server is alive and the counts are exact.
    assert_eq!(control(&session, ControlOp::Pause).unwrap()["paused"], true);
    let info = control(&session, ControlOp::Info).unwrap();
    assert_eq!(info["protocol_version"], arena_protocol::PROTOCOL_VERSION);
    assert_eq!(info["tick"], 0);
    let mut agents = [
        Launch::random_agent(0, seed + 1, &endpoint(port))
            .name("agent 0 (a)")
            .start(&dir.join("agent_0_a.log"))
            .unwrap(),
        Launch::random_agent(1, seed + 2, &endpoint(port))
            .name("agent 1 (a)")
            .start(&dir.join("agent_1_a.log"))
            .unwrap(),
    ];
    let publishers: Vec<_> = (0..2)
        .map(|k| {
            arena_transport::declare_publisher(&session, keys::cmd_vel(DEFAULT_PREFIX, k)).unwrap()
        })
        .collect();
    let stray =
        arena_transport::declare_publisher(&session, keys::cmd_vel(DEFAULT_PREFIX, 9)).unwrap();
    let tick0 = Time { sec: 0, nanosec: 0 };
    for i in 0..INJECTED_PER_KIND {
        for p in &publishers {
            p.put(vec![0xde, 0xad, 0xbe, 0xef, i as u8]).wait().unwrap();
            p.put(twist(tick0, f64::NAN, 0.0)).wait().unwrap();
            p.put(twist(
                Time {
                    sec: 1_000_000 + i as i32,
                    nanosec: 0,
                },
                0.1,
                0.0,
            ))
            .wait()
            .unwrap();
            p.put(twist(tick0, 25.0, 0.0)).wait().unwrap();
        }
        stray.put(twist(tick0, 0.1, 0.0)).wait().unwrap();
    }
    // Queries travel after the puts on the same link, so the server has handled them all.
    control(&session, ControlOp::Info).unwrap();
    assert_eq!(
        control(&session, ControlOp::Resume).unwrap()["paused"],
        false
    );
    let status = server.wait(Duration::from_secs(120)).unwrap();
    assert!(status.success(), "server failed:\n{}", server.log_text());
    for agent in &mut agents {
        assert!(agent.wait(Duration::from_secs(20)).unwrap().success());
    }
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    for k in 0..2 {
        let r = &s.robots[k];
        assert_eq!(r.rejected_undecodable, INJECTED_PER_KIND, "{s:?}");
        assert_eq!(r.rejected_non_finite, INJECTED_PER_KIND, "{s:?}");
        assert_eq!(r.rejected_wrong_stamp, INJECTED_PER_KIND, "{s:?}");
        assert_eq!(r.rejected_out_of_range, INJECTED_PER_KIND, "{s:?}");
    }
    assert_eq!(s.rejected_unknown_robot, INJECTED_PER_KIND);
    assert_eq!(s.rejected_total, 8 * INJECTED_PER_KIND);
    let reference = std::fs::read(tmp.path().join("reference/run/ticks.csv")).unwrap();
    let injected = std::fs::read(out.join("ticks.csv")).unwrap();
    assert!(reference == injected, "injected garbage changed the run");
}

#[test]
fn killed_agent_is_waited_for_and_no_tick_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let port = free_port();
    let out = dir.join("run");
    let ticks = 3000;
    let mut server = Launch::serve()
        .listen(&endpoint(port))
        .ticks(ticks)
        .seed(5)
        .out(&out)
        .set("run.status_period_secs=0.05")
        .start(&out.with_extension("server.log"))
        .unwrap();
    let session = test_session(port).unwrap();
    let last_status: Arc<Mutex<serde_json::Value>> = Arc::default();
    let sink = last_status.clone();
    let _sub = session
        .declare_subscriber(keys::status(DEFAULT_PREFIX))
        .callback(move |sample| {
            if let Ok(v) = serde_json::from_slice(&sample.payload().to_bytes()) {
                *sink.lock().unwrap() = v;
            }
        })
        .wait()
        .unwrap();
    let tick_of = |v: &serde_json::Value| v["tick"].as_u64().unwrap_or(0);
    let mut agent0 = Launch::random_agent(0, 1, &endpoint(port))
        .name("agent 0 (a)")
        .start(&dir.join("agent_0_a.log"))
        .unwrap();
    let mut agent1 = Launch::random_agent(1, 2, &endpoint(port))
        .name("agent 1 (first)")
        .start(&dir.join("agent_1_first.log"))
        .unwrap();
    // Let the run get going, then freeze it to kill robot 1's agent at a known point.
    wait_until(Duration::from_secs(30), "tick 300", || {
        let tick = control(&session, ControlOp::Info)
            .map(|i| tick_of(&i))
            .unwrap_or(0);
        tick >= 300
    })
    .unwrap();
    control(&session, ControlOp::Pause).unwrap();
    agent1.kill();
    control(&session, ControlOp::Resume).unwrap();
    // The server must now wait for robot 1, and say so.
    wait_until(
        Duration::from_secs(10),
        "a status waiting for robot 1",
        || {
            let v = last_status.lock().unwrap().clone();
            v["waiting_for"]
                .as_array()
                .is_some_and(|w| w.iter().any(|r| r == 1))
                && !v["attached"]
                    .as_array()
                    .is_some_and(|a| a.iter().any(|r| r == 1))
        },
    )
    .unwrap();
    let frozen = tick_of(&control(&session, ControlOp::Info).unwrap());
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        tick_of(&control(&session, ControlOp::Info).unwrap()),
        frozen,
        "ran on without robot 1"
    );
    assert!(frozen < ticks);
    let mut agent1b = Launch::random_agent(1, 2, &endpoint(port))
        .name("agent 1 (second)")
        .start(&dir.join("agent_1_second.log"))
        .unwrap();
    let status = server.wait(Duration::from_secs(120)).unwrap();
    assert!(status.success(), "server failed:\n{}", server.log_text());
    assert!(agent0.wait(Duration::from_secs(20)).unwrap().success());
    assert!(agent1b.wait(Duration::from_secs(20)).unwrap().success());
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.robots[1].joins, 2, "{s:?}");
    assert_eq!(s.robots[1].leaves, 1, "{s:?}");
    let rows = tick_rows(&out).unwrap();
    let expected: Vec<(u64, usize)> = (0..ticks).flat_map(|t| [(t, 0), (t, 1)]).collect();
    assert_eq!(rows, expected, "a tick is missing or repeated");
}

#[test]
fn missing_agent_fails_the_run_with_a_clear_error_and_keeps_records() {
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let out = tmp.path().join("run");
    let mut server = Launch::serve()
        .listen(&endpoint(port))
        .ticks(1000)
        .seed(3)
        .out(&out)
        .args(["--agent-timeout-secs", "1.5"])
        .start(&out.with_extension("server.log"))
        .unwrap();
    let mut agent0 = Launch::random_agent(0, 1, &endpoint(port))
        .name("agent 0 (a)")
        .start(&tmp.path().join("agent_0_a.log"))
        .unwrap();
    let status = server.wait(Duration::from_secs(60)).unwrap();
    assert!(!status.success(), "the run cannot complete without robot 1");
    let log = server.log_text();
    assert!(
        log.contains("robot(s) [1]"),
        "the error must name the robot:\n{log}"
    );
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Failed);
    assert!(s.error.as_deref().unwrap().contains("[1]"));
    assert!(
        agent0.wait(Duration::from_secs(20)).unwrap().success(),
        "{}",
        agent0.log_text()
    );
}

#[test]
fn agent_without_server_gives_up_after_its_bounded_wait() {
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let mut agent = Launch::agent(0)
        .connect(&endpoint(port))
        .wait_server_secs(1)
        .name("agent")
        .start(&tmp.path().join("a.log"))
        .unwrap();
    let status = agent.wait(Duration::from_secs(30)).unwrap();
    assert!(!status.success());
    assert!(
        agent.log_text().contains("waiting for"),
        "{}",
        agent.log_text()
    );
}

#[test]
fn stop_query_ends_the_run_cleanly_and_a_killed_server_leaves_readable_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // Two servers, each with its own agents: one is asked to stop, the other is SIGKILLed.
    let (port_stop, port_kill) = (free_port(), free_port());
    let (out_stop, out_kill) = (dir.join("stopped"), dir.join("killed"));
    let mut stopped = Launch::serve()
        .listen(&endpoint(port_stop))
        .ticks(1_000_000)
        .seed(8)
        .out(&out_stop)
        .start(&out_stop.with_extension("server.log"))
        .unwrap();
    let mut killed = Launch::serve()
        .listen(&endpoint(port_kill))
        .ticks(1_000_000)
        .seed(9)
        .out(&out_kill)
        .set("run.flush_every_ticks=100")
        .start(&out_kill.with_extension("server.log"))
        .unwrap();
    // A killed server's token goes without a final status, as a lost link's does: its agents
    // wait 3 s (`--wait-server-secs`) for it to come back before they leave.
    let killed_agent = |robot: usize, seed| {
        Launch::agent(robot)
            .policy("random")
            .seed(seed)
            .connect(&endpoint(port_kill))
            .wait_server_secs(3)
            .name(format!("agent {robot} (k{robot})"))
            .start(&dir.join(format!("agent_{robot}_k{robot}.log")))
            .unwrap()
    };
    let mut agents = [
        Launch::random_agent(0, 1, &endpoint(port_stop))
            .name("agent 0 (s0)")
            .start(&dir.join("agent_0_s0.log"))
            .unwrap(),
        Launch::random_agent(1, 2, &endpoint(port_stop))
            .name("agent 1 (s1)")
            .start(&dir.join("agent_1_s1.log"))
            .unwrap(),
        killed_agent(0, 1),
        killed_agent(1, 2),
    ];
    let session = test_session(port_stop).unwrap();
    wait_until(Duration::from_secs(30), "both runs past tick 500", || {
        let done = |d: &std::path::Path| summary(d).map(|s| s.ticks_completed).unwrap_or(0);
        done(&out_stop) >= 500 && done(&out_kill) >= 500
    })
    .unwrap();
    assert_eq!(
        control(&session, ControlOp::Stop).unwrap()["stopping"],
        true
    );
    killed.kill();
    assert!(
        stopped.wait(Duration::from_secs(30)).unwrap().success(),
        "{}",
        stopped.log_text()
    );
    let s = summary(&out_stop).unwrap();
    assert_eq!(s.status, RunStatus::Stopped);
    let ticks = s.ticks_completed;
    assert_eq!(
        tick_rows(&out_stop).unwrap().len() as u64,
        2 * ticks,
        "every completed tick recorded"
    );
    // The killed server's records end on whole rows and its summary says it was still running.
    let k = summary(&out_kill).unwrap();
    assert_eq!(k.status, RunStatus::Running);
    let text = std::fs::read_to_string(out_kill.join("ticks.csv")).unwrap();
    assert!(text.ends_with('\n'));
    let rows = tick_rows(&out_kill).unwrap();
    assert!(
        rows.len() >= 2 * 500 - 200,
        "records up to the last flush: {} rows",
        rows.len()
    );
    assert_eq!(rows.len() % 200, 0, "whole flushes of 100 ticks × 2 robots");
    for (k, agent) in agents.iter_mut().enumerate() {
        // Agents leave when their server says the run is over, or, when it died, once they
        // waited `--wait-server-secs` for it to come back.
        assert!(
            agent.wait(Duration::from_secs(30)).unwrap().success(),
            "{}",
            agent.log_text()
        );
        let why = if k < 2 {
            "the run is over"
        } else {
            "the server is gone"
        };
        assert!(agent.log_text().contains(why), "{}", agent.log_text());
    }
}

/// Real time as only a real run shows it; the timing rules themselves (deadlines, late ticks,
/// no catch-up) are unit-tested on a manual clock (`net::clock`). A real-time server ticks from
/// the moment it is up, attached agents or not, so agent 0 starts first and the server only once
/// the agent's session is open; robot 1 has no agent at all. Every bound holds on a loaded
/// machine: the server can never run ahead of the wall clock, but may fall behind it.
#[test]
fn realtime_mode_ticks_on_the_wall_clock() {
    const TICKS: u64 = 50;
    const RATE_HZ: u64 = 10;
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let out = tmp.path().join("run");
    let mut agent = Launch::random_agent(0, 1, &endpoint(port))
        .name("agent 0 (a)")
        .start(&tmp.path().join("agent_0_a.log"))
        .unwrap();
    wait_until(Duration::from_secs(30), "agent 0's session", || {
        agent.log_text().contains("waiting for the server")
    })
    .unwrap();
    let mut server = Launch::serve()
        .listen(&endpoint(port))
        .ticks(TICKS)
        .seed(2)
        .out(&out)
        .realtime(RATE_HZ)
        .start(&out.with_extension("server.log"))
        .unwrap();
    // A real-time server answers control queries from its outbox's thread, in turn with its
    // publications (server/src/net/outbox.rs): they are answered, and while the run goes on.
    let session = test_session(port).unwrap();
    let mut ticks_answered = Vec::new();
    wait_until(
        Duration::from_secs(30),
        "two answers to control/info",
        || {
            if let Ok(info) = control(&session, ControlOp::Info) {
                assert_eq!(info["clock"], "realtime");
                ticks_answered.push(info["tick"].as_u64().unwrap());
            }
            ticks_answered.len() >= 2 && ticks_answered[0] < *ticks_answered.last().unwrap()
        },
    )
    .unwrap();
    server.expect_success(Duration::from_secs(90));
    agent.expect_success(Duration::from_secs(30));
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.clock, "realtime");
    assert_eq!(s.ticks_completed, TICKS);
    // Tick n is decided no earlier than n + 1 periods after the run started.
    let nominal_secs = TICKS as f64 / RATE_HZ as f64;
    let wall_secs = s.wall_secs;
    assert!(
        wall_secs >= nominal_secs - 1e-3,
        "ticks ran faster than the wall clock: {wall_secs} s for {nominal_secs} s of ticks"
    );
    assert!(
        wall_secs < nominal_secs + 60.0,
        "ticks stopped following the wall clock: {wall_secs} s for {nominal_secs} s of ticks"
    );
    let missed = |k: usize| s.robots[k].missed_deadlines;
    assert_eq!(
        missed(1),
        TICKS,
        "robot 1 has no agent: each of its ticks is a missed deadline, and the run goes on"
    );
    assert!(
        missed(0) < TICKS,
        "agent 0 attached and answered some of its 100 ms deadlines:\n{}",
        agent.log_text()
    );
    let late_ticks = s.late_ticks;
    assert!(
        late_ticks < TICKS,
        "the first tick cannot be late: {late_ticks}"
    );
}

/// A server that cannot keep up: at 1 MHz no tick's work (a physics step, the publications, a
/// record row) fits in its 1 µs period, so every tick after the first begins past its deadline.
/// Each is counted as late, the schedule slips (no tick is skipped) and the run completes.
#[test]
fn realtime_overruns_are_counted_as_late_ticks_and_the_run_goes_on() {
    const TICKS: u64 = 200;
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let out = tmp.path().join("run");
    let mut server = Launch::serve()
        .listen(&endpoint(port))
        .ticks(TICKS)
        .seed(3)
        .out(&out)
        .realtime(1_000_000)
        .start(&out.with_extension("server.log"))
        .unwrap();
    server.expect_success(Duration::from_secs(60));
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, TICKS);
    assert_eq!(s.late_ticks, TICKS - 1, "every tick but the first");
    for k in 0..2 {
        assert_eq!(s.robots[k].missed_deadlines, TICKS, "no agents: robot {k}");
    }
    assert_eq!(
        tick_rows(&out).unwrap().len() as u64,
        2 * TICKS,
        "every tick recorded"
    );
}
