//! `--ros2`: the arena on the ROS 2 graph, seen and driven by a node of an independent
//! implementation of rmw_zenoh's conventions — `arena-hiroz-node` (`tests/hiroz-node`, built on
//! the hiroz crate, none of Arena's code; `scripts/build-hiroz-node.sh` builds it) — and what
//! `--ros2` must leave alone.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use arena_tests::{endpoint, free_port, Launch};

use crate::support::{assert_driven_by, driven_from_outside, json_lines, mcap_messages, unhex};

/// The hiroz node's executable: built outside the workspace into `target/hiroz-node/`.
fn hiroz_node() -> PathBuf {
    let release = arena_tests::bin("arena");
    let path = release
        .parent()
        .and_then(Path::parent)
        .expect("target directory")
        .join("hiroz-node/release/arena-hiroz-node");
    assert!(
        path.is_file(),
        "{} is missing: run scripts/build-hiroz-node.sh (scripts/test-ros2.sh does)",
        path.display()
    );
    path
}

/// The hashes of `ros2/tests/rihs01.json` (checked against rosbags by the Python tests).
fn rihs01(type_name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ros2/tests/rihs01.json");
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    table[type_name].as_str().unwrap().to_string()
}

/// `arena run --ros2 --ros-domain-id 7 --ros2-agent 1`, 30 lockstep ticks: robot 0 has an
/// Arena agent, robot 1 is driven by the hiroz node, which first finds the arena through the
/// graph (its node, its topics and their types), then records `/robot_0/scan` and answers each
/// `/robot_1/odom` with a Twist. The scans it got are `run.mcap`'s, byte for byte, with
/// rmw_zenoh's key and attachment; robot 1's rows of `ticks.csv` are its commands, tick by tick.
#[test]
#[ignore = "needs the hiroz node (its own Zenoh build): scripts/test-ros2.sh runs it"]
fn a_hiroz_node_finds_the_arena_receives_its_scans_and_drives_robot_1_in_lockstep() -> Result<()> {
    const TICKS: u64 = 30;
    let dir = tempfile::tempdir()?;
    let port = free_port();
    let run_dir = dir.path().join("run");
    let mut run = driven_from_outside(TICKS, &run_dir)
        .listen(&endpoint(port))
        .args(["--ros-domain-id", "7"])
        .start(&dir.path().join("run.log"))?;
    let hiroz_dir = dir.path().join("hiroz");
    let mut node = Launch::new("hiroz node", hiroz_node())
        .args(["--connect", &endpoint(port), "--domain", "7", "--out"])
        .arg(hiroz_dir.display().to_string())
        .args(["--scans", "20", "--drive-robot", "1", "--commands"])
        .arg(TICKS.to_string())
        .args(["--timeout-secs", "90"])
        .start(&dir.path().join("hiroz.log"))?;
    let status = node.wait(Duration::from_secs(120))?;
    anyhow::ensure!(status.success(), "hiroz node failed: {}", node.log_text());
    let status = run.wait(Duration::from_secs(60))?;
    anyhow::ensure!(status.success(), "arena run failed: {}", run.log_text());

    // The graph, as hiroz sees it.
    let graph: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(hiroz_dir.join("graph.json"))?)?;
    let topics: BTreeMap<String, String> = graph["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t[0].as_str().unwrap().into(), t[1].as_str().unwrap().into()))
        .collect();
    let mut expected = vec![
        ("/tf".to_string(), "tf2_msgs/msg/TFMessage"),
        ("/tf_static".to_string(), "tf2_msgs/msg/TFMessage"),
        ("/clock".to_string(), "rosgraph_msgs/msg/Clock"),
    ];
    for k in 0..2 {
        expected.push((format!("/robot_{k}/scan"), "sensor_msgs/msg/LaserScan"));
        expected.push((format!("/robot_{k}/odom"), "nav_msgs/msg/Odometry"));
        expected.push((format!("/robot_{k}/poses"), "geometry_msgs/msg/PoseArray"));
    }
    for (topic, ty) in &expected {
        assert_eq!(
            topics.get(topic).map(String::as_str),
            Some(*ty),
            "{topics:?}"
        );
    }
    assert!(
        topics.contains_key("/robot_1/cmd_vel"),
        "the arena's cmd_vel subscription: {topics:?}"
    );
    let nodes = graph["nodes"].as_array().unwrap();
    assert!(
        nodes.iter().any(|n| n[0] == "arena" && n[1] == "/"),
        "{nodes:?}"
    );

    // The scans: rmw_zenoh's key, a 33-byte attachment (sequence increasing, one GID), and
    // the bytes of run.mcap's scan of the same stamp.
    let recorded = mcap_messages(&run_dir.join("run.mcap"), "/robot_0/scan")?;
    assert_eq!(recorded.len(), TICKS as usize);
    let key = format!(
        "7/robot_0/scan/sensor_msgs::msg::dds_::LaserScan_/{}",
        rihs01("sensor_msgs/msg/LaserScan")
    );
    let scans = json_lines(&hiroz_dir.join("scans.jsonl"))?;
    assert!(scans.len() >= 20, "{} scans", scans.len());
    let mut last_sequence = 0;
    let mut gid = None;
    for scan in &scans {
        assert_eq!(scan["key"], key.as_str());
        let attachment = unhex(scan["attachment"].as_str().unwrap());
        assert_eq!(attachment.len(), 33);
        assert_eq!(attachment[16], 0x10, "the GID's length, a varint");
        let sequence = i64::from_le_bytes(attachment[..8].try_into()?);
        assert!(
            sequence > last_sequence,
            "sequence {sequence} after {last_sequence}"
        );
        last_sequence = sequence;
        let source_ns = i64::from_le_bytes(attachment[8..16].try_into()?);
        assert!(
            source_ns > 1_600_000_000_000_000_000,
            "a wall-clock time: {source_ns}"
        );
        assert_eq!(
            *gid.get_or_insert(attachment[17..].to_vec()),
            attachment[17..]
        );
        let payload = unhex(scan["payload"].as_str().unwrap());
        let sec = i32::from_le_bytes(payload[4..8].try_into()?);
        let nanosec = u32::from_le_bytes(payload[8..12].try_into()?);
        let stamp_ns = sec as u64 * 1_000_000_000 + u64::from(nanosec);
        assert_eq!(
            recorded.get(&stamp_ns),
            Some(&payload),
            "the scan of {stamp_ns} ns is run.mcap's"
        );
    }

    // Robot 1 drove as the hiroz node said, every tick.
    assert_driven_by(&run_dir, 1, TICKS, &hiroz_dir.join("commands.jsonl"))?;
    assert!(
        !run_dir.join("agent_1.log").exists(),
        "no Arena agent for robot 1"
    );
    Ok(())
}

/// `/tf_static` for a late joiner, without hiroz (so in every test run): `arena serve --ros2
/// --realtime --rate 20`, 120 ticks, no agent; once `/clock` shows tick 10 — `/tf_static` went
/// out with tick 0 only — a subscriber declared as rmw_zenoh declares a transient-local one
/// (zenoh-ext's advanced subscriber, history of 1 with late-publisher detection) gets it, and it
/// is `run.mcap`'s.
#[test]
fn a_late_transient_local_subscriber_gets_tf_static() -> Result<()> {
    use zenoh::Wait;
    use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig};
    let dir = tempfile::tempdir()?;
    let port = free_port();
    let out = dir.path().join("run");
    let mut server = Launch::serve()
        .listen(&endpoint(port))
        .robots(2)
        .ticks(120)
        .realtime(20)
        .out(&out)
        .arg("--ros2")
        .start(&dir.path().join("server.log"))?;
    let session = arena_tests::test_session(port)?;
    let key = |topic: &str, ty: &str| {
        format!(
            "0/{topic}/{}/{}",
            ty.replace("/msg/", "::msg::dds_::") + "_",
            rihs01(ty)
        )
    };
    let clock = session
        .declare_subscriber(key("clock", "rosgraph_msgs/msg/Clock"))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        anyhow::ensure!(
            std::time::Instant::now() < deadline,
            "no /clock at tick 10: {}",
            server.log_text()
        );
        if let Ok(Some(sample)) = clock.recv_timeout(Duration::from_millis(100)) {
            let cdr = sample.payload().to_bytes();
            let sec = i32::from_le_bytes(cdr[4..8].try_into()?);
            if sec >= 10 {
                break;
            }
        }
    }
    let late = session
        .declare_subscriber(key("tf_static", "tf2_msgs/msg/TFMessage"))
        .history(
            HistoryConfig::default()
                .detect_late_publishers()
                .max_samples(1),
        )
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let sample = late
        .recv_timeout(Duration::from_secs(10))
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .context("no /tf_static for a subscriber joining at tick 10")?;
    let payload = sample.payload().to_bytes().into_owned();
    let status = server.wait(Duration::from_secs(60))?;
    anyhow::ensure!(status.success(), "server failed: {}", server.log_text());
    let recorded = mcap_messages(&out.join("run.mcap"), "/tf_static")?;
    assert_eq!(recorded.len(), 1);
    assert_eq!(recorded.values().next(), Some(&payload));
    Ok(())
}

/// A lockstep run with `--ros2` (and nobody on the graph) writes the records of the same run
/// without it, byte for byte: `ticks.csv` and `run.mcap`.
#[test]
fn ros2_leaves_the_records_unchanged() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let mut outs = Vec::new();
    for (name, extra) in [("plain", &[][..]), ("ros2", &["--ros2"][..])] {
        let out = dir.path().join(name);
        let result = Launch::run()
            .robots(2)
            .ticks(40)
            .seed(3)
            .policy("random")
            .out(&out)
            .quiet()
            .args(extra.iter().copied())
            .output(Duration::from_secs(120))?;
        anyhow::ensure!(
            result.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&result.stderr)
        );
        outs.push(out);
    }
    for file in ["ticks.csv", "run.mcap"] {
        assert!(
            std::fs::read(outs[0].join(file))? == std::fs::read(outs[1].join(file))?,
            "{file} differs with --ros2"
        );
    }
    Ok(())
}

/// `--ros2` under the secure profile is refused, with the reason, before any record.
#[test]
fn ros2_is_refused_under_the_secure_profile() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("run");
    for launch in [
        Launch::run().ticks(5).quiet().args(["--secure", "--ros2"]),
        Launch::serve().args(["--secure", "users.txt", "--tls", "tls", "--ros2"]),
    ] {
        let result = launch.out(&out).output(Duration::from_secs(60))?;
        assert!(!result.status.success());
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(
            stderr.contains("--ros2 is refused with --secure"),
            "{stderr}"
        );
        assert!(!out.exists(), "no records");
    }
    Ok(())
}
