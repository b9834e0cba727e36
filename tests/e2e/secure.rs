//! The secure profile (docs/design.md §8.3): `arena serve --secure FILE --tls DIR` is the router
//! of the experiment, over TLS (server authentication only here; mutual TLS in tls.rs),
//! authenticates every node by user and password and lets agent k touch only its own keys.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use arena_protocol::keys;
use arena_tests::{tick_rows, wait_until, Launch, Proc};
use arena_transport::{ConnectArgs, Mode, Role};
use zenoh::Wait;

/// The `--cfg` items of `user`'s client session: password, and the authority `ca` that signed
/// the server's certificate.
fn credentials_cfg(user: &str, password: &str, ca: &std::path::Path) -> Vec<String> {
    vec![
        format!("transport/auth/usrpwd/user:\"{user}\""),
        format!("transport/auth/usrpwd/password:\"{password}\""),
        format!(
            "transport/link/tls/root_ca_certificate:{}",
            serde_json::json!(ca.display().to_string())
        ),
    ]
}

/// Counts the samples on `key` whose payload passes `keep`, as long as the subscriber lives.
fn count_samples(
    session: &zenoh::Session,
    key: String,
    keep: impl Fn(&[u8]) -> bool + Send + Sync + 'static,
) -> (Arc<AtomicU64>, zenoh::pubsub::Subscriber<()>) {
    let count = Arc::new(AtomicU64::new(0));
    let seen = count.clone();
    let sub = session
        .declare_subscriber(key)
        .callback(move |sample| {
            if keep(&sample.payload().to_bytes()) {
                seen.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .unwrap();
    (count, sub)
}

/// Robot `robot`'s random-policy agent in client mode with `password` (and the authority `ca`),
/// to `endpoint`, waiting `wait_secs` for its server; started, logging to `log`.
fn secure_agent(
    endpoint: &str,
    robot: usize,
    password: &str,
    wait_secs: u64,
    ca: &std::path::Path,
    log: &std::path::Path,
) -> Proc {
    Launch::agent(robot)
        .policy("random")
        .seed(20 + robot as u64)
        .mode("client")
        .connect(endpoint)
        .wait_server_secs(wait_secs)
        .cfg(credentials_cfg(&format!("robot_{robot}"), password, ca))
        .start(log)
        .unwrap()
}

#[test]
fn the_secure_router_authenticates_agents_and_confines_each_to_its_own_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let credentials = tmp.path().join("users.txt");
    std::fs::write(
        &credentials,
        "robot_0:zero-secret\nrobot_1:one-secret\nviewer:view-secret\n",
    )
    .unwrap();
    // The server's certificate and its authority (the passwords of users.txt above are used).
    let certs = tmp.path().join("certs");
    crate::support::make_certs(&certs, 2).unwrap();
    let ca = certs.join("ca.pem");
    let out = tmp.path().join("run");
    // Zenoh's router logs why it refuses a handshake at debug level, in this module.
    let mut server = Launch::serve()
        .secure_with(&credentials, &certs)
        .listen("tls/127.0.0.1:0")
        .ticks(400)
        .seed(2)
        .out(&out)
        .view()
        .http_any_port()
        .name("secure server")
        .rust_log("info,zenoh=warn,zenoh_transport::unicast::establishment::accept=debug")
        .start(&tmp.path().join("server.log"))
        .unwrap();
    // It listens on a port the kernel gave it (none chosen here, so none another test can take).
    let endpoint = server
        .listening_endpoints(Duration::from_secs(30))
        .unwrap()
        .remove(0);

    // The router is up once robot 0's credentials get a session: a client's open fails at once
    // while its router is not up, so retry, bounded (10 s).
    let with_password = |user: &str, password: &str| ConnectArgs {
        mode: Some(Mode::Client),
        connect: vec![endpoint.clone()],
        cfg: credentials_cfg(user, password, &ca),
        prefix: keys::DEFAULT_PREFIX.into(),
        ..ConnectArgs::default()
    };
    let rogue = with_password("robot_0", "zero-secret");
    let session = (0..100)
        .find_map(|_| {
            let opened = rogue.open(Role::Agent).ok();
            if opened.is_none() {
                std::thread::sleep(Duration::from_millis(100));
            }
            opened
        })
        .unwrap_or_else(|| {
            panic!(
                "robot 0's credentials refused for 10 s:\n{}",
                server.log_text()
            )
        });

    // With the router known to be up, a wrong password is refused by the authentication: the
    // open fails and the router says it was the password (Zenoh's usrpwd extension rejects the
    // handshake's OpenSyn), not that nobody answered.
    const REFUSED: &str = "UsrPwd extension - Recv OpenSyn. Invalid password.";
    let refusals = |server: &Proc| server.log_text().matches(REFUSED).count();
    let wrong = with_password("robot_1", "guess").open(Role::Agent);
    assert!(
        wrong.is_err(),
        "a wrong password opened a session with the router"
    );
    wait_until(
        Duration::from_secs(5),
        "the router to log the refusal",
        || refusals(&server) >= 1,
    )
    .unwrap_or_else(|e| panic!("{e}; router log:\n{}", server.log_text()));
    let refused_so_far = refusals(&server);

    // An agent with that wrong password gives up after its bounded wait, each attempt closed
    // by the router in response to its OpenSyn (the handshake message carrying the password).
    let mut impostor = secure_agent(
        &endpoint,
        1,
        "guess",
        3,
        &ca,
        &tmp.path().join("impostor.log"),
    );
    let status = impostor.wait(Duration::from_secs(30)).unwrap();
    assert!(
        !status.success(),
        "an agent with a wrong password ran:\n{}",
        impostor.log_text()
    );
    assert!(
        impostor
            .log_text()
            .contains("Received a close message (reason GENERIC) in response to an OpenSyn"),
        "the impostor failed for another reason than its password:\n{}",
        impostor.log_text()
    );
    assert!(
        refusals(&server) > refused_so_far,
        "the router did not refuse the impostor's password:\n{}",
        server.log_text()
    );

    // A rogue node with robot 0's credentials: it may read robot 0's observations and write
    // robot 0's commands, but neither robot 1's keys nor the ground truth.
    let counter = |key: String| count_samples(&session, key, |_| true);
    let (own_obs, _s0) = counter(keys::obs(keys::DEFAULT_PREFIX, 0));
    let (other_obs, _s1) = counter(keys::obs(keys::DEFAULT_PREFIX, 1));
    let (truth, _s2) = counter(keys::truth(keys::DEFAULT_PREFIX));
    let (truth_obs, _s3) = counter(keys::truth_obs(keys::DEFAULT_PREFIX, 0));

    // A node with the viewer's credentials reads the truth (with its observation copies), the
    // status and the telemetry, and nothing else; what it writes reaches no one.
    let viewer = with_password("viewer", "view-secret")
        .open(Role::Agent)
        .unwrap();
    let viewer_counter = |key: String| count_samples(&viewer, key, |_| true);
    let (viewer_truth, _v0) = viewer_counter(keys::truth(keys::DEFAULT_PREFIX));
    let (viewer_scan, _v1) = viewer_counter(keys::truth_obs(keys::DEFAULT_PREFIX, 1));
    let (viewer_status, _v2) = viewer_counter(keys::status(keys::DEFAULT_PREFIX));
    let (viewer_obs, _v3) = viewer_counter(keys::obs(keys::DEFAULT_PREFIX, 0));
    // Commands from anyone but the viewer itself (its own puts are delivered to it locally).
    let (viewer_cmd, _v4) = count_samples(&viewer, keys::cmd_vel_all(keys::DEFAULT_PREFIX), |p| {
        p != [0xbe, 0xef]
    });
    let garbage = crate::support::garbage_commands(session.clone(), viewer.clone());

    let mut agents = [
        secure_agent(
            &endpoint,
            0,
            "zero-secret",
            30,
            &ca,
            &tmp.path().join("agent_0.log"),
        ),
        secure_agent(
            &endpoint,
            1,
            "one-secret",
            30,
            &ca,
            &tmp.path().join("agent_1.log"),
        ),
    ];
    // The server's own viewer (`--view`, with the viewer's credentials) sees the run.
    let url = crate::view::printed_url(&mut server, "viewer: ").unwrap();
    wait_until(
        Duration::from_secs(60),
        "the server's viewer to see a tick",
        || {
            crate::view::http_get(&url, "/api/state")
                .is_ok_and(|(status, body)| status == 200 && !body.contains("\"tick\":null"))
        },
    )
    .unwrap_or_else(|e| panic!("{e}; server log:\n{}", server.log_text()));
    let s = crate::support::finish_under_garbage(
        &mut server,
        &mut agents,
        garbage,
        (&out, 400),
        Duration::from_secs(120),
    );
    let rows = tick_rows(&out).unwrap();
    assert_eq!(rows.len(), 800, "every tick of every robot");
    // The rogue's garbage reached the server on robot 0's key only.
    let rejected = |robot: usize| s.robots[robot].rejected_undecodable;
    assert!(
        rejected(0) > 0,
        "robot 0's key is robot 0's to write: {s:?}"
    );
    assert_eq!(
        rejected(1),
        0,
        "robot 1's key was written by robot 0's or the viewer's credentials: {s:?}"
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
    assert_eq!(
        truth_obs.load(Ordering::Relaxed),
        0,
        "the viewers' scans leaked"
    );
    let seen = |c: &AtomicU64| c.load(Ordering::Relaxed);
    assert!(seen(&viewer_truth) > 0, "the viewer reads the truth");
    assert!(
        seen(&viewer_scan) > 0,
        "the viewer reads the observation copies"
    );
    assert!(seen(&viewer_status) > 0, "the viewer reads the status");
    assert_eq!(
        seen(&viewer_obs),
        0,
        "an agent's own observations reached the viewer"
    );
    assert_eq!(seen(&viewer_cmd), 0, "commands reached the viewer");
    let _ = viewer.close().wait();
    let _ = session.close().wait();
}
