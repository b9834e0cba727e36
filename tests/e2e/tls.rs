//! The secure profile over TLS (docs/design.md §8.3): `arena serve --secure FILE --tls DIR
//! --mtls` admits only clients that trust its authority and show a certificate it signed, the
//! certificate's common name is part of the client's identity in the access-control list, the
//! bytes on the link hide the observations, and `arena run --secure` runs a whole experiment
//! with credentials of its own that leave no secret in the run directory — as do `arena paper
//! --secure` and `arena study --secure` (every run of the protocol or a study) and `arena run --secure --view` (whose viewer reads the
//! ground truth as the `viewer` user).

use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use arena_protocol::keys;
use arena_records::RunStatus;
use arena_tests::{endpoint, free_port, summary, wait_until, Launch, Proc};
use arena_transport::{ConnectArgs, Mode, Role};
use zenoh::Wait;

use crate::relay::{start_relay, Faults};
use crate::support::{finish_under_garbage, garbage_commands, make_certs, password};

/// A JSON string of `path`, for a `--cfg` value.
fn quoted(path: &Path) -> String {
    serde_json::json!(path.display().to_string()).to_string()
}

/// The `--cfg` item setting Zenoh's `transport/link/tls/<name>` to the file `path`.
fn tls_file(name: &str, path: &Path) -> String {
    format!("transport/link/tls/{name}:{}", quoted(path))
}

/// The `--cfg` items of a client session of `user` with password `secret` that trusts the
/// authority `ca` and, with `cert`, shows that certificate (`cert.pem`, key `cert.key`).
fn client_cfg(user: &str, secret: &str, ca: &Path, cert: Option<&Path>) -> Vec<String> {
    let mut cfg = vec![
        format!("transport/auth/usrpwd/user:\"{user}\""),
        format!("transport/auth/usrpwd/password:\"{secret}\""),
        tls_file("root_ca_certificate", ca),
    ];
    if let Some(cert) = cert {
        cfg.extend([
            "transport/link/tls/enable_mtls:true".to_string(),
            tls_file("connect_certificate", &cert.with_extension("pem")),
            tls_file("connect_private_key", &cert.with_extension("key")),
        ]);
    }
    cfg
}

/// Opens a client session to `endpoint` with `cfg`, giving up after `timeout` (`None`: the
/// open neither succeeded nor failed in time).
fn open_within(
    endpoint: &str,
    cfg: Vec<String>,
    timeout: Duration,
) -> Option<Result<zenoh::Session, String>> {
    let args = ConnectArgs {
        mode: Some(Mode::Client),
        connect: vec![endpoint.to_string()],
        cfg,
        prefix: keys::DEFAULT_PREFIX.into(),
        ..ConnectArgs::default()
    };
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(args.open(Role::Agent).map_err(|e| format!("{e:#}")));
    });
    rx.recv_timeout(timeout).ok()
}

/// `arena serve` under the secure profile with mutual TLS and the credentials of `certs` (made
/// by `arena certs`), on a TLS port the kernel picks; returns it with its endpoint.
fn secure_server(certs: &Path, out: &Path, ticks: u64, log: &Path) -> (Proc, String) {
    // Zenoh's TLS listener warns of every handshake it refuses (with a hint about open files).
    const FILTER: &str = "info,zenoh=warn,zenoh_link_tls=warn";
    let mut server = Launch::serve()
        .secure_with(&certs.join("users.txt"), certs)
        .mtls()
        .listen("tls/127.0.0.1:0")
        .ticks(ticks)
        .seed(4)
        .out(out)
        .no_mcap()
        .name("secure server")
        .rust_log(FILTER)
        .start(log)
        .unwrap();
    let endpoint = server
        .listening_endpoints(Duration::from_secs(30))
        .unwrap()
        .remove(0);
    assert!(endpoint.starts_with("tls/127.0.0.1:"), "{endpoint}");
    (server, endpoint)
}

/// Robot `robot`'s `arena-agent` with its Zenoh configuration from `certs`, to `endpoint`.
fn tls_agent(endpoint: &str, robot: usize, certs: &Path, log: &Path) -> Proc {
    Launch::agent(robot)
        .policy("random")
        .seed(30 + robot as u64)
        .connect(endpoint)
        .zenoh_config(&certs.join(format!("robot_{robot}.json5")))
        .wait_server_secs(30)
        .start(log)
        .unwrap()
}

/// The port of an endpoint such as `tls/127.0.0.1:40123`.
fn port_of(endpoint: &str) -> u16 {
    endpoint.rsplit(':').next().unwrap().parse().unwrap()
}

#[test]
fn mutual_tls_admits_only_the_authoritys_clients_and_names_them_by_certificate() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = tmp.path().join("certs");
    make_certs(&certs, 2).unwrap();
    // Another authority, with a robot_0 certificate of its own: made by the documented script.
    let other = tmp.path().join("other");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/make-certs.sh");
    let mut made = Launch::new("make-certs.sh", "bash")
        .args([script.display().to_string(), other.display().to_string()])
        .arg("1")
        .start(&tmp.path().join("make-certs.log"))
        .unwrap();
    made.expect_success(Duration::from_secs(30));
    let out = tmp.path().join("run");
    let (mut server, endpoint) = secure_server(&certs, &out, 150, &tmp.path().join("server.log"));
    let (pw0, pw1) = (
        password(&certs, "robot_0").unwrap(),
        password(&certs, "robot_1").unwrap(),
    );
    let ca = certs.join("ca.pem");

    // The correct client: the authority's certificate, robot 0's certificate and password. The
    // router is up once it gets a session: retry, bounded (10 s).
    let started = Instant::now();
    let own = (0..100)
        .find_map(|_| {
            let cfg = client_cfg("robot_0", &pw0, &ca, Some(&certs.join("robot_0")));
            let opened = open_within(&endpoint, cfg, Duration::from_secs(5)).and_then(Result::ok);
            if opened.is_none() {
                std::thread::sleep(Duration::from_millis(100));
            }
            opened
        })
        .unwrap_or_else(|| {
            panic!(
                "the correct client was refused for 10 s:\n{}",
                server.log_text()
            )
        });
    eprintln!("correct client admitted after {:?}", started.elapsed());

    // With the router up, every other client gets no session, and the router's TLS listener
    // says why the handshake failed (rustls' reason, then a hint that does not apply here).
    const REFUSED: &str = "zenoh_link_tls::unicast: ";
    let plain_tcp = endpoint.replacen("tls/", "tcp/", 1);
    let refused: [(&str, &str, Vec<String>, &str); 4] = [
        (
            "a plain-TCP client with robot 0's password",
            &plain_tcp,
            client_cfg("robot_0", &pw0, &ca, None)[..2].to_vec(),
            "InvalidContentType",
        ),
        (
            "a client that trusts another authority (and shows its certificate)",
            &endpoint,
            client_cfg(
                "robot_0",
                &pw0,
                &other.join("ca.pem"),
                Some(&other.join("robot_0")),
            ),
            "UnknownCA",
        ),
        (
            "a client without a certificate",
            &endpoint,
            client_cfg("robot_0", &pw0, &ca, None),
            "peer sent no certificates",
        ),
        (
            "a client whose certificate another authority signed",
            &endpoint,
            client_cfg("robot_0", &pw0, &ca, Some(&other.join("robot_0"))),
            "UnknownIssuer",
        ),
    ];
    for (n, (who, endpoint, cfg, why)) in refused.into_iter().enumerate() {
        let started = Instant::now();
        match open_within(endpoint, cfg, Duration::from_secs(10)) {
            Some(Err(_)) => eprintln!("{who}: refused in {:?}", started.elapsed()),
            Some(Ok(_)) => panic!("{who} got a session"),
            None => panic!("{who}: the open neither failed nor succeeded within 10 s"),
        }
        let reasons = || -> Vec<String> {
            let log = server.log_text();
            let lines = log
                .lines()
                .filter(|l| l.contains("Hint: increase the system open file"));
            let why = lines.filter_map(|l| l.split_once(REFUSED));
            why.map(|(_, why)| why.to_string()).collect()
        };
        wait_until(
            Duration::from_secs(5),
            "the router to log the refusal",
            || reasons().len() > n,
        )
        .unwrap_or_else(|e| panic!("{e}; router log:\n{}", server.log_text()));
        let reason = &reasons()[n];
        eprintln!("  the router: {reason}");
        assert!(
            reason.contains(why),
            "{who}: refused because {reason}, not {why}"
        );
    }

    // Robot 1's password with robot 0's certificate: a session, but no subject of the
    // access-control list (both must name robot_1), so it may do nothing.
    let mixed = open_within(
        &endpoint,
        client_cfg("robot_1", &pw1, &ca, Some(&certs.join("robot_0"))),
        Duration::from_secs(10),
    )
    .expect("the open ended")
    .expect("robot 1's password with robot 0's certificate is authenticated");
    // Undecodable commands: robot 0's identity on both robots' keys, the mixed one on robot 1's.
    let garbage = garbage_commands(own.clone(), mixed.clone());
    let mut agents = [
        tls_agent(&endpoint, 0, &certs, &tmp.path().join("agent_0.log")),
        tls_agent(&endpoint, 1, &certs, &tmp.path().join("agent_1.log")),
    ];
    let s = finish_under_garbage(
        &mut server,
        &mut agents,
        garbage,
        (&out, 150),
        Duration::from_secs(60),
    );
    assert!(
        s.robots[0].rejected_undecodable > 0,
        "robot 0's certificate and password may write robot 0's key: {s:?}"
    );
    assert_eq!(
        s.robots[1].rejected_undecodable, 0,
        "robot 1's key was written with robot 0's certificate: {s:?}"
    );
    let _ = mixed.close().wait();
    let _ = own.close().wait();
}

/// Runs `arena serve` (30 ticks) and two agents that reach it through a relay capturing every
/// byte, plain or under the secure profile; returns the capture once the run is done.
fn captured_run(dir: &Path, tls: bool) -> Vec<u8> {
    let faults = Arc::new(Faults {
        captured: Some(Mutex::new(Vec::new())),
        ..Faults::default()
    });
    let relay_port = free_port();
    let out = dir.join("run");
    let mut procs = Vec::new();
    if tls {
        let certs = dir.join("certs");
        make_certs(&certs, 2).unwrap();
        let (server, endpoint) = secure_server(&certs, &out, 30, &dir.join("server.log"));
        start_relay(relay_port, port_of(&endpoint), faults.clone());
        procs.push(server);
        let through = format!("tls/127.0.0.1:{relay_port}");
        for robot in 0..2 {
            let log = dir.join(format!("agent_{robot}.log"));
            procs.push(tls_agent(&through, robot, &certs, &log));
        }
    } else {
        let server_port = free_port();
        start_relay(relay_port, server_port, faults.clone());
        let server = Launch::serve()
            .listen(&endpoint(server_port))
            .ticks(30)
            .seed(4)
            .out(&out)
            .no_mcap()
            .start(&out.with_extension("server.log"));
        procs.push(server.unwrap());
        for robot in 0..2 {
            let agent = Launch::random_agent(robot, 30 + robot as u64, &endpoint(relay_port))
                .name(format!("agent {robot} (plain)"))
                .start(&dir.join(format!("agent_{robot}_plain.log")));
            procs.push(agent.unwrap());
        }
    }
    for p in &mut procs {
        p.expect_success(Duration::from_secs(60));
    }
    assert_eq!(summary(&out).unwrap().ticks_completed, 30);
    let captured = faults.captured.as_ref().unwrap().lock().unwrap().clone();
    captured
}

fn contains(haystack: &[u8], needle: &str) -> bool {
    haystack
        .windows(needle.len())
        .any(|w| w == needle.as_bytes())
}

#[test]
fn tls_leaves_no_observation_in_plaintext_on_the_link() {
    let tmp = tempfile::tempdir().unwrap();
    let (plain_dir, tls_dir) = (tmp.path().join("plain"), tmp.path().join("tls"));
    std::fs::create_dir_all(&plain_dir).unwrap();
    std::fs::create_dir_all(&tls_dir).unwrap();
    let plain = std::thread::spawn(move || captured_run(&plain_dir, false));
    let secure = captured_run(&tls_dir, true);
    let plain = plain.join().unwrap();
    // Every observation carries its frame ids (`robot_<k>/base_scan`, …) in its CDR bytes.
    assert!(
        contains(&plain, "robot_0/base_scan"),
        "the plain link shows the scans' frame id"
    );
    assert!(
        secure.len() > 30 * 2 * 1000,
        "30 ticks of two robots' observations went through the relay: {} bytes",
        secure.len()
    );
    for needle in ["base_scan", "robot_0", "robot_1", "cmd_vel", "viewer"] {
        assert!(
            !contains(&secure, needle),
            "{needle:?} in clear on the TLS link"
        );
    }
}

#[test]
fn arena_run_secure_completes_and_leaves_no_secret_in_the_run_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mut run = Launch::run()
        .secure()
        .ticks(60)
        .seed(5)
        .quiet()
        .no_mcap()
        .out(&out)
        .name("arena run --secure")
        .start(&tmp.path().join("run.log"))
        .unwrap();
    run.expect_success(Duration::from_secs(60));
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, 60);
    assert_no_secret_in(&out);
    assert_agents_used_secure_configs(&out);
}

/// No file under `dir` holds a password, a key or a certificate.
fn assert_no_secret_in(dir: &Path) {
    let mut files: Vec<PathBuf> = vec![dir.to_path_buf()];
    let mut seen = 0;
    while let Some(path) = files.pop() {
        seen += 1;
        assert!(seen < 10_000, "a small directory");
        if path.is_dir() {
            files.extend(std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().path()));
            continue;
        }
        let text = String::from_utf8_lossy(&std::fs::read(&path).unwrap()).to_string();
        for secret in ["password", "PRIVATE KEY", "CERTIFICATE"] {
            assert!(!text.contains(secret), "{secret} in {}", path.display());
        }
    }
}

/// Each agent of the run in `out` used its own configuration file (in a directory removed
/// since), in client mode, over TLS.
fn assert_agents_used_secure_configs(out: &Path) {
    for robot in 0..2 {
        let dir = out.join(format!("robot_{robot}"));
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("agent.json")).unwrap())
                .unwrap();
        let config = record["options"]["zenoh_config"].as_str().unwrap();
        assert!(
            config.ends_with(&format!("robot_{robot}.json5")),
            "{record}"
        );
        // Recorded relative to the record's directory: resolve it there.
        assert!(Path::new(config).is_relative(), "{config}");
        let config = dir.join(config);
        assert!(!config.exists(), "{} outlived the run", config.display());
        assert_eq!(record["options"]["mode"], "client", "{record}");
        let connect = record["options"]["connect"].to_string();
        assert!(connect.contains("tls/127.0.0.1:"), "{record}");
    }
}

/// Each run `seed_0/<name>` of the experiment in `out` completed `ticks` ticks with its agents
/// on their own secure configurations, and no secret is left anywhere in `out`.
fn assert_experiment_ran_secure(out: &Path, runs: &[&str], ticks: u64) {
    for name in runs {
        let run = out.join("seed_0").join(name);
        let s = summary(&run).unwrap();
        assert_eq!(s.status, RunStatus::Completed, "{name}");
        assert_eq!(s.ticks_completed, ticks, "{name}");
        assert_agents_used_secure_configs(&run);
    }
    assert_no_secret_in(out);
}

#[test]
fn arena_study_secure_runs_every_run_under_the_profile_and_keeps_no_secret() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("secure.toml");
    std::fs::write(
        &file,
        r#"
name = "secure"
seeds = 1
ticks = 200

[[variant]]
name = "base"

[[variant]]
name = "noisy"
baseline = "base"
world = { "sim.lidar_noise_std_m" = 0.02 }
"#,
    )
    .unwrap();
    let out = tmp.path().join("study");
    let mut study = Launch::arena("study")
        .arg(file.display().to_string())
        .secure()
        .jobs(2)
        .quiet()
        .out(&out)
        .name("arena study --secure")
        .start(&tmp.path().join("study.log"))
        .unwrap();
    study.expect_success(Duration::from_secs(120));
    assert_experiment_ran_secure(&out, &["base", "noisy"], 200);
}

#[test]
fn arena_paper_secure_runs_the_protocol_under_the_profile_and_keeps_no_secret() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("paper");
    let mut paper = Launch::arena("paper")
        .arg("--quick")
        .secure()
        .ticks(300)
        .epochs(1)
        .jobs(2)
        .quiet()
        .out(&out)
        .name("arena paper --secure")
        .start(&tmp.path().join("paper.log"))
        .unwrap();
    paper.expect_success(Duration::from_secs(180));
    assert_experiment_ran_secure(&out, &["test1", "test2", "test3", "test4"], 300);
}

#[test]
fn arena_run_secure_view_shows_the_run_to_the_viewer_user() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // Real time, so that the page has a run to watch for a few seconds.
    let mut run = Launch::run()
        .secure()
        .view()
        .http_any_port()
        .realtime(20)
        .ticks(80)
        .seed(5)
        .quiet()
        .no_mcap()
        .out(&out)
        .name("arena run --secure --view")
        .start(&tmp.path().join("run.log"))
        .unwrap();
    let url = crate::view::printed_url(&mut run, "viewer: ").unwrap();
    // The viewer reads the ground truth as the `viewer` user, over TLS: a state with a tick
    // and both robots' poses means the profile let it through.
    wait_until(Duration::from_secs(30), "the first truth", || {
        crate::view::http_get(&url, "/api/state").is_ok_and(|(_, body)| {
            serde_json::from_str::<serde_json::Value>(&body)
                .is_ok_and(|state| state["tick"].is_u64() && robots_posed(&state) == 2)
        })
    })
    .unwrap();
    run.expect_success(Duration::from_secs(60));
    assert_eq!(summary(&out).unwrap().status, RunStatus::Completed);
    assert_agents_used_secure_configs(&out);
    assert_no_secret_in(&out);
}

/// How many robots of a viewer state have a pose.
fn robots_posed(state: &serde_json::Value) -> usize {
    state["robots"].as_array().map_or(0, |robots| {
        robots.iter().filter(|r| r["x_m"].is_f64()).count()
    })
}

/// Messages each way in [`a_tls_link_carries_traffic_both_ways_at_once_without_loss`].
const BOTH_WAYS_MESSAGES: u64 = 20_000;

/// The messages of one direction: how many came, how many never did (gaps in the counters),
/// how many came out of order, and whether the last one came.
#[derive(Default)]
struct Received {
    count: u64,
    next: u64,
    missing: u64,
    out_of_order: u64,
    last_seen: bool,
}

/// A subscriber on `key` whose every payload (a little-endian counter and padding) is checked
/// against the next expected counter.
fn count_in_order(
    session: &zenoh::Session,
    key: &'static str,
) -> (zenoh::pubsub::Subscriber<()>, Arc<Mutex<Received>>) {
    let received = Arc::new(Mutex::new(Received::default()));
    let tally = received.clone();
    let subscriber = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let counter = bytes
                .get(..8)
                .map(|b| u64::from_le_bytes(b.try_into().unwrap()));
            let mut r = tally.lock().unwrap();
            r.count += 1;
            match counter {
                Some(c) if c >= r.next => {
                    r.missing += c - r.next;
                    r.next = c + 1;
                    r.last_seen |= c + 1 == BOTH_WAYS_MESSAGES;
                }
                _ => r.out_of_order += 1,
            }
        })
        .wait()
        .unwrap();
    (subscriber, received)
}

/// Publishes [`BOTH_WAYS_MESSAGES`] on `key` from a thread, as fast as the link takes them
/// (reliable, blocking when the link is congested: nothing may be dropped).
fn flood(session: zenoh::Session, key: &'static str) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let publisher = session
            .declare_publisher(key)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .reliability(zenoh::qos::Reliability::Reliable)
            .wait()
            .unwrap();
        let mut payload = vec![0u8; 96];
        for counter in 0..BOTH_WAYS_MESSAGES {
            payload[..8].copy_from_slice(&counter.to_le_bytes());
            publisher.put(payload.clone()).wait().unwrap();
        }
    })
}

/// Zenoh's TLS link reads and writes one rustls connection from two tasks. Unpatched
/// (zenoh-link-tls 1.10.2, vendor/README.md) the two raced on the connection's state: a write
/// during a read failed or was lost, or aborted the process — an agent's declarations lost,
/// or an agent dead of SIGABRT, in about 1 % of `arena paper --secure` runs. Here a router and
/// a client (Arena's low-latency transport, the secure profile's TLS without its user names)
/// flood each other at once: every message must arrive, in order, and the link stay up.
#[test]
fn a_tls_link_carries_traffic_both_ways_at_once_without_loss() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = tmp.path().join("certs");
    make_certs(&certs, 1).unwrap();
    let router = ConnectArgs {
        mode: Some(Mode::Router),
        listen: vec!["tls/127.0.0.1:0".into()],
        cfg: vec![
            tls_file("root_ca_certificate", &certs.join("ca.pem")),
            tls_file("listen_certificate", &certs.join("server.pem")),
            tls_file("listen_private_key", &certs.join("server.key")),
        ],
        prefix: keys::DEFAULT_PREFIX.into(),
        ..ConnectArgs::default()
    }
    .open(Role::Server)
    .unwrap();
    let endpoint = arena_transport::bound_endpoint(&router, "tls/127.0.0.1:0").unwrap();
    let client_cfg = vec![tls_file("root_ca_certificate", &certs.join("ca.pem"))];
    let client = open_within(&endpoint, client_cfg, Duration::from_secs(10))
        .expect("the client's session opens within 10 s")
        .unwrap();
    let (_at_client, to_client) = count_in_order(&client, "stress/to_client");
    let (_at_router, to_router) = count_in_order(&router, "stress/to_router");
    // Both subscriptions known on the other side before the floods start.
    wait_until(Duration::from_secs(10), "both subscriptions", || {
        let routed = |s: &zenoh::Session, key| {
            let p = s.declare_publisher(key).wait().unwrap();
            p.matching_status().wait().unwrap().matching()
        };
        routed(&router, "stress/to_client") && routed(&client, "stress/to_router")
    })
    .unwrap();
    let floods = [
        flood(router.clone(), "stress/to_client"),
        flood(client.clone(), "stress/to_router"),
    ];
    let last_in = || to_client.lock().unwrap().last_seen && to_router.lock().unwrap().last_seen;
    let arrived = wait_until(
        Duration::from_secs(60),
        "the last message, both ways",
        last_in,
    );
    if arrived.is_ok() {
        for f in floods {
            f.join().unwrap();
        }
    }
    let (c, r) = (to_client.lock().unwrap(), to_router.lock().unwrap());
    let whole = |r: &Received| r.count == BOTH_WAYS_MESSAGES && r.missing == 0;
    assert!(
        arrived.is_ok() && whole(&c) && whole(&r),
        "of {BOTH_WAYS_MESSAGES} each way: to the client {} came, {} missing, {} out of order; \
         to the router {} came, {} missing, {} out of order",
        c.count,
        c.missing,
        c.out_of_order,
        r.count,
        r.missing,
        r.out_of_order
    );
}
