//! Lockstep runs: completion, records, reproducibility.

use std::path::Path;
use std::time::Duration;

use arena_records::RunStatus;
use arena_tests::{endpoint, summary, tick_rows, Launch, Proc};

/// `arena run` of `ticks` ticks with `seed` and random agents, records in `out`, started (its
/// log beside `out`).
fn arena_run(out: &Path, ticks: u64, seed: u64) -> Proc {
    Launch::run()
        .ticks(ticks)
        .seed(seed)
        .policy("random")
        .quiet()
        .out(out)
        .start(&out.with_extension("log"))
        .unwrap()
}

#[test]
fn arena_run_3000_ticks_is_complete_and_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let dirs = [
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    ];
    // Two runs side by side with the same seed, one with another seed.
    let mut runs: Vec<Proc> = vec![arena_run(&dirs[0], 3000, 11), arena_run(&dirs[1], 3000, 11)];
    runs.push(arena_run(&dirs[2], 3000, 12));
    for run in &mut runs {
        let status = run.wait(Duration::from_secs(180)).unwrap();
        assert!(status.success(), "{} failed:\n{}", run.name, run.log_text());
    }
    let s = summary(&dirs[0]).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, 3000);
    assert_eq!(s.rejected_total, 0);
    assert!(s.ticks_per_sec > 0.0);
    let rows = tick_rows(&dirs[0]).unwrap();
    let expected: Vec<(u64, usize)> = (0..3000).flat_map(|t| [(t, 0), (t, 1)]).collect();
    assert_eq!(rows, expected, "every tick of every robot, in order");
    let metrics = s.metrics.as_ref().unwrap();
    assert_eq!(metrics.segments.len(), 1, "3000 ticks: one partial segment");
    assert_eq!(metrics.segments[0].end_tick, 3000);
    assert_eq!(
        metrics.window.collisions, None,
        "the run ends before tick 40 000"
    );
    assert_eq!(
        metrics.segments[0].collisions, s.events.reflex_triggers_robot,
        "segment collisions are the robot-caused reflex triggers"
    );
    for file in [
        "config.toml",
        "segments.csv",
        "telemetry.csv",
        "agent_0.log",
        "agent_1.log",
    ] {
        assert!(dirs[0].join(file).is_file(), "{file} missing");
    }
    let a = std::fs::read(dirs[0].join("ticks.csv")).unwrap();
    let b = std::fs::read(dirs[1].join("ticks.csv")).unwrap();
    let c = std::fs::read(dirs[2].join("ticks.csv")).unwrap();
    assert!(a == b, "same seed must give byte-identical ticks.csv");
    assert!(a != c, "another seed must give another run");
    // The robots moved, and the reflex fired at some point in 3000 s of driving.
    let triggers = s.events.reflex_triggers_robot + s.events.reflex_triggers_wall;
    assert!(triggers > 0, "no reflex trigger in 3000 ticks: {s:?}");
}

#[test]
fn arena_runs_started_at_once_each_listen_on_a_port_the_kernel_gave() {
    // `arena run` without --listen binds tcp/127.0.0.1:0 and tells its agents the port it got:
    // no port is chosen before it is bound, so runs started together cannot take each other's
    // (as a free port picked, released and bound later could be).
    let tmp = tempfile::tempdir().unwrap();
    let dirs: Vec<_> = (0..4).map(|i| tmp.path().join(format!("run{i}"))).collect();
    let mut runs: Vec<Proc> = dirs
        .iter()
        .enumerate()
        .map(|(i, dir)| arena_run(dir, 300, 30 + i as u64))
        .collect();
    let mut ports = std::collections::BTreeSet::new();
    for (run, dir) in runs.iter_mut().zip(&dirs) {
        let status = run.wait(Duration::from_secs(180)).unwrap();
        assert!(status.success(), "{} failed:\n{}", run.name, run.log_text());
        assert_eq!(summary(dir).unwrap().status, RunStatus::Completed);
        let endpoints = arena_tests::listening_endpoints(&run.log_text())
            .unwrap_or_else(|| panic!("no `listening on` line:\n{}", run.log_text()));
        assert_eq!(endpoints.len(), 1, "{endpoints:?}");
        let port: u16 = endpoints[0]
            .strip_prefix("tcp/127.0.0.1:")
            .unwrap_or_else(|| panic!("not loopback: {endpoints:?}"))
            .parse()
            .unwrap();
        assert_ne!(port, 0);
        ports.insert(port);
    }
    assert_eq!(ports.len(), 4, "each run its own port: {ports:?}");
}

#[test]
fn arena_run_on_a_taken_port_fails_before_starting_agents() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mut run = Launch::run()
        .ticks(10)
        .quiet()
        .listen(&endpoint(port))
        .out(&out)
        .start(&tmp.path().join("run.log"))
        .unwrap();
    let status = run.wait(Duration::from_secs(60)).unwrap();
    let log = run.log_text();
    assert!(!status.success(), "ran on a taken port:\n{log}");
    assert!(
        log.contains("cannot open Zenoh session") && log.contains(&format!("127.0.0.1:{port}")),
        "the error does not name the endpoint:\n{log}"
    );
    assert!(
        !out.join("agent_0.log").exists(),
        "agents were started for a server that could not listen"
    );
    // Refused before side effects: no run directory, no records of a run that never ran.
    assert!(!out.exists(), "a run directory was left: {}", out.display());
    drop(taken);
}

#[test]
fn flags_that_cannot_work_are_refused_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    for (command, launch) in [("run", Launch::run().quiet()), ("serve", Launch::serve())] {
        let out = tmp.path().join(command);
        let output = launch
            .ticks(10)
            .listen("tcp/0.0.0.0:7700")
            .out(&out)
            .output(Duration::from_secs(60))
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            !output.status.success(),
            "arena {command} listened on all interfaces"
        );
        assert!(
            stderr.contains("all interfaces"),
            "arena {command}: {stderr}"
        );
        assert!(!out.exists(), "arena {command} left {}", out.display());
    }
}

#[test]
fn print_config_shows_every_section_and_overrides() {
    let out = Launch::serve()
        .arg("--print-config")
        .seed(5)
        .set("sim.physics_hz=60")
        .output(Duration::from_secs(30))
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("[run]") && text.contains("[sim]"), "{text}");
    assert!(text.contains("seed = 5"), "{text}");
    assert!(text.contains("physics_hz = 60"), "{text}");
    let bad = Launch::serve()
        .arg("--print-config")
        .set("sim.no_such_key=1")
        .output(Duration::from_secs(30))
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no_such_key"));
}

/// `arena run --agents-per-process 2` (two `arena-agent --robots` processes, each robot on a
/// thread of its own) gives the records of one process per robot, byte for byte: DQN agents
/// that learn, so every decision of every robot is in them. A Python agent cannot join such a
/// process: refused before the run.
#[test]
fn robots_sharing_an_agent_process_decide_as_in_processes_of_their_own() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, per_process: &str| {
        let out = tmp.path().join(name);
        Launch::run()
            .robots(4)
            .ticks(400)
            .seed(9)
            .policy("dqn")
            // Training from tick 50: 350 train steps per robot are in the records.
            .arg("--agent-arg=--warmup-steps=50")
            .args(["--agents-per-process", per_process])
            .quiet()
            .out(&out)
            .start(&out.with_extension("log"))
            .unwrap()
            .expect_success(Duration::from_secs(240));
        out
    };
    let (separate, shared) = (run("separate", "1"), run("shared", "2"));
    for log in ["agents_0-1.log", "agents_2-3.log"] {
        assert!(shared.join(log).is_file(), "{log} missing");
    }
    assert!(!shared.join("agent_0.log").exists());
    let mut files = vec![
        "ticks.csv".to_string(),
        "telemetry.csv".into(),
        "run.mcap".into(),
    ];
    files.extend((0..4).map(|k| format!("robot_{k}/history.csv")));
    for file in &files {
        let (a, b) = (
            std::fs::read(separate.join(file)).unwrap(),
            std::fs::read(shared.join(file)).unwrap(),
        );
        assert!(
            a == b,
            "{file} differs between separate and shared agent processes"
        );
    }
    for k in 0..4 {
        let record: serde_json::Value = serde_json::from_slice(
            &std::fs::read(shared.join(format!("robot_{k}/agent.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(record["robot"], k, "robot_{k}/agent.json");
    }
    let refused = Launch::run()
        .robots(2)
        .ticks(10)
        .args(["--agents", "mixed", "--agents-per-process", "2"])
        .quiet()
        .out(&tmp.path().join("mixed"))
        .output(Duration::from_secs(60))
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        stderr.contains("--agents-per-process needs Rust agents"),
        "{stderr}"
    );
}
