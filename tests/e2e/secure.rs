//! The secure profile (docs/design.md §8.3): `arena serve --secure FILE` is the router of the
//! experiment, authenticates every node by user and password and lets agent k touch only its own
//! keys.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use arena_protocol::keys;
use arena_tests::{bin, endpoint, free_port, summary, tick_rows, Proc};
use arena_transport::{ConnectArgs, Mode, Role};
use zenoh::Wait;

fn credentials_cfg(user: &str, password: &str) -> Vec<String> {
    vec![
        format!("transport/auth/usrpwd/user:\"{user}\""),
        format!("transport/auth/usrpwd/password:\"{password}\""),
    ]
}

fn secure_agent(
    port: u16,
    robot: usize,
    password: &str,
    wait_secs: u32,
    log: &std::path::Path,
) -> Proc {
    let mut args: Vec<String> = [
        "--robot",
        &robot.to_string(),
        "--policy",
        "random",
        "--seed",
        &(20 + robot).to_string(),
        "--mode",
        "client",
        "--connect",
        &endpoint(port),
        "--wait-server-secs",
        &wait_secs.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for item in credentials_cfg(&format!("robot_{robot}"), password) {
        args.extend(["--cfg".to_string(), item]);
    }
    Proc::start(&format!("agent {robot}"), &bin("arena-agent"), &args, log).unwrap()
}

#[test]
fn the_secure_router_authenticates_agents_and_confines_each_to_its_own_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let credentials = tmp.path().join("users.txt");
    std::fs::write(&credentials, "robot_0:zero-secret\nrobot_1:one-secret\n").unwrap();
    let port = free_port();
    let out = tmp.path().join("run");
    let mut server = Proc::start(
        "secure server",
        &bin("arena"),
        &[
            "serve",
            "--secure",
            &credentials.display().to_string(),
            "--listen",
            &endpoint(port),
            "--ticks",
            "400",
            "--seed",
            "2",
            "--out",
            &out.display().to_string(),
        ]
        .map(String::from),
        &tmp.path().join("server.log"),
    )
    .unwrap();

    // A wrong password never gets a session: the agent gives up after its bounded wait.
    let mut impostor = secure_agent(port, 1, "guess", 3, &tmp.path().join("impostor.log"));
    let status = impostor.wait(Duration::from_secs(30)).unwrap();
    assert!(
        !status.success(),
        "an agent with a wrong password ran:\n{}",
        impostor.log_text()
    );

    // A rogue node with robot 0's credentials: it may read robot 0's observations and write
    // robot 0's commands, but neither robot 1's keys nor the ground truth.
    let rogue = ConnectArgs {
        mode: Some(Mode::Client),
        connect: vec![endpoint(port)],
        cfg: credentials_cfg("robot_0", "zero-secret"),
        prefix: keys::DEFAULT_PREFIX.into(),
        ..ConnectArgs::default()
    };
    // A client's open fails at once while the router is not up: retry, bounded (5 s).
    let session = (0..50)
        .find_map(|_| {
            let opened = rogue.open(Role::Agent).ok();
            if opened.is_none() {
                std::thread::sleep(Duration::from_millis(100));
            }
            opened
        })
        .expect("robot 0's credentials refused for 5 s");
    let counter = |key: String| {
        let count = Arc::new(AtomicU64::new(0));
        let seen = count.clone();
        let sub = session
            .declare_subscriber(key)
            .callback(move |_| {
                seen.fetch_add(1, Ordering::Relaxed);
            })
            .wait()
            .unwrap();
        (count, sub)
    };
    let (own_obs, _s0) = counter(keys::obs(keys::DEFAULT_PREFIX, 0));
    let (other_obs, _s1) = counter(keys::obs(keys::DEFAULT_PREFIX, 1));
    let (truth, _s2) = counter(keys::truth(keys::DEFAULT_PREFIX));
    let stop = Arc::new(AtomicBool::new(false));
    let garbage = {
        let session = session.clone();
        let stop = stop.clone();
        std::thread::spawn(move || {
            for _ in 0..3000 {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                for robot in [0, 1] {
                    let _ = session
                        .put(keys::cmd_vel(keys::DEFAULT_PREFIX, robot), vec![0xde, 0xad])
                        .wait();
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        })
    };

    let mut agents = [
        secure_agent(port, 0, "zero-secret", 30, &tmp.path().join("agent_0.log")),
        secure_agent(port, 1, "one-secret", 30, &tmp.path().join("agent_1.log")),
    ];
    let status = server.wait(Duration::from_secs(120)).unwrap();
    stop.store(true, Ordering::Relaxed);
    garbage.join().unwrap();
    assert!(status.success(), "server failed:\n{}", server.log_text());
    for agent in &mut agents {
        agent.expect_success(Duration::from_secs(30));
    }
    let s = summary(&out).unwrap();
    assert_eq!(s["status"], "completed");
    assert_eq!(s["ticks_completed"], 400);
    let rows = tick_rows(&out).unwrap();
    assert_eq!(rows.len(), 800, "every tick of every robot");
    // The rogue's garbage reached the server on robot 0's key only.
    let rejected = |robot: usize| s["robots"][robot]["rejected_undecodable"].as_u64().unwrap();
    assert!(rejected(0) > 0, "robot 0's key is robot 0's to write: {s}");
    assert_eq!(
        rejected(1),
        0,
        "robot 1's key was written by robot 0's credentials: {s}"
    );
    assert!(
        own_obs.load(Ordering::Relaxed) > 0,
        "robot 0's observations are its own to read"
    );
    assert_eq!(
        other_obs.load(Ordering::Relaxed),
        0,
        "robot 1's observations leaked"
    );
    assert_eq!(truth.load(Ordering::Relaxed), 0, "the ground truth leaked");
    let _ = session.close().wait();
}
