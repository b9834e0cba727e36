//! Episodes (docs/design.md §4.9): fixed-length episodes reproducible bit for bit, a
//! `control/reset` mid-run with malformed requests refused, and the continuing default writing
//! no `episodes.csv`.

use std::path::Path;
use std::time::Duration;

use anyhow::Result;
use arena_core::{derive_seed, SeedPurpose};
use arena_protocol::keys::ControlOp;
use arena_records::{read_csv, EpisodeEnd, EpisodeRow, RunStatus, TickRow};
use arena_sim::{SimConfig, World};
use arena_tests::{endpoint, summary, wait_until, Launch};

use crate::support::control_with;

/// `arena run` of the tests below: 60 ticks, seed 7, DQN agents, no `run.mcap`, records in
/// `out`.
fn arena_run(out: &Path) -> Launch {
    Launch::run()
        .ticks(60)
        .seed(7)
        .policy("dqn")
        .no_mcap()
        .quiet()
        .out(out)
}

fn episodes(dir: &Path) -> Vec<EpisodeRow> {
    read_csv(&dir.join("episodes.csv"))
        .unwrap()
        .expect("episodes.csv")
}

fn row(episode: u32, seed: u64, first_tick: u64, last_tick: u64, end: EpisodeEnd) -> EpisodeRow {
    EpisodeRow {
        episode,
        seed,
        first_tick,
        last_tick,
        end,
    }
}

/// Asserts that robot poses of `tick` in `ticks.csv` are those a world fresh from `seed` spawns.
fn assert_respawned(dir: &Path, tick: u64, seed: u64) {
    let world = World::new(SimConfig {
        seed,
        ..SimConfig::default()
    })
    .unwrap();
    let rows: Vec<TickRow> = read_csv(&dir.join("ticks.csv")).unwrap().unwrap();
    let at: Vec<&TickRow> = rows.iter().filter(|r| r.tick == tick).collect();
    assert_eq!(at.len(), 2, "two robots at tick {tick}");
    for r in at {
        let pose = world.truth(r.robot).pose;
        assert_eq!(
            (r.x_m, r.y_m, r.heading_rad),
            (pose.x_m, pose.y_m, pose.heading_rad),
            "robot {} at tick {tick}: not the spawn of seed {seed}",
            r.robot
        );
    }
}

#[test]
fn fixed_length_episodes_are_reproducible_bit_for_bit_and_the_default_writes_no_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, plain) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("plain"),
    );
    let mut runs = [
        arena_run(&a)
            .episode_ticks(20)
            .start(&a.with_extension("log")),
        arena_run(&b)
            .episode_ticks(20)
            .start(&b.with_extension("log")),
        arena_run(&plain).start(&plain.with_extension("log")),
    ]
    .map(Result::unwrap);
    for run in &mut runs {
        let status = run.wait(Duration::from_secs(120)).unwrap();
        assert!(status.success(), "{} failed:\n{}", run.name, run.log_text());
    }
    let seed = |e| derive_seed(7, SeedPurpose::Episode, e);
    assert_eq!(
        episodes(&a),
        [
            row(0, 7, 0, 19, EpisodeEnd::Truncated),
            row(1, seed(1), 20, 39, EpisodeEnd::Truncated),
            row(2, seed(2), 40, 59, EpisodeEnd::Truncated),
        ]
    );
    for file in [
        "ticks.csv",
        "telemetry.csv",
        "segments.csv",
        "episodes.csv",
        "robot_0/history.csv",
    ] {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        assert!(x == y, "{file} differs between two runs of one seed");
    }
    assert_respawned(&a, 20, seed(1));
    assert_respawned(&a, 40, seed(2));
    // The learner's history has no row at an episode's first tick (no LSTM window spans a
    // respawn) and every other one.
    let history = std::fs::read_to_string(a.join("robot_0/history.csv")).unwrap();
    let ticks: Vec<u64> = history
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    let expected: Vec<u64> = (0..60).filter(|t| *t != 20 && *t != 40).collect();
    assert_eq!(ticks, expected);
    // Each episode's first agent telemetry has no reward (no previous action in that episode).
    let telemetry = std::fs::read_to_string(a.join("telemetry.csv")).unwrap();
    let reward_of = |tick: u64| {
        telemetry
            .lines()
            .find(|l| l.starts_with(&format!("{tick},0,")))
            .map(|l| l.split(',').nth(2).unwrap_or("").to_string())
    };
    assert_eq!(
        reward_of(20).as_deref(),
        Some(""),
        "a reward across the boundary"
    );
    assert_ne!(reward_of(21).as_deref(), Some(""));

    assert!(
        !plain.join("episodes.csv").exists(),
        "a continuing run has no episodes"
    );
    let s = summary(&plain).unwrap();
    assert_eq!((s.status, s.ticks_completed), (RunStatus::Completed, 60));
    assert_respawned(&plain, 0, 7);
}

fn query(session: &zenoh::Session, op: ControlOp, payload: &str) -> Result<serde_json::Value> {
    control_with(session, op, payload)
}

#[test]
fn control_reset_mid_run_respawns_from_its_seed_and_refuses_bad_requests() {
    let tmp = tempfile::tempdir().unwrap();
    let port = arena_tests::free_port();
    let out = tmp.path().join("run");
    let mut server = Launch::serve()
        .listen(&endpoint(port))
        .ticks(400)
        .seed(5)
        .out(&out)
        .no_mcap()
        .start(&out.with_extension("server.log"))
        .unwrap();
    // The test's session first: the server does not tick before its agents are there, and a
    // 400-tick lockstep run can end before a session opened after them (on a loaded machine)
    // asks anything.
    let session = arena_tests::test_session(port).unwrap();
    let mut agents = [0, 1].map(|robot| {
        Launch::random_agent(robot, 1 + robot as u64, &endpoint(port))
            .name(format!("agent {robot} (a)"))
            .start(&tmp.path().join(format!("agent_{robot}_a.log")))
            .unwrap()
    });
    let tick = |s: &zenoh::Session| {
        query(s, ControlOp::Info, "")
            .ok()
            .and_then(|i| i["tick"].as_u64())
    };
    wait_until(Duration::from_secs(30), "tick 20", || {
        tick(&session).is_some_and(|t| t >= 20)
    })
    .unwrap();
    // Paused, every request below meets the same tick.
    query(&session, ControlOp::Pause, "").unwrap();
    for (bad, says) in [
        ("not json", "payload"),
        (r#"{"seed": -1}"#, "payload"),
        (r#"{"seed": 1.5}"#, "payload"),
        (r#"{"seed": 1, "episode": 2}"#, "payload"),
    ] {
        let err = query(&session, ControlOp::Reset, bad)
            .unwrap_err()
            .to_string();
        assert!(err.contains(says), "{bad}: {err}");
    }
    let reply = query(&session, ControlOp::Reset, r#"{"seed": 3}"#).unwrap();
    let first_tick = reply["first_tick"].as_u64().unwrap();
    assert_eq!(
        (reply["episode"].as_u64(), reply["seed"].as_u64()),
        (Some(1), Some(3))
    );
    assert_eq!(reply["last_tick"].as_u64(), Some(first_tick - 1));
    // Joined without a seed or with the same one; another seed at that tick is refused.
    assert_eq!(query(&session, ControlOp::Reset, "").unwrap(), reply);
    assert_eq!(
        query(&session, ControlOp::Reset, r#"{"seed":3}"#).unwrap(),
        reply
    );
    let err = query(&session, ControlOp::Reset, r#"{"seed": 4}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("already"), "{err}");
    query(&session, ControlOp::Resume, "").unwrap();
    wait_until(Duration::from_secs(30), "the new episode", || {
        query(&session, ControlOp::Info, "")
            .ok()
            .is_some_and(|i| i["episode"].as_u64() == Some(1))
    })
    .unwrap();
    drop(session);
    let status = server.wait(Duration::from_secs(60)).unwrap();
    assert!(status.success(), "server failed: {}", server.log_text());
    for agent in &mut agents {
        agent.expect_success(Duration::from_secs(20));
    }
    assert_eq!(
        episodes(&out),
        [
            row(0, 5, 0, first_tick - 1, EpisodeEnd::Reset),
            row(1, 3, first_tick, 399, EpisodeEnd::RunEnd),
        ]
    );
    assert_respawned(&out, first_tick, 3);
    let s = summary(&out).unwrap();
    assert_eq!(
        (s.status, s.ticks_completed, s.rejected_total),
        (RunStatus::Completed, 400, 0)
    );
}
