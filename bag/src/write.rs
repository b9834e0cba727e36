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
//! Chunks are zstd-compressed, by a writer thread that owns the file (the tick thread only
//! encodes, into buffers the writer gives back: compression on it cost about 40 % of lockstep
//! ticks/s). The queue to the writer is bounded: when the writer lags
//! `BACKLOG_HANDOFFS` handoffs behind, the tick thread waits for it (nothing is dropped).
//! [`McapRecorder::flush`] waits for the writer to end the open chunk and flush the file
//! ([`McapRecorder::request_flush`] asks for it without waiting, and gives the wait,
//! [`McapFlush`]): the server asks at every records flush and its records' writer appends
//! `ticks.csv` only once it is done, so a killed server leaves an MCAP file that a streaming
//! reader recovers at least up to the ticks `ticks.csv` holds. [`McapRecorder::finish`] writes
//! the summary and footer.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::mpsc;
use std::thread::JoinHandle;

use anyhow::{Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{
    Clock, Header, LaserScan, Observation, Odometry, PoseArray, Quaternion, TFMessage, Time,
    Transform, TransformStamped, TwistStamped, Vector3,
};
use arena_protocol::schema;
use arena_sim::{RobotTruth, SimConfig};
use mcap::records::MessageHeader;

/// The file name in the run directory.
pub const FILE_NAME: &str = "run.mcap";

/// The frame of the ground truth (`/tf`'s parent frame, the frame of `poses`).
pub const ARENA_FRAME: &str = "arena";

/// Name of the metadata record with the arena's geometry (`arena_side_m`, `robot_radius_m`,
/// `period_secs`, `robot_count`, `seed`): what a replay of the bare file needs besides the
/// messages.
pub const ARENA_METADATA: &str = "arena";

/// The `offered_qos_profiles` rosbag2 (Jazzy, metadata version 9) records for a publisher of
/// `topic`: the ROS 2 defaults — keep last 10, reliable, volatile, no deadline, lifespan or
/// lease — except `/tf_static`, whose publishers (tf2's static broadcaster) keep last 1,
/// transient local (a late subscriber still gets the static frames).
pub fn offered_qos_profiles(topic: &str) -> String {
    let (depth, durability) = if topic == "/tf_static" {
        (1, "transient_local")
    } else {
        (10, "volatile")
    };
    let infinite = "\n    sec: 9223372036\n    nsec: 854775807";
    format!(
        "- history: keep_last\n  depth: {depth}\n  reliability: reliable\n  \
         durability: {durability}\n  deadline:{infinite}\n  lifespan:{infinite}\n  \
         liveliness: automatic\n  liveliness_lease_duration:{infinite}\n  \
         avoid_ros_namespace_conventions: false"
    )
}

/// The channels of one robot.
struct RobotChannels {
    scan: u16,
    odom: u16,
    poses: u16,
    cmd_vel: u16,
}

/// Ticks handed to the writer thread at once (one wake-up per batch, not per tick).
const TICKS_PER_HANDOFF: usize = 32;

/// Handoffs the writer thread may lag behind before `record_tick` waits for it.
const BACKLOG_HANDOFFS: usize = 64;

/// One tick's messages, encoded, on their way to the writer thread (and back, emptied, for
/// reuse).
#[derive(Default)]
struct Batch {
    sequence: u32,
    time_ns: u64,
    /// Every message's bytes, one after the other.
    data: Vec<u8>,
    /// Each message's channel and the end of its bytes in `data`.
    parts: Vec<(u16, usize)>,
}

enum Job {
    Ticks(Vec<Batch>),
    /// End the open chunk and flush the file, then answer.
    Flush(mpsc::SyncSender<std::result::Result<(), String>>),
}

/// The writer of `run.mcap`: the tick thread encodes each tick's messages (CDR) and hands them,
/// `TICKS_PER_HANDOFF` ticks at a time, to a writer thread, which owns the file and does the
/// compression and writing, so that zstd is off the lockstep critical path.
pub struct McapRecorder {
    jobs: Option<mpsc::SyncSender<Job>>,
    thread: Option<JoinHandle<Result<()>>>,
    /// Handoffs the writer thread wrote, given back for reuse.
    written: mpsc::Receiver<Vec<Batch>>,
    /// Emptied batches and handoff vectors, ready for the next ticks.
    free_batches: Vec<Batch>,
    free_handoffs: Vec<Vec<Batch>>,
    /// Ticks encoded but not yet handed to the writer thread.
    pending: Vec<Batch>,
    /// The last `/tf` message, written over at each tick.
    tf_message: TFMessage,
    robots: Vec<RobotChannels>,
    tf: u16,
    /// `/tf_static`, written once, with the first tick; `None` once written.
    tf_static: Option<u16>,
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
    /// Creates `dir/run.mcap` for the world `sim` describes, with the [`ARENA_METADATA`]
    /// record, every schema and channel, and starts its writer thread.
    pub fn create(dir: &Path, sim: &SimConfig) -> Result<McapRecorder> {
        let robot_count = sim.robot_count;
        let path = dir.join(FILE_NAME);
        let file =
            File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            // zstd's fastest level: scans of noisy floats compress little better at its
            // default (3), for about twice the time.
            .compression_level(1)
            // zstd's own workers would add threads to the writer's one.
            .compression_threads(0);
        let mut writer = options
            .create(BufWriter::with_capacity(1 << 20, file))
            .with_context(|| format!("cannot write {}", path.display()))?;
        writer.write_metadata(&mcap::records::Metadata {
            name: ARENA_METADATA.to_string(),
            metadata: BTreeMap::from([
                ("arena_side_m".to_string(), sim.arena_side_m.to_string()),
                ("robot_radius_m".to_string(), sim.robot_radius_m.to_string()),
                ("period_secs".to_string(), sim.period_secs.to_string()),
                ("robot_count".to_string(), robot_count.to_string()),
                ("seed".to_string(), sim.seed.to_string()),
            ]),
        })?;
        let mut channel = |topic: &str, type_name: &str| -> Result<u16> {
            let text = schema::ros2msg(type_name)
                .with_context(|| format!("no ros2msg schema for {type_name}"))?;
            let schema_id = writer.add_schema(type_name, "ros2msg", text.as_bytes())?;
            let metadata = BTreeMap::from([(
                "offered_qos_profiles".to_string(),
                offered_qos_profiles(topic),
            )]);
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
        let tf_static = channel("/tf_static", TFMessage::TYPE_NAME)?;
        let clock = channel("/clock", Clock::TYPE_NAME)?;
        let (jobs, queue) = mpsc::sync_channel(BACKLOG_HANDOFFS);
        let (give_back, written) = mpsc::sync_channel(BACKLOG_HANDOFFS + 2);
        let thread = std::thread::Builder::new()
            .name("run.mcap".into())
            .spawn(move || write_jobs(writer, queue, give_back))
            .context("cannot start the run.mcap writer thread")?;
        Ok(McapRecorder {
            jobs: Some(jobs),
            thread: Some(thread),
            written,
            free_batches: Vec::with_capacity(TICKS_PER_HANDOFF * (BACKLOG_HANDOFFS + 3)),
            free_handoffs: Vec::with_capacity(BACKLOG_HANDOFFS + 3),
            pending: Vec::with_capacity(TICKS_PER_HANDOFF),
            tf_message: TFMessage::default(),
            robots,
            tf,
            tf_static: Some(tf_static),
            clock,
            child_frames: child_frames(robot_count),
            buf: Vec::with_capacity(4096),
        })
    }

    /// Records one tick: each robot's scan, odometry, pose list and command, then `/tf` and
    /// `/clock`, all at the tick's simulated time (encoded here, written by the writer thread).
    pub fn record_tick(&mut self, t: &TickRecord) -> Result<()> {
        if self.free_batches.is_empty() {
            while let Ok(mut handoff) = self.written.try_recv() {
                self.free_batches.append(&mut handoff);
                self.free_handoffs.push(handoff);
            }
        }
        let mut batch = self.free_batches.pop().unwrap_or_else(|| Batch {
            data: Vec::with_capacity(8192),
            parts: Vec::with_capacity(4 * self.robots.len() + 3),
            ..Batch::default()
        });
        // The tick, as the messages' sequence number (it wraps after 2³² ticks).
        batch.sequence = t.tick as u32;
        batch.time_ns = u64::try_from(t.stamp.as_nanos()).unwrap_or(0);
        batch.data.clear();
        batch.parts.clear();
        let push = |batch: &mut Batch, channel: u16, bytes: &[u8]| {
            batch.data.extend_from_slice(bytes);
            batch.parts.push((channel, batch.data.len()));
        };
        for (robot, channels) in self.robots.iter().enumerate() {
            if let Some(obs) = t.observations.get(robot) {
                obs.scan.encode_into(&mut self.buf);
                push(&mut batch, channels.scan, &self.buf);
                obs.odom.encode_into(&mut self.buf);
                push(&mut batch, channels.odom, &self.buf);
                obs.poses.encode_into(&mut self.buf);
                push(&mut batch, channels.poses, &self.buf);
            }
            if let Some(Some(bytes)) = t.commands.get(robot) {
                push(&mut batch, channels.cmd_vel, bytes);
            }
        }
        if self.tf_message.transforms.len() == t.truth.len() {
            update_truth_tf(&mut self.tf_message, t.stamp, t.truth);
        } else {
            self.tf_message = truth_tf(t.stamp, t.truth, &self.child_frames);
        }
        self.tf_message.encode_into(&mut self.buf);
        push(&mut batch, self.tf, &self.buf);
        if let Some(channel) = self.tf_static.take() {
            static_frames(t.stamp, t.truth.len()).encode_into(&mut self.buf);
            push(&mut batch, channel, &self.buf);
        }
        Clock { clock: t.stamp }.encode_into(&mut self.buf);
        push(&mut batch, self.clock, &self.buf);
        self.pending.push(batch);
        if self.pending.len() >= TICKS_PER_HANDOFF {
            self.hand_off()?;
        }
        Ok(())
    }

    /// Hands the pending ticks to the writer thread.
    fn hand_off(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let next = self
            .free_handoffs
            .pop()
            .unwrap_or_else(|| Vec::with_capacity(TICKS_PER_HANDOFF));
        let ticks = std::mem::replace(&mut self.pending, next);
        self.send(Job::Ticks(ticks))
    }

    /// Waits until every tick recorded so far is written, ends the open chunk and flushes the
    /// file: all of it is readable even if the process dies now.
    pub fn flush(&mut self) -> Result<()> {
        let flushed = self.request_flush()?;
        match flushed.answer.recv() {
            Ok(result) => result.map_err(anyhow::Error::msg),
            Err(_) => Err(self.stopped()),
        }
    }

    /// Asks the writer thread for [`McapRecorder::flush`]'s work, behind every tick recorded
    /// so far, without waiting for it: [`McapFlush::wait`] does.
    pub fn request_flush(&mut self) -> Result<McapFlush> {
        self.hand_off()?;
        let (reply, answer) = mpsc::sync_channel(1);
        self.send(Job::Flush(reply))?;
        Ok(McapFlush { answer })
    }

    /// Writes what is left, the summary (schemas, channels, statistics, indexes) and the
    /// footer, syncs the file and stops the writer thread.
    pub fn finish(mut self) -> Result<()> {
        self.hand_off()?;
        self.jobs = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(anyhow::anyhow!("the run.mcap writer thread panicked")),
            None => Ok(()),
        }
    }

    fn send(&mut self, job: Job) -> Result<()> {
        let sent = self.jobs.as_ref().map(|jobs| jobs.send(job).is_ok());
        if sent == Some(true) {
            Ok(())
        } else {
            Err(self.stopped())
        }
    }

    /// The writer thread's error, once it has stopped on one.
    fn stopped(&mut self) -> anyhow::Error {
        self.jobs = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => anyhow::anyhow!("the run.mcap writer thread panicked"),
            _ => anyhow::anyhow!("the run.mcap writer has stopped"),
        }
    }
}

/// A flush of `run.mcap` asked for ([`McapRecorder::request_flush`]), to wait for.
pub struct McapFlush {
    answer: mpsc::Receiver<std::result::Result<(), String>>,
}

impl McapFlush {
    /// Waits until the writer thread has written every tick recorded before the request and
    /// flushed the file; its error if it could not.
    pub fn wait(self) -> Result<()> {
        match self.answer.recv() {
            Ok(result) => result.map_err(anyhow::Error::msg),
            Err(_) => Err(anyhow::anyhow!(
                "the run.mcap writer stopped before flushing (its error ends the run)"
            )),
        }
    }
}

/// `robot_<k>/base_link` for each of `robot_count` robots: the child frames of [`truth_tf`].
pub fn child_frames(robot_count: usize) -> Vec<String> {
    (0..robot_count)
        .map(|k| format!("robot_{k}/base_link"))
        .collect()
}

/// The ground truth at `stamp` as `/tf`: one transform per robot, [`ARENA_FRAME`] →
/// `child_frames[k]` (see [`child_frames`]), at the robot's pose.
pub fn truth_tf(stamp: Time, truth: &[RobotTruth], child_frames: &[String]) -> TFMessage {
    let mut tf = TFMessage {
        transforms: child_frames[..truth.len().min(child_frames.len())]
            .iter()
            .map(|child| TransformStamped {
                header: Header::new(stamp, ARENA_FRAME),
                child_frame_id: child.clone(),
                transform: Transform::default(),
            })
            .collect(),
    };
    update_truth_tf(&mut tf, stamp, truth);
    tf
}

/// Writes the ground truth at `stamp` over `tf`, a [`truth_tf`] message of as many robots
/// (its frames kept): what [`truth_tf`] would build, without allocating.
pub fn update_truth_tf(tf: &mut TFMessage, stamp: Time, truth: &[RobotTruth]) {
    for (transform, truth) in tf.transforms.iter_mut().zip(truth) {
        transform.header.stamp = stamp;
        transform.transform.translation.x = truth.pose.x_m;
        transform.transform.translation.y = truth.pose.y_m;
        transform.transform.rotation = Quaternion::from_yaw(truth.pose.heading_rad);
    }
}

/// Each robot's fixed frames, for `/tf_static`: `robot_<k>/base_link` → `robot_<k>/base_scan`
/// (the frame of its scans: the simulated lidar is at the centre of the robot) and →
/// `robot_<k>/base_footprint` (the child frame of its odometry), both the identity.
pub fn static_frames(stamp: Time, robot_count: usize) -> TFMessage {
    let identity = |parent: String, child: String| TransformStamped {
        header: Header::new(stamp, &parent),
        child_frame_id: child,
        transform: Transform {
            translation: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
            rotation: Quaternion::from_yaw(0.0),
        },
    };
    TFMessage {
        transforms: (0..robot_count)
            .flat_map(|k| {
                let base = format!("robot_{k}/base_link");
                [
                    identity(base.clone(), format!("robot_{k}/base_scan")),
                    identity(base, format!("robot_{k}/base_footprint")),
                ]
            })
            .collect(),
    }
}

/// The writer thread: writes every job until the recorder is dropped or finished, then
/// finishes the file. Returns at the first error (the recorder then reports it).
fn write_jobs(
    mut writer: mcap::Writer<BufWriter<File>>,
    jobs: mpsc::Receiver<Job>,
    give_back: mpsc::SyncSender<Vec<Batch>>,
) -> Result<()> {
    for job in jobs {
        match job {
            Job::Ticks(ticks) => {
                for batch in &ticks {
                    let mut start = 0;
                    for &(channel_id, end) in &batch.parts {
                        let header = MessageHeader {
                            channel_id,
                            sequence: batch.sequence,
                            log_time: batch.time_ns,
                            publish_time: batch.time_ns,
                        };
                        writer
                            .write_to_known_channel(&header, &batch.data[start..end])
                            .context("cannot write to run.mcap")?;
                        start = end;
                    }
                }
                // Back to the recorder for reuse; if its return queue is full, it has
                // batches enough and these are freed.
                let _ = give_back.try_send(ticks);
            }
            Job::Flush(reply) => {
                let result = writer
                    .flush()
                    .map_err(|e| format!("cannot flush run.mcap: {e}"));
                // The recorder waits for the answer (it is only gone if it was dropped).
                let _ = reply.send(result.clone());
                result.map_err(anyhow::Error::msg)?;
            }
        }
    }
    writer.finish().context("cannot finish run.mcap")?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| e.into_error())
        .context("cannot flush run.mcap")?;
    file.sync_all().context("cannot sync run.mcap")
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use arena_sim::{Pose2, World};

    /// A real world's observations and truth for `ticks` ticks, with commands as an agent
    /// would send them.
    pub(crate) fn record(dir: &Path, ticks: u64) -> Vec<(Vec<Observation>, Vec<RobotTruth>)> {
        let mut world = World::new(arena_sim::SimConfig::default()).unwrap();
        let n = world.config().robot_count;
        let period = world.config().period_secs;
        let mut recorder = McapRecorder::create(dir, world.config()).unwrap();
        let mut out = Vec::new();
        for tick in 0..ticks {
            let observations: Vec<Observation> = (0..n)
                .map(|r| crate::observe::observation(&world, r, 0, false))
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
    fn qos_profiles_are_rosbag2s_text() {
        // What rosbag2 Jazzy writes for a publisher with the default QoS, to the byte.
        assert_eq!(
            offered_qos_profiles("/robot_0/scan"),
            "- history: keep_last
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
  avoid_ros_namespace_conventions: false"
        );
        let tf_static = offered_qos_profiles("/tf_static");
        assert!(tf_static.contains("depth: 1\n") && tf_static.contains("transient_local"));
    }

    #[test]
    fn reads_back_with_the_mcap_reader() {
        let dir = tempfile::tempdir().unwrap();
        let ticks = 5;
        let expected = record(dir.path(), ticks);
        let bytes = std::fs::read(dir.path().join(FILE_NAME)).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let stats = summary.stats.expect("statistics");
        // 2 robots × (scan, odom, poses) × 5 + cmd_vel 5 + 3 + tf 5 + tf_static 1 + clock 5
        assert_eq!(stats.message_count, 2 * 3 * 5 + 8 + 5 + 1 + 5);
        assert_eq!(stats.channel_count, 11);
        let [index] = &summary.metadata_indexes[..] else {
            panic!("one metadata record: {:?}", summary.metadata_indexes);
        };
        let arena = mcap::read::metadata(&bytes, index).unwrap();
        assert_eq!(arena.name, ARENA_METADATA);
        assert_eq!(arena.metadata["arena_side_m"], "2.5");
        assert_eq!(arena.metadata["robot_count"], "2");
        assert!(summary.chunk_indexes.len() >= 2, "the flush ended a chunk");
        let mut counts: BTreeMap<String, u64> = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let m = message.unwrap();
            let ch = &m.channel;
            assert_eq!(ch.message_encoding, "cdr");
            assert_eq!(
                ch.metadata["offered_qos_profiles"],
                offered_qos_profiles(&ch.topic)
            );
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
                "/tf_static" => {
                    assert_eq!(tick, 0, "written once, with the first tick");
                    let tf = TFMessage::decode(&m.data).unwrap();
                    let frames: Vec<_> = tf
                        .transforms
                        .iter()
                        .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
                        .collect();
                    assert_eq!(frames[0], ("robot_0/base_link", "robot_0/base_scan"));
                    assert_eq!(frames[3], ("robot_1/base_link", "robot_1/base_footprint"));
                    assert_eq!(frames.len(), 4);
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
        assert_eq!(counts.len(), 11);
    }

    #[test]
    fn a_flushed_file_without_its_end_is_readable_up_to_the_flush() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let world = World::new(arena_sim::SimConfig::default()).unwrap();
        let mut recorder =
            McapRecorder::create(dir.path(), &arena_sim::SimConfig::default()).unwrap();
        let observations: Vec<Observation> = (0..2)
            .map(|r| crate::observe::observation(&world, r, 0, false))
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
        // (forget: no drop, which would let the writer thread finish the file).
        std::mem::forget(recorder);
        assert!(!matches!(mcap::Summary::read(&flushed), Ok(Some(_))));
        let mut messages = 0;
        for m in mcap::MessageStream::new(&flushed).unwrap() {
            match m {
                Ok(_) => messages += 1,
                Err(_) => break,
            }
        }
        // 3 ticks × (2 robots × 3 + tf + clock), and /tf_static once
        assert_eq!(messages, 3 * 8 + 1);
    }
}
