//! `arena-hiroz-node`: a ROS 2 node built on hiroz (rmw_zenoh's conventions, no ROS and none of
//! Arena's code) that looks at a running arena the way a ROS 2 user's node would:
//!
//! 1. finds the topics, their types and the nodes through hiroz's graph (liveliness tokens),
//!    and writes what it found to `OUT/graph.json` (each topic: name, ROS type, DDS type);
//! 2. subscribes to `/robot_<scan-robot>/scan` and writes every sample it receives (key
//!    expression, payload and attachment, in hex) to `OUT/scans.jsonl`;
//! 3. with `--drive-robot K`: subscribes to `/robot_<K>/odom` and answers each odometry
//!    message with one `geometry_msgs/msg/Twist` on `/robot_<K>/cmd_vel` (the subscription is
//!    declared before the publisher), whose values are a function of the message's tick
//!    ([`command`]); each command sent goes to `OUT/commands.jsonl`.
//!
//! It exits 0 once it has `--scans` scans and (when driving) has sent `--commands` commands, 1
//! when `--timeout-secs` pass first. Its Zenoh session connects to `--connect` only: peer mode,
//! multicast and gossip scouting off, listening nowhere.

use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use hiroz::context::ZContextBuilder;
use hiroz::qos::{QosProfile, QosReliability};
use hiroz::Builder;
use hiroz_msgs::geometry_msgs::{Twist, Vector3};
use hiroz_msgs::nav_msgs::Odometry;
use hiroz_msgs::sensor_msgs::LaserScan;

#[derive(Parser)]
struct Args {
    /// The arena's Zenoh endpoint (loopback).
    #[arg(long)]
    connect: String,
    /// ROS domain.
    #[arg(long, default_value_t = 0)]
    domain: usize,
    /// Directory for graph.json, scans.jsonl and commands.jsonl.
    #[arg(long)]
    out: PathBuf,
    /// The robot whose scans are recorded.
    #[arg(long, default_value_t = 0)]
    scan_robot: usize,
    /// Scans to receive before exiting.
    #[arg(long, default_value_t = 5)]
    scans: usize,
    /// Drive this robot through `/robot_<K>/cmd_vel`.
    #[arg(long)]
    drive_robot: Option<usize>,
    /// Commands to send before exiting (with --drive-robot).
    #[arg(long, default_value_t = 0)]
    commands: usize,
    /// The arena's tick period, to turn a stamp into a tick.
    #[arg(long, default_value_t = 1.0)]
    period_secs: f64,
    /// Give up after this long.
    #[arg(long, default_value_t = 60.0)]
    timeout_secs: f64,
}

/// The command answering tick `tick`: linear x and angular z, different from tick to tick.
fn command(tick: u64) -> (f64, f64) {
    (
        0.05 + 0.01 * (tick % 5) as f64,
        0.1 * ((tick % 3) as f64 - 1.0),
    )
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The stamp of a CDR message whose first field is a `std_msgs/Header` (after the 4-byte
/// encapsulation header: `int32 sec`, `uint32 nanosec`, little-endian), in nanoseconds.
fn header_stamp_ns(cdr: &[u8]) -> Result<i64> {
    if cdr.len() < 12 || cdr[1] != 1 {
        bail!("not a little-endian CDR message with a header");
    }
    let sec = i32::from_le_bytes(cdr[4..8].try_into()?);
    let nanosec = u32::from_le_bytes(cdr[8..12].try_into()?);
    Ok(i64::from(sec) * 1_000_000_000 + i64::from(nanosec))
}

fn zenoh_config(connect: &str) -> Result<zenoh::Config> {
    let json = serde_json::json!({
        "mode": "peer",
        "connect": { "endpoints": [connect] },
        "listen": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
    });
    zenoh::Config::from_json5(&json.to_string()).map_err(|e| anyhow!("zenoh config: {e}"))
}

fn main() -> Result<()> {
    let args = Args::parse();
    let deadline = Instant::now() + Duration::from_secs_f64(args.timeout_secs);
    std::fs::create_dir_all(&args.out)?;
    let ctx = ZContextBuilder::default()
        .with_domain_id(args.domain)
        .with_zenoh_config(zenoh_config(&args.connect)?)
        .build()
        .map_err(|e| anyhow!("cannot open the context: {e}"))?;
    let node = ctx
        .create_node("arena_probe")
        .build()
        .map_err(|e| anyhow!("cannot create the node: {e}"))?;

    // 1. The graph: wait (bounded) until the scan topic and the arena's node are in it.
    let scan_topic = format!("/robot_{}/scan", args.scan_robot);
    let (topics, nodes) = loop {
        let topics = ctx.graph().get_topic_names_and_types();
        let nodes = ctx.graph().get_node_names();
        let has_scan = topics.iter().any(|(name, _)| *name == scan_topic);
        let has_cmd = args.drive_robot.is_none_or(|k| {
            let cmd = format!("/robot_{k}/cmd_vel");
            topics.iter().any(|(name, _)| *name == cmd)
        });
        if has_scan && has_cmd && nodes.iter().any(|(name, _)| name == "arena") {
            break (topics, nodes);
        }
        if Instant::now() > deadline {
            bail!("the graph never showed {scan_topic} and the node arena: {topics:?}, {nodes:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    // As `ros2 topic list -t` shows them: rmw_zenoh_cpp demangles the DDS names of the graph.
    let mut topics: Vec<(String, String, String)> = topics
        .into_iter()
        .map(|(name, dds)| {
            let ros = hiroz_protocol::format::rmw_zenoh::ros_type_name(&dds);
            (name, ros, dds)
        })
        .collect();
    topics.sort();
    let mut nodes = nodes;
    nodes.sort();
    std::fs::write(
        args.out.join("graph.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "topics": topics, "nodes": nodes }))?,
    )?;

    // 2. and 3. Subscriptions first, then the publisher.
    let sensor = QosProfile {
        reliability: QosReliability::BestEffort,
        ..QosProfile::default()
    };
    let scans = node
        .create_sub::<LaserScan>(&scan_topic)
        .with_qos(sensor)
        .build()
        .map_err(|e| anyhow!("cannot subscribe to {scan_topic}: {e}"))?;
    let drive = match args.drive_robot {
        Some(k) => {
            let odom = node
                .create_sub::<Odometry>(&format!("/robot_{k}/odom"))
                .build()
                .map_err(|e| anyhow!("cannot subscribe to odom: {e}"))?;
            let cmd = node
                .create_pub::<Twist>(&format!("/robot_{k}/cmd_vel"))
                .build()
                .map_err(|e| anyhow!("cannot publish cmd_vel: {e}"))?;
            Some((odom, cmd))
        }
        None => None,
    };
    let mut scan_file = File::create(args.out.join("scans.jsonl"))?;
    let mut command_file = File::create(args.out.join("commands.jsonl"))?;
    let (mut scans_seen, mut commands_sent) = (0, 0);
    let wanted_commands = if drive.is_some() { args.commands } else { 0 };
    while scans_seen < args.scans || commands_sent < wanted_commands {
        if Instant::now() > deadline {
            bail!(
                "timed out with {scans_seen}/{} scans and {commands_sent}/{wanted_commands} \
                 commands",
                args.scans
            );
        }
        if let Some((odom, cmd)) = &drive {
            if let Ok(sample) = odom.recv_serialized_timeout(Duration::from_millis(5)) {
                let stamp_ns = header_stamp_ns(&sample.payload().to_bytes())?;
                let tick = (stamp_ns as f64 / (args.period_secs * 1e9)).round() as u64;
                let (linear_mps, angular_radps) = command(tick);
                cmd.publish(&Twist {
                    linear: Vector3 {
                        x: linear_mps,
                        y: 0.0,
                        z: 0.0,
                    },
                    angular: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: angular_radps,
                    },
                })
                .map_err(|e| anyhow!("cannot publish: {e}"))?;
                commands_sent += 1;
                writeln!(
                    command_file,
                    "{}",
                    serde_json::json!({"tick": tick, "linear_mps": linear_mps,
                                       "angular_radps": angular_radps})
                )?;
            }
        }
        while let Ok(sample) = scans.recv_serialized_timeout(Duration::from_millis(5)) {
            let attachment = sample
                .attachment()
                .map(|a| a.to_bytes().into_owned())
                .unwrap_or_default();
            writeln!(
                scan_file,
                "{}",
                serde_json::json!({
                    "key": sample.key_expr().as_str(),
                    "payload": hex(&sample.payload().to_bytes()),
                    "attachment": hex(&attachment),
                })
            )?;
            scans_seen += 1;
        }
    }
    scan_file.flush().context("scans.jsonl")?;
    command_file.flush().context("commands.jsonl")?;
    println!("{scans_seen} scans, {commands_sent} commands");
    Ok(())
}
