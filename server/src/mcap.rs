//! `run.mcap`: the run as a ROS 2 bag (MCAP, profile `ros2`), readable by Foxglove, `ros2 bag`
//! (rosbag2's MCAP storage), the `mcap` Python package and rosbags (docs/design.md §7.6).
//!
//! Per robot k: `/robot_<k>/scan`, `/robot_<k>/odom`, `/robot_<k>/poses` (the three parts of the
//! observation robot k received at the tick) and `/robot_<k>/cmd_vel` (the command that drove
//! it, the very bytes the agent sent); for the whole arena: `/tf` (the ground truth, `arena` →
//! `robot_<k>/base_link`, one `TFMessage` per tick) and `/clock`. Schemas are `ros2msg` texts
//! from [`arena_protocol::schema`], payloads CDR, log and publish time the tick's simulated time
//! in nanoseconds, every channel with the `offered_qos_profiles` metadata rosbag2 (Jazzy)
//! expects.
//!
//! Chunks are zstd-compressed. [`McapRecorder::flush`] ends the open chunk and flushes the file:
//! the server calls it at every records flush, before `ticks.csv` is appended, so a killed
//! server leaves an MCAP file that a streaming reader recovers at least up to the ticks
//! `ticks.csv` holds. [`McapRecorder::finish`] writes the summary and footer.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{
    Clock, Header, LaserScan, Observation, Odometry, PoseArray, Quaternion, TFMessage, Time,
    Transform, TransformStamped, TwistStamped, Vector3,
};
use arena_protocol::schema;
use arena_sim::RobotTruth;
use mcap::records::MessageHeader;

/// The file name in the run directory.
pub const FILE_NAME: &str = "run.mcap";

/// The frame of the ground truth (`/tf`'s parent frame, the frame of `poses`).
pub const ARENA_FRAME: &str = "arena";

/// The QoS profile rosbag2 (Jazzy, metadata version 9) records for a publisher that offers the
/// ROS 2 defaults: keep last 10, reliable, volatile, no deadline, lifespan or lease.
pub const OFFERED_QOS_PROFILES: &str = "- history: keep_last
  depth: 10
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false";

/// The channels of one robot.
struct RobotChannels {
    scan: u16,
    odom: u16,
    poses: u16,
    cmd_vel: u16,
}

/// The writer of `run.mcap`.
pub struct McapRecorder {
    writer: mcap::Writer<BufWriter<File>>,
    robots: Vec<RobotChannels>,
    tf: u16,
    clock: u16,
    /// Child frame of each robot's ground-truth transform (`robot_<k>/base_link`).
    child_frames: Vec<String>,
    /// Scratch buffer for encoding, reused every message.
    buf: Vec<u8>,
}

/// One tick's inputs to [`McapRecorder::record_tick`].
pub struct TickRecord<'a> {
    /// The tick.
    pub tick: u64,
    /// Its simulated time (the observations' stamp).
    pub stamp: Time,
    /// The observation each robot received at the tick.
    pub observations: &'a [Observation],
    /// The bytes of the command that drove each robot, as received (`None`: no command was
    /// received for the tick, a real-time robot that kept its previous one).
    pub commands: &'a [Option<Vec<u8>>],
    /// Each robot's ground truth at the tick.
    pub truth: &'a [RobotTruth],
}

impl McapRecorder {
    /// Creates `dir/run.mcap` for `robot_count` robots, with every schema and channel.
    pub fn create(dir: &Path, robot_count: usize) -> Result<McapRecorder> {
        let path = dir.join(FILE_NAME);
        let file =
            File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            // One thread: the run's own; zstd's workers would compete with the agents.
            .compression_threads(0);
        let mut writer = options
            .create(BufWriter::with_capacity(1 << 20, file))
            .with_context(|| format!("cannot write {}", path.display()))?;
        let metadata = BTreeMap::from([(
            "offered_qos_profiles".to_string(),
            OFFERED_QOS_PROFILES.to_string(),
        )]);
        let mut channel = |topic: &str, type_name: &str| -> Result<u16> {
            let text = schema::ros2msg(type_name)
                .with_context(|| format!("no ros2msg schema for {type_name}"))?;
            let schema_id = writer.add_schema(type_name, "ros2msg", text.as_bytes())?;
            Ok(writer.add_channel(schema_id, topic, "cdr", &metadata)?)
        };
        let mut robots = Vec::with_capacity(robot_count);
        for k in 0..robot_count {
            robots.push(RobotChannels {
                scan: channel(&format!("/robot_{k}/scan"), LaserScan::TYPE_NAME)?,
                odom: channel(&format!("/robot_{k}/odom"), Odometry::TYPE_NAME)?,
                poses: channel(&format!("/robot_{k}/poses"), PoseArray::TYPE_NAME)?,
                cmd_vel: channel(&format!("/robot_{k}/cmd_vel"), TwistStamped::TYPE_NAME)?,
            });
        }
        let tf = channel("/tf", TFMessage::TYPE_NAME)?;
        let clock = channel("/clock", Clock::TYPE_NAME)?;
        Ok(McapRecorder {
            writer,
            robots,
            tf,
            clock,
            child_frames: (0..robot_count)
                .map(|k| format!("robot_{k}/base_link"))
                .collect(),
            buf: Vec::with_capacity(4096),
        })
    }

    /// Writes one tick: each robot's scan, odometry, pose list and command, then `/tf` and
    /// `/clock`, all at the tick's simulated time.
    pub fn record_tick(&mut self, t: &TickRecord) -> Result<()> {
        let time_ns = u64::try_from(t.stamp.as_nanos()).unwrap_or(0);
        // The tick, as the message's sequence number (it wraps after 2³² ticks).
        let sequence = t.tick as u32;
        let header = |channel_id| MessageHeader {
            channel_id,
            sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        for (robot, channels) in self.robots.iter().enumerate() {
            if let Some(obs) = t.observations.get(robot) {
                obs.scan.encode_into(&mut self.buf);
                self.writer
                    .write_to_known_channel(&header(channels.scan), &self.buf)?;
                obs.odom.encode_into(&mut self.buf);
                self.writer
                    .write_to_known_channel(&header(channels.odom), &self.buf)?;
                obs.poses.encode_into(&mut self.buf);
                self.writer
                    .write_to_known_channel(&header(channels.poses), &self.buf)?;
            }
            if let Some(Some(bytes)) = t.commands.get(robot) {
                self.writer
                    .write_to_known_channel(&header(channels.cmd_vel), bytes)?;
            }
        }
        let tf = TFMessage {
            transforms: t
                .truth
                .iter()
                .zip(&self.child_frames)
                .map(|(truth, child)| TransformStamped {
                    header: Header::new(t.stamp, ARENA_FRAME),
                    child_frame_id: child.clone(),
                    transform: Transform {
                        translation: Vector3 {
                            x: truth.pose.x_m,
                            y: truth.pose.y_m,
                            z: 0.0,
                        },
                        rotation: Quaternion::from_yaw(truth.pose.heading_rad),
                    },
                })
                .collect(),
        };
        tf.encode_into(&mut self.buf);
        self.writer
            .write_to_known_channel(&header(self.tf), &self.buf)?;
        Clock { clock: t.stamp }.encode_into(&mut self.buf);
        self.writer
            .write_to_known_channel(&header(self.clock), &self.buf)?;
        Ok(())
    }

    /// Ends the open chunk and flushes the file: everything recorded so far is readable even
    /// if the process dies now.
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush().context("cannot flush run.mcap")
    }

    /// Writes the last chunk, the summary (schemas, channels, statistics, indexes) and the
    /// footer, and syncs the file.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().context("cannot finish run.mcap")?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| e.into_error())
            .context("cannot flush run.mcap")?;
        file.sync_all().context("cannot sync run.mcap")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_sim::{Pose2, World};

    /// A real world's observations and truth for `ticks` ticks, with commands as an agent
    /// would send them.
    fn record(dir: &Path, ticks: u64) -> Vec<(Vec<Observation>, Vec<RobotTruth>)> {
        let mut world = World::new(arena_sim::SimConfig::default()).unwrap();
        let n = world.config().robot_count;
        let period = world.config().period_secs;
        let mut recorder = McapRecorder::create(dir, n).unwrap();
        let mut out = Vec::new();
        for tick in 0..ticks {
            let observations: Vec<Observation> = (0..n)
                .map(|r| crate::observe::observation(&world, r))
                .collect();
            let truth: Vec<RobotTruth> = (0..n).map(|r| *world.truth(r)).collect();
            let stamp = crate::observe::tick_stamp(tick, period);
            let commands: Vec<Option<Vec<u8>>> = (0..n)
                .map(|r| {
                    let mut cmd = TwistStamped {
                        header: Header::new(stamp, format!("robot_{r}")),
                        ..Default::default()
                    };
                    cmd.twist.linear.x = 0.1 * r as f64;
                    // robot 1 sends nothing at odd ticks (a real-time robot keeping its command)
                    (r != 1 || tick % 2 == 0).then(|| cmd.encode())
                })
                .collect();
            recorder
                .record_tick(&TickRecord {
                    tick,
                    stamp,
                    observations: &observations,
                    commands: &commands,
                    truth: &truth,
                })
                .unwrap();
            if tick == 2 {
                recorder.flush().unwrap();
            }
            world.step(&vec![arena_sim::Command::default(); n]).unwrap();
            out.push((observations, truth));
        }
        recorder.finish().unwrap();
        out
    }

    #[test]
    fn reads_back_with_the_mcap_reader() {
        let dir = tempfile::tempdir().unwrap();
        let ticks = 5;
        let expected = record(dir.path(), ticks);
        let bytes = std::fs::read(dir.path().join(FILE_NAME)).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let stats = summary.stats.expect("statistics");
        // 2 robots × (scan, odom, poses) × 5 + cmd_vel 5 + 3 + tf 5 + clock 5
        assert_eq!(stats.message_count, 2 * 3 * 5 + 8 + 5 + 5);
        assert_eq!(stats.channel_count, 10);
        assert!(summary.chunk_indexes.len() >= 2, "the flush ended a chunk");
        let mut counts: BTreeMap<String, u64> = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let m = message.unwrap();
            let ch = &m.channel;
            assert_eq!(ch.message_encoding, "cdr");
            assert_eq!(ch.metadata["offered_qos_profiles"], OFFERED_QOS_PROFILES);
            let schema = ch.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "ros2msg");
            assert_eq!(
                std::str::from_utf8(&schema.data).unwrap(),
                schema::ros2msg(&schema.name).unwrap()
            );
            let tick = u64::from(m.sequence);
            assert_eq!(m.log_time, tick * 1_000_000_000);
            assert_eq!(m.publish_time, m.log_time);
            let (obs, truth) = &expected[tick as usize];
            *counts.entry(ch.topic.clone()).or_default() += 1;
            match ch.topic.as_str() {
                "/robot_0/scan" => assert_eq!(LaserScan::decode(&m.data).unwrap(), obs[0].scan),
                "/robot_1/odom" => assert_eq!(Odometry::decode(&m.data).unwrap(), obs[1].odom),
                "/robot_1/poses" => assert_eq!(PoseArray::decode(&m.data).unwrap(), obs[1].poses),
                "/robot_1/cmd_vel" => {
                    let cmd = TwistStamped::decode(&m.data).unwrap();
                    assert_eq!(cmd.twist.linear.x, 0.1);
                    assert_eq!(cmd.header.stamp, obs[1].header.stamp);
                }
                "/tf" => {
                    let tf = TFMessage::decode(&m.data).unwrap();
                    for (t, truth) in tf.transforms.iter().zip(truth) {
                        let Pose2 {
                            x_m,
                            y_m,
                            heading_rad,
                        } = truth.pose;
                        assert_eq!(t.header.frame_id, ARENA_FRAME);
                        assert_eq!(t.transform.translation.x, x_m);
                        assert_eq!(t.transform.translation.y, y_m);
                        let yaw = t.transform.rotation.yaw_rad();
                        assert!((yaw - heading_rad).abs() < 1e-12, "{yaw} {heading_rad}");
                    }
                    assert_eq!(tf.transforms[1].child_frame_id, "robot_1/base_link");
                }
                "/clock" => {
                    assert_eq!(
                        Clock::decode(&m.data).unwrap().clock.as_nanos() as u64,
                        m.log_time
                    )
                }
                _ => {}
            }
        }
        assert_eq!(counts["/robot_0/cmd_vel"], 5);
        assert_eq!(counts["/robot_1/cmd_vel"], 3);
        assert_eq!(counts["/robot_1/scan"], 5);
        assert_eq!(counts.len(), 10);
    }

    #[test]
    fn a_flushed_file_without_its_end_is_readable_up_to_the_flush() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let world = World::new(arena_sim::SimConfig::default()).unwrap();
        let mut recorder = McapRecorder::create(dir.path(), 2).unwrap();
        let observations: Vec<Observation> = (0..2)
            .map(|r| crate::observe::observation(&world, r))
            .collect();
        let truth: Vec<RobotTruth> = (0..2).map(|r| *world.truth(r)).collect();
        let record = |recorder: &mut McapRecorder, tick| {
            recorder
                .record_tick(&TickRecord {
                    tick,
                    stamp: Time::from_nanos(tick as i64 * 1_000_000_000),
                    observations: &observations,
                    commands: &[None, None],
                    truth: &truth,
                })
                .unwrap();
        };
        for tick in 0..3 {
            record(&mut recorder, tick);
        }
        recorder.flush().unwrap();
        let flushed = std::fs::read(&path).unwrap();
        record(&mut recorder, 3);
        // What a killed process leaves: the bytes of the last flush, no summary, no footer
        // (forget: no drop, which would finish the file).
        std::mem::forget(recorder);
        assert!(!matches!(mcap::Summary::read(&flushed), Ok(Some(_))));
        let mut messages = 0;
        for m in mcap::MessageStream::new(&flushed).unwrap() {
            match m {
                Ok(_) => messages += 1,
                Err(_) => break,
            }
        }
        // 3 ticks × (2 robots × 3 + tf + clock)
        assert_eq!(messages, 3 * 8);
    }
}
