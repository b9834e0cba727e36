//! The arena's ROS 2 node, `/arena`, declared on the server's own Zenoh session: a publisher
//! per [`Ros2Topic`] with its liveliness token, and for each robot driven from the graph
//! (`--ros2-agent K`) subscriptions to `/robot_<k>/cmd_vel` (`geometry_msgs/msg/Twist` and
//! `TwistStamped`) and a watch on the graph for that robot's agents (their `cmd_vel`
//! publishers' tokens).
//!
//! What the node receives goes to the callback it was given, as a [`Ros2Event`]: it never
//! decodes or applies a command itself (the tick loop validates it as any other).

use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{Clock, LaserScan, Odometry, PoseArray, TFMessage, Twist, TwistStamped};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

use crate::names::{self, EndpointKind, NodeName, Qos};
use crate::rihs::rihs01;

/// The node's name on the graph (root namespace): `/arena`.
pub const NODE_NAME: &str = "arena";

/// `/tf_static`'s publisher (transient local, reliable) announces its last sequence number at
/// most this often, and only after a new sample (a sporadic heartbeat), so that a reliable
/// transient-local subscriber that missed it asks its cache: rmw_zenoh_cpp's
/// `SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD` and mode, as hiroz reproduces them. A subscriber
/// joining late gets it from the cache by the history query it sends when it is declared.
const STATIC_HEARTBEAT: Duration = Duration::from_millis(500);

/// What `--ros2` is given.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Ros2Config {
    /// The ROS domain (`--ros-domain-id`, `ROS_DOMAIN_ID`'s meaning).
    pub domain_id: u32,
    /// Robots whose commands come from `/robot_<k>/cmd_vel` on the graph (`--ros2-agent K`).
    pub agents: Vec<usize>,
}

/// A topic the arena publishes on the graph: per robot the three parts of its observation,
/// and the arena's `/tf`, `/tf_static` and `/clock` — the channels of `run.mcap` but `cmd_vel`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Ros2Topic {
    /// `/robot_<k>/scan`, `sensor_msgs/msg/LaserScan`.
    Scan(usize),
    /// `/robot_<k>/odom`, `nav_msgs/msg/Odometry`.
    Odom(usize),
    /// `/robot_<k>/poses`, `geometry_msgs/msg/PoseArray`.
    Poses(usize),
    /// `/tf`, `tf2_msgs/msg/TFMessage`: the ground truth.
    Tf,
    /// `/tf_static`, `tf2_msgs/msg/TFMessage`: each robot's fixed frames.
    TfStatic,
    /// `/clock`, `rosgraph_msgs/msg/Clock`: simulated time.
    Clock,
}

impl Ros2Topic {
    /// Every topic of an arena of `robot_count` robots, in [`Ros2Topic::slot`] order.
    pub fn all(robot_count: usize) -> impl Iterator<Item = Ros2Topic> {
        (0..Ros2Topic::count(robot_count)).map(move |s| Ros2Topic::from_slot(s, robot_count))
    }

    /// How many topics an arena of `robot_count` robots publishes.
    pub fn count(robot_count: usize) -> usize {
        3 * robot_count + 3
    }

    /// This topic's index among [`Ros2Topic::all`].
    pub fn slot(self, robot_count: usize) -> usize {
        match self {
            Ros2Topic::Scan(k) => 3 * k,
            Ros2Topic::Odom(k) => 3 * k + 1,
            Ros2Topic::Poses(k) => 3 * k + 2,
            Ros2Topic::Tf => 3 * robot_count,
            Ros2Topic::TfStatic => 3 * robot_count + 1,
            Ros2Topic::Clock => 3 * robot_count + 2,
        }
    }

    /// The topic of index `slot` (the inverse of [`Ros2Topic::slot`]).
    pub fn from_slot(slot: usize, robot_count: usize) -> Ros2Topic {
        let n = 3 * robot_count;
        match slot {
            s if s < n && s % 3 == 0 => Ros2Topic::Scan(s / 3),
            s if s < n && s % 3 == 1 => Ros2Topic::Odom(s / 3),
            s if s < n => Ros2Topic::Poses(s / 3),
            s if s == n => Ros2Topic::Tf,
            s if s == n + 1 => Ros2Topic::TfStatic,
            _ => Ros2Topic::Clock,
        }
    }

    /// The topic's name, as ROS 2 tools show it.
    pub fn name(self) -> String {
        match self {
            Ros2Topic::Scan(k) => format!("/robot_{k}/scan"),
            Ros2Topic::Odom(k) => format!("/robot_{k}/odom"),
            Ros2Topic::Poses(k) => format!("/robot_{k}/poses"),
            Ros2Topic::Tf => "/tf".into(),
            Ros2Topic::TfStatic => "/tf_static".into(),
            Ros2Topic::Clock => "/clock".into(),
        }
    }

    /// Its message type (`pkg/msg/Type`).
    pub fn type_name(self) -> &'static str {
        match self {
            Ros2Topic::Scan(_) => LaserScan::TYPE_NAME,
            Ros2Topic::Odom(_) => Odometry::TYPE_NAME,
            Ros2Topic::Poses(_) => PoseArray::TYPE_NAME,
            Ros2Topic::Tf | Ros2Topic::TfStatic => TFMessage::TYPE_NAME,
            Ros2Topic::Clock => Clock::TYPE_NAME,
        }
    }

    /// The QoS its publisher declares: scans as sensor data (best effort, keep last 5),
    /// `/tf_static` as tf2's static broadcaster (transient local, keep last 1), the rest ROS 2's
    /// default (reliable, keep last 10).
    pub fn qos(self) -> Qos {
        match self {
            Ros2Topic::Scan(_) => Qos::SENSOR_DATA,
            Ros2Topic::TfStatic => Qos::STATIC_TF,
            _ => Qos::DEFAULT,
        }
    }

    /// The robot a per-robot topic belongs to.
    pub fn robot(self) -> Option<usize> {
        match self {
            Ros2Topic::Scan(k) | Ros2Topic::Odom(k) | Ros2Topic::Poses(k) => Some(k),
            _ => None,
        }
    }
}

/// The two types `/robot_<k>/cmd_vel` is taken in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandType {
    /// `geometry_msgs/msg/Twist`: teleop tools, Nav2.
    Twist,
    /// `geometry_msgs/msg/TwistStamped`.
    TwistStamped,
}

impl CommandType {
    /// Both, in the order their subscriptions are declared.
    pub const ALL: [CommandType; 2] = [CommandType::Twist, CommandType::TwistStamped];

    /// The message type.
    pub fn type_name(self) -> &'static str {
        match self {
            CommandType::Twist => Twist::TYPE_NAME,
            CommandType::TwistStamped => TwistStamped::TYPE_NAME,
        }
    }
}

/// What the node hands its callback.
#[derive(Debug)]
pub enum Ros2Event {
    /// A sample on `/robot_<robot>/cmd_vel` of a robot driven from the graph, not decoded.
    Command {
        /// The robot.
        robot: usize,
        /// The type of the subscription it arrived on.
        ty: CommandType,
        /// Its CDR bytes.
        payload: Vec<u8>,
    },
    /// A publisher on `/robot_<robot>/cmd_vel` appeared on the graph (`alive`) or went.
    Agent {
        /// The robot.
        robot: usize,
        /// Whether the publisher's token appeared.
        alive: bool,
    },
}

/// One publisher: plain, or (transient local) with a cache for late subscribers.
enum Sender {
    Plain(Publisher<'static>),
    Cached(AdvancedPublisher<'static>),
}

struct Endpoint {
    sender: Sender,
    gid: [u8; 16],
    /// The last sequence number put (rmw_zenoh's start at 1).
    sequence: AtomicI64,
}

/// The node and everything declared for it; dropping it (or closing the session) takes it off
/// the graph.
pub struct Ros2Node {
    endpoints: Vec<Endpoint>,
    _declared: Vec<Box<dyn std::any::Any + Send>>,
}

impl Ros2Node {
    /// Declares `/arena` on `session` for an arena of `robot_count` robots: the node's token,
    /// every publisher then its token, and for each robot of `config.agents` the `cmd_vel`
    /// subscriptions (each before its token) and the watch on that robot's agents. Samples and
    /// agents go to `on_event`, on Zenoh's threads.
    pub fn declare(
        session: &Session,
        robot_count: usize,
        config: &Ros2Config,
        on_event: impl Fn(Ros2Event) + Send + Sync + 'static,
    ) -> Result<Ros2Node> {
        let on_event: Arc<dyn Fn(Ros2Event) + Send + Sync> = Arc::new(on_event);
        let domain_id = config.domain_id;
        let node = NodeName {
            domain_id,
            zid: session.zid().to_string(),
            id: 0,
            name: NODE_NAME.into(),
        };
        let mut declared: Vec<Box<dyn std::any::Any + Send>> = Vec::new();
        let token = |declared: &mut Vec<Box<dyn std::any::Any + Send>>, key: String| {
            let token = session
                .liveliness()
                .declare_token(key.clone())
                .wait()
                .map_err(|e| anyhow!("cannot declare the ROS 2 token {key}: {e}"))?;
            declared.push(Box::new(token));
            Ok::<(), anyhow::Error>(())
        };
        token(&mut declared, node.token())?;
        let mut next_id = 1;
        let mut endpoints = Vec::with_capacity(Ros2Topic::count(robot_count));
        for topic in Ros2Topic::all(robot_count) {
            let (name, ty, qos) = (topic.name(), topic.type_name(), topic.qos());
            let hash = rihs01(ty).with_context(|| format!("no schema for {ty}"))?;
            let key = names::data_key(domain_id, &name, ty, &hash);
            // A robot driven from the graph must get every observation (its agent waits for
            // them); anything else is for watchers, who never hold the run back.
            let congestion = match topic.robot() {
                Some(k) if config.agents.contains(&k) => CongestionControl::Block,
                _ => CongestionControl::Drop,
            };
            let builder = session
                .declare_publisher(key.clone())
                .congestion_control(congestion)
                .express(true);
            let sender = if qos.durability == names::Durability::TransientLocal {
                Sender::Cached(
                    builder
                        .advanced()
                        .cache(CacheConfig::default().max_samples(qos.depth as usize))
                        .publisher_detection()
                        .sample_miss_detection(
                            MissDetectionConfig::default().sporadic_heartbeat(STATIC_HEARTBEAT),
                        )
                        .wait()
                        .map_err(|e| anyhow!("cannot declare publisher on {key}: {e}"))?,
                )
            } else {
                Sender::Plain(
                    builder
                        .wait()
                        .map_err(|e| anyhow!("cannot declare publisher on {key}: {e}"))?,
                )
            };
            let id = next_id;
            next_id += 1;
            let key = node.endpoint_token(id, EndpointKind::Publisher, &name, ty, &hash, &qos);
            token(&mut declared, key)?;
            endpoints.push(Endpoint {
                sender,
                gid: node.gid(id),
                sequence: AtomicI64::new(0),
            });
        }
        for &robot in &config.agents {
            let topic = format!("/robot_{robot}/cmd_vel");
            for ty in CommandType::ALL {
                let hash = rihs01(ty.type_name()).context("no schema for a command type")?;
                let key = names::data_key(domain_id, &topic, ty.type_name(), &hash);
                let callback = Arc::clone(&on_event);
                let subscriber = session
                    .declare_subscriber(key.clone())
                    .callback(move |sample| {
                        callback(Ros2Event::Command {
                            robot,
                            ty,
                            payload: sample.payload().to_bytes().into_owned(),
                        })
                    })
                    .wait()
                    .map_err(|e| anyhow!("cannot subscribe to {key}: {e}"))?;
                declared.push(Box::new(subscriber));
                let id = next_id;
                next_id += 1;
                let key = node.endpoint_token(
                    id,
                    EndpointKind::Subscription,
                    &topic,
                    ty.type_name(),
                    &hash,
                    &Qos::DEFAULT,
                );
                token(&mut declared, key)?;
            }
        }
        if !config.agents.is_empty() {
            let own = node.zid.clone();
            let agents = config.agents.clone();
            let callback = Arc::clone(&on_event);
            let watch = session
                .liveliness()
                .declare_subscriber(format!("{}/{domain_id}/**", names::ADMIN_SPACE))
                .history(true)
                .callback(move |sample| {
                    let Some(endpoint) =
                        names::parse_endpoint_token(domain_id, sample.key_expr().as_str())
                    else {
                        return;
                    };
                    if endpoint.zid == own || endpoint.kind != EndpointKind::Publisher {
                        return;
                    }
                    let robot = agents
                        .iter()
                        .copied()
                        .find(|k| endpoint.topic == format!("/robot_{k}/cmd_vel"));
                    if let Some(robot) = robot {
                        let alive = sample.kind() == SampleKind::Put;
                        callback(Ros2Event::Agent { robot, alive });
                    }
                })
                .wait()
                .map_err(|e| anyhow!("cannot watch the ROS 2 graph: {e}"))?;
            declared.push(Box::new(watch));
        }
        Ok(Ros2Node {
            endpoints,
            _declared: declared,
        })
    }

    /// Publishes `payload` (CDR, encapsulation header included) on `topic` of an arena of
    /// `robot_count` robots, with rmw_zenoh's attachment (next sequence number, now, the
    /// publisher's GID). A failure is logged, never returned (a viewer's link is its own).
    pub fn put(&self, topic: Ros2Topic, robot_count: usize, payload: Vec<u8>) {
        let Some(endpoint) = self.endpoints.get(topic.slot(robot_count)) else {
            return;
        };
        let sequence = endpoint.sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let now_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
        let attachment = names::attachment(sequence, now_ns, &endpoint.gid).to_vec();
        let sent = match &endpoint.sender {
            Sender::Plain(p) => p.put(payload).attachment(attachment).wait(),
            Sender::Cached(p) => p.put(payload).attachment(attachment).wait(),
        };
        if let Err(e) = sent {
            tracing::warn!("publication on {} failed: {e}", topic.name());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_cover_every_topic_once() {
        for n in [1, 2, 5] {
            let topics: Vec<Ros2Topic> = Ros2Topic::all(n).collect();
            assert_eq!(topics.len(), 3 * n + 3);
            for (slot, topic) in topics.iter().enumerate() {
                assert_eq!(topic.slot(n), slot, "{topic:?}");
            }
            let mut names: Vec<String> = topics.iter().map(|t| t.name()).collect();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), 3 * n + 3);
        }
        assert_eq!(Ros2Topic::Scan(1).name(), "/robot_1/scan");
        assert_eq!(Ros2Topic::Scan(1).qos(), Qos::SENSOR_DATA);
        assert_eq!(Ros2Topic::TfStatic.qos(), Qos::STATIC_TF);
    }
}
