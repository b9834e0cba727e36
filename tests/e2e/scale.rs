//! Scale: 32 robots in one arena, and four arenas on one stock Zenoh router at once.

use std::path::Path;
use std::time::Duration;

use arena_records::RunStatus;
use arena_tests::{endpoint, free_port, summary, tick_rows, Launch, Proc};

/// 32 robots, each driven by its own DQN agent process, complete a lockstep run. The paper has
/// two robots; its state's "other robot" is the nearest one here (docs/design.md §6.3). The
/// arena is 5 m square: 2.5 m cannot spawn 32 robots with the spawn clearance (the same
/// density as 8 robots in 2.5 m).
#[test]
fn thirty_two_robots_complete_a_lockstep_run() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mut run = Launch::run()
        .robots(32)
        .ticks(120)
        .policy("dqn")
        .seed(5)
        .set("sim.arena_side_m=5.0")
        .no_mcap()
        .quiet()
        .out(&out)
        .name("arena run (32 robots)")
        .start(&tmp.path().join("run.log"))
        .unwrap();
    run.expect_success(Duration::from_secs(300));
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, 120);
    assert_eq!(s.rejected_total, 0);
    let rows = tick_rows(&out).unwrap();
    let expected: Vec<(u64, usize)> = (0..120)
        .flat_map(|t| (0..32).map(move |r| (t, r)))
        .collect();
    assert_eq!(rows, expected, "every tick of every robot, in order");
}

/// One arena: `arena serve` (300 ticks, `seed`, with the Zenoh flags `server_flags`) and two
/// random-policy agents seeded `agent_seed + k` (with `agent_flags`), all with `prefix`.
/// Returns the server and agents, started.
fn arena(
    dir: &Path,
    prefix: &str,
    (seed, agent_seed): (u64, u64),
    server_flags: &[&str],
    agent_flags: &[&str],
) -> Vec<Proc> {
    let server = Launch::serve()
        .prefix(prefix)
        .ticks(300)
        .seed(seed)
        .no_mcap()
        .out(&dir.join(prefix))
        .args(server_flags)
        .name(format!("server {prefix}"))
        .start(&dir.join(format!("{prefix}-server.log")));
    let mut procs = vec![server.unwrap()];
    for robot in 0..2 {
        let agent = Launch::agent(robot)
            .policy("random")
            .seed(agent_seed + robot as u64)
            .prefix(prefix)
            .wait_server_secs(60)
            .args(agent_flags)
            .name(format!("agent {robot} of {prefix}"))
            .start(&dir.join(format!("{prefix}-agent{robot}.log")));
        procs.push(agent.unwrap());
    }
    procs
}

fn finish(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        let status = p.wait(Duration::from_secs(240)).unwrap();
        assert!(status.success(), "{} failed:\n{}", p.name, p.log_text());
    }
}

/// Four arenas with their own prefixes share one stock Zenoh router (`zenoh-router`, the zenoh
/// crate's router with none of Arena's code), every server and agent its client, all at once;
/// each arena's records are byte-identical to the same arena run alone, peer to peer on its own
/// port. Each arena's agents have their own seeds, so a command, observation or token that
/// crossed from one arena to another would change what its robots did.
#[test]
fn four_arenas_on_one_router_do_not_cross_talk() {
    let tmp = tempfile::tempdir().unwrap();
    let shared = tmp.path().join("shared");
    let alone = tmp.path().join("alone");
    std::fs::create_dir_all(&shared).unwrap();
    std::fs::create_dir_all(&alone).unwrap();
    let router_endpoint = endpoint(free_port());
    let mut router = Launch::zenoh_router(&router_endpoint)
        .start(&tmp.path().join("router.log"))
        .unwrap();
    arena_tests::wait_until(Duration::from_secs(20), "the router", || {
        router.log_text().contains("listening on")
    })
    .unwrap();
    let prefixes = ["arena_a", "arena_b", "arena_c", "arena_d"];
    let client = ["--mode", "client", "--connect", &router_endpoint];
    let mut everything: Vec<Proc> = Vec::new();
    for (i, prefix) in prefixes.iter().enumerate() {
        let seeds = (40 + i as u64, 100 * (i as u64 + 1));
        everything.extend(arena(&shared, prefix, seeds, &client, &client));
        // The same arena alone: its server listening on its own port, its agents its peers.
        let own = endpoint(free_port());
        let (listen, connect) = (["--listen", own.as_str()], ["--connect", own.as_str()]);
        everything.extend(arena(&alone, prefix, seeds, &listen, &connect));
    }
    finish(&mut everything);
    router.kill();
    for prefix in prefixes {
        let s = summary(&shared.join(prefix)).unwrap();
        assert_eq!(s.status, RunStatus::Completed, "{prefix}");
        assert_eq!(
            s.rejected_total, 0,
            "{prefix}: commands from another arena?"
        );
        for file in ["ticks.csv", "telemetry.csv", "segments.csv"] {
            let through_router = std::fs::read(shared.join(prefix).join(file)).unwrap();
            let by_itself = std::fs::read(alone.join(prefix).join(file)).unwrap();
            assert!(
                through_router == by_itself,
                "{prefix}/{file} differs between the shared router and the arena alone"
            );
        }
    }
    // And the arenas did differ from one another (the check above could not pass by accident).
    let a = std::fs::read(shared.join("arena_a/ticks.csv")).unwrap();
    let b = std::fs::read(shared.join("arena_b/ticks.csv")).unwrap();
    assert_ne!(a, b);
}
