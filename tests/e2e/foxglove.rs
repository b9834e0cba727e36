//! `--foxglove`: a WebSocket client speaking Foxglove's protocol (`foxglove.sdk.v1`, written
//! here from the protocol's specification on top of `tungstenite`, none of Arena's or the
//! `foxglove` crate's code) sees the advertised channels, subscribes to a robot's scans and
//! decodes them, and drives a robot with Twist messages as the Teleop panel does; a client that
//! stops reading does not hold back a lockstep run; and Foxglove's own client library
//! (`@foxglove/ws-protocol` under Node, `tests/foxglove-node/client.mjs`) decodes the scans with
//! the advertised schemas and drives a robot in lockstep.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{LaserScan, Twist};
use arena_records::{read_csv, TickRow};
use arena_tests::{endpoint, free_port, Launch};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

use crate::support::{assert_driven_by, driven_from_outside, json_lines, mcap_messages, unhex};

/// Connects to `ws://127.0.0.1:<port>` with the subprotocol, retrying for up to 30 s while the
/// server starts; reads time out after 100 ms.
fn connect(port: u16) -> Result<WebSocket<TcpStream>> {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let attempt = (|| -> Result<WebSocket<TcpStream>> {
            let stream = TcpStream::connect(("127.0.0.1", port))?;
            stream.set_read_timeout(Some(Duration::from_millis(100)))?;
            let mut request = format!("ws://127.0.0.1:{port}").into_client_request()?;
            request
                .headers_mut()
                .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
            let (ws, response) = tungstenite::client(request, stream)
                .map_err(|e| anyhow::anyhow!("handshake: {e}"))?;
            let protocol = response.headers().get("Sec-WebSocket-Protocol");
            anyhow::ensure!(
                protocol.and_then(|p| p.to_str().ok()) == Some("foxglove.sdk.v1"),
                "subprotocol {protocol:?}"
            );
            Ok(ws)
        })();
        match attempt {
            Ok(ws) => return Ok(ws),
            Err(e) if Instant::now() > deadline => return Err(e.context("cannot connect")),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

/// The next message, or `None` when none came within the read timeout.
fn next(ws: &mut WebSocket<TcpStream>) -> Result<Option<Message>> {
    match ws.read() {
        Ok(message) => Ok(Some(message)),
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}

/// `arena serve --realtime --rate 20 --ros2 --ros2-agent 1 --foxglove 127.0.0.1:P`, 200 ticks
/// (10 s), no Arena agent: the client finds `/robot_0/scan` among the advertised channels
/// (`ros2msg` schema, CDR), decodes the scans it subscribed to, and publishes Twists on
/// `/robot_1/cmd_vel` that robot 1's rows of `ticks.csv` show.
#[test]
fn a_foxglove_client_decodes_the_scans_and_drives_robot_1() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let (zenoh_port, fox_port) = (free_port(), free_port());
    let out = dir.path().join("run");
    let mut server = Launch::serve()
        .listen(&endpoint(zenoh_port))
        .robots(2)
        .ticks(200)
        .realtime(20)
        .out(&out)
        .args(["--ros2", "--ros2-agent", "1", "--foxglove"])
        .arg(format!("127.0.0.1:{fox_port}"))
        .start(&dir.path().join("server.log"))?;
    let mut ws = connect(fox_port)?;

    // serverInfo and the advertisements.
    let deadline = Instant::now() + Duration::from_secs(20);
    let (mut info, mut scan_channel) = (None, None);
    while info.is_none() || scan_channel.is_none() {
        if Instant::now() > deadline {
            bail!(
                "no serverInfo or /robot_0/scan channel: {}",
                server.log_text()
            );
        }
        let message = next(&mut ws)?;
        let Some(Message::Text(text)) = message else {
            continue;
        };
        let json: serde_json::Value = serde_json::from_str(&text)?;
        match json["op"].as_str() {
            Some("serverInfo") => info = Some(json),
            Some("advertise") => {
                for channel in json["channels"].as_array().context("channels")? {
                    if channel["topic"] == "/robot_0/scan" {
                        assert_eq!(channel["encoding"], "cdr");
                        assert_eq!(channel["schemaName"], "sensor_msgs/msg/LaserScan");
                        assert_eq!(channel["schemaEncoding"], "ros2msg");
                        let schema = channel["schema"].as_str().unwrap_or_default();
                        assert!(schema.contains("float32[] ranges"), "{schema}");
                        scan_channel = channel["id"].as_u64();
                    }
                }
            }
            _ => {}
        }
    }
    let info = info.unwrap();
    assert!(
        info["capabilities"]
            .as_array()
            .is_some_and(|c| c.iter().any(|c| c == "clientPublish")),
        "{info}"
    );
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe",
                           "subscriptions": [{"id": 7, "channelId": scan_channel}]})
        .to_string(),
    ))?;
    ws.send(Message::text(
        serde_json::json!({"op": "advertise", "channels": [{
            "id": 3, "topic": "/robot_1/cmd_vel", "encoding": "cdr",
            "schemaName": "geometry_msgs/msg/Twist"}]})
        .to_string(),
    ))?;
    let twist = Twist::planar(0.1, 0.2);
    let mut data = vec![0x01];
    data.extend_from_slice(&3u32.to_le_bytes());
    data.extend_from_slice(&twist.encode());

    // Scans in, Twists out, for at most 20 s.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut scans = 0;
    let mut sent = 0;
    while scans < 10 || sent < 20 {
        if Instant::now() > deadline {
            bail!("{scans} scans, {sent} Twists sent: {}", server.log_text());
        }
        let message = next(&mut ws)
            .with_context(|| format!("{scans} scans, {sent} Twists sent: {}", server.log_text()))?;
        if let Some(Message::Binary(bytes)) = message {
            // messageData: opcode 1, subscription id, log time (ns), payload.
            if bytes.first() == Some(&0x01) {
                assert_eq!(u32::from_le_bytes(bytes[1..5].try_into()?), 7);
                let scan = LaserScan::decode(&bytes[13..])?;
                assert_eq!(scan.ranges.len(), 360);
                scans += 1;
            }
        }
        ws.send(Message::binary(data.clone()))?;
        sent += 1;
    }
    let _ = ws.close(None);
    let status = server.wait(Duration::from_secs(60))?;
    anyhow::ensure!(status.success(), "server failed: {}", server.log_text());

    let rows: Vec<TickRow> = read_csv(&out.join("ticks.csv"))?.context("ticks.csv")?;
    let driven = rows
        .iter()
        .filter(|r| r.robot == 1 && (r.cmd_linear_mps, r.cmd_angular_radps) == (0.1, 0.2))
        .count();
    assert!(driven > 0, "robot 1 never took the Twist");
    assert!(
        rows.iter()
            .filter(|r| r.robot == 0)
            .all(|r| (r.cmd_linear_mps, r.cmd_angular_radps) == (0.0, 0.0)),
        "robot 0 has no agent"
    );
    let summary = arena_tests::summary(&out)?;
    assert_eq!(summary.robots[1].rejected(), 0);
    Ok(())
}

/// A lockstep `arena serve --foxglove` whose one client subscribes to every advertised channel
/// before the agents start, then reads nothing: the server's queue for it fills (the server logs
/// it) and drops its oldest messages, and the run goes on — it completes, with the `ticks.csv` of
/// the same run without `--foxglove`.
#[test]
fn a_client_that_stops_reading_does_not_hold_back_a_lockstep_run() -> Result<()> {
    const TICKS: u64 = 4000;
    let dir = tempfile::tempdir()?;
    let mut csvs = Vec::new();
    for foxglove in [true, false] {
        let (zenoh_port, fox_port) = (free_port(), free_port());
        let out = dir.path().join(if foxglove { "foxglove" } else { "plain" });
        let mut serve = Launch::serve()
            .listen(&endpoint(zenoh_port))
            .robots(2)
            .ticks(TICKS)
            .seed(11)
            .out(&out);
        if foxglove {
            serve = serve.arg("--foxglove").arg(format!("127.0.0.1:{fox_port}"));
        }
        let log = dir.path().join(format!("server-{foxglove}.log"));
        let mut server = serve.start(&log)?;
        // Subscribed to everything, then silent: its socket fills, then the server's queue.
        let ws = if foxglove {
            let mut ws = connect(fox_port)?;
            let mut subscriptions = Vec::new();
            let deadline = Instant::now() + Duration::from_secs(20);
            while subscriptions.len() < 9 {
                anyhow::ensure!(Instant::now() < deadline, "advertised: {subscriptions:?}");
                if let Some(Message::Text(text)) = next(&mut ws)? {
                    let json: serde_json::Value = serde_json::from_str(&text)?;
                    if json["op"] == "advertise" {
                        for channel in json["channels"].as_array().context("channels")? {
                            let id = subscriptions.len();
                            subscriptions.push(serde_json::json!(
                                {"id": id, "channelId": channel["id"]}));
                        }
                    }
                }
            }
            ws.send(Message::text(
                serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}).to_string(),
            ))?;
            Some(ws)
        } else {
            None
        };
        let mut agents = (0..2)
            .map(|k| {
                Launch::random_agent(k, 40 + k as u64, &endpoint(zenoh_port))
                    .start(&dir.path().join(format!("agent-{foxglove}-{k}.log")))
            })
            .collect::<Result<Vec<_>>>()?;
        let status = server.wait(Duration::from_secs(240))?;
        anyhow::ensure!(status.success(), "server failed: {}", server.log_text());
        for agent in &mut agents {
            agent.wait(Duration::from_secs(30))?;
        }
        drop(ws);
        let summary = arena_tests::summary(&out)?;
        assert_eq!(summary.status, arena_records::RunStatus::Completed);
        if foxglove {
            let log = server.log_text();
            assert!(
                log.contains("outbox for client") && log.contains("full"),
                "the client's queue never filled, so this tested nothing: {log}"
            );
        }
        csvs.push(std::fs::read(out.join("ticks.csv"))?);
    }
    assert!(
        csvs[0] == csvs[1],
        "ticks.csv differs with a Foxglove client"
    );
    Ok(())
}

/// `tests/foxglove-node`'s client, installed by `npm ci` (.ci/run does it).
fn node_client() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("foxglove-node");
    assert!(
        dir.join("node_modules/@foxglove/ws-protocol").is_dir(),
        "Foxglove's client is not installed: npm ci --prefix tests/foxglove-node (.ci/run does)"
    );
    dir.join("client.mjs")
}

/// `arena run --ros2 --ros2-agent 1 --foxglove 127.0.0.1:P`, 30 lockstep ticks, and Foxglove's
/// own client under Node (`@foxglove/ws-protocol`; schemas parsed with `@foxglove/rosmsg`, CDR
/// read and written with `@foxglove/rosmsg2-serialization`): it decodes `/robot_0/scan` with the
/// advertised schema — each scan `run.mcap`'s, byte for byte — and answers each `/robot_1/odom`
/// with a Twist, which robot 1's rows of `ticks.csv` show, tick by tick.
#[test]
fn foxglove_s_own_client_decodes_the_scans_and_drives_robot_1_in_lockstep() -> Result<()> {
    const TICKS: u64 = 30;
    let client = node_client();
    let dir = tempfile::tempdir()?;
    let fox_port = free_port();
    let run_dir = dir.path().join("run");
    let mut run = driven_from_outside(TICKS, &run_dir)
        .arg("--foxglove")
        .arg(format!("127.0.0.1:{fox_port}"))
        .start(&dir.path().join("run.log"))?;
    let client_dir = dir.path().join("client");
    let mut node = Launch::new("foxglove client", "node")
        .arg(client.display().to_string())
        .args(["drive", "--port", &fox_port.to_string(), "--out"])
        .arg(client_dir.display().to_string())
        .args(["--scans", "20", "--drive-robot", "1", "--commands"])
        .arg(TICKS.to_string())
        .args(["--period-secs", "1", "--timeout-secs", "90"])
        .start(&dir.path().join("client.log"))?;
    let status = node.wait(Duration::from_secs(120))?;
    anyhow::ensure!(status.success(), "client failed: {}", node.log_text());
    let status = run.wait(Duration::from_secs(60))?;
    anyhow::ensure!(status.success(), "arena run failed: {}", run.log_text());

    let recorded = mcap_messages(&run_dir.join("run.mcap"), "/robot_0/scan")?;
    let scans = json_lines(&client_dir.join("scans.jsonl"))?;
    assert!(scans.len() >= 20, "{} scans", scans.len());
    for scan in &scans {
        assert_eq!(scan["frame_id"], "robot_0/base_scan");
        assert_eq!(scan["ranges"], 360);
        let stamp_ns: u64 = scan["stamp_ns"].as_str().context("stamp")?.parse()?;
        let payload = unhex(scan["payload"].as_str().context("payload")?);
        assert_eq!(
            recorded.get(&stamp_ns),
            Some(&payload),
            "the scan of {stamp_ns} ns is run.mcap's"
        );
    }
    assert_driven_by(&run_dir, 1, TICKS, &client_dir.join("commands.jsonl"))
}

/// `--foxglove` on all interfaces is refused, and under the secure profile.
#[test]
fn foxglove_refuses_all_interfaces_and_the_secure_profile() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("run");
    for (args, expected) in [
        (&["--foxglove", "0.0.0.0:8765"][..], "all interfaces"),
        (
            &["--foxglove", "--secure"][..],
            "--foxglove is refused with --secure",
        ),
    ] {
        let result = Launch::run()
            .ticks(5)
            .out(&out)
            .quiet()
            .args(args.iter().copied())
            .output(Duration::from_secs(60))?;
        assert!(!result.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!out.exists(), "no records");
    }
    Ok(())
}
