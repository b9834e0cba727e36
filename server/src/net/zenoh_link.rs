//! The production [`Link`]: the server's Zenoh session and every entity declared on it —
//! observation, truth and status publishers, the command and telemetry subscribers, the agents'
//! liveliness tokens, the control queryables and the server's own token.
//!
//! Every callback only forwards an [`Event`] into one channel, which the tick loop drains: no
//! Zenoh callback ever touches the world or the records.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::Duration;

use anyhow::{anyhow, Result};
use arena_foxglove::FoxgloveLive;
use arena_protocol::keys::{self, ControlOp};
use arena_ros2::{Ros2Config, Ros2Event, Ros2Node};
use arena_transport::{declare_publisher, ConnectArgs, Role};
use zenoh::pubsub::Publisher;
use zenoh::query::Query;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use super::link::{ControlQuery, Event, Link, Reply, Topic};
use super::outbox::{Outbox, Publishers};
use crate::config::{ClockMode, ServerConfig};

/// How long closing waits for the outbox to hand its last publications (the final status) to
/// the link: a dead link at the very end of a real-time run does not hold the server longer.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(2);

/// The session and every entity declared on it. Dropping it undeclares them (the server's
/// liveliness token last disappears, which tells agents the run is over).
pub(super) struct ZenohLink {
    /// Every publisher, behind the way this run publishes (directly in lockstep, a conflating
    /// outbox in real time: [`super::outbox`]).
    outbox: Outbox,
    /// Everything the callbacks forward, in arrival order.
    events: Receiver<Event>,
    _declared: Vec<Box<dyn std::any::Any + Send>>,
    pub(super) session: Session,
}

impl ZenohLink {
    /// Opens the server's session and declares everything, the server's token last; with
    /// `ros2`, the arena's ROS 2 node too (on the same session: a ROS 2 user connects to the
    /// arena's endpoint).
    pub(super) fn open(
        config: &ServerConfig,
        connect: &ConnectArgs,
        ros2: Option<&Ros2Config>,
        foxglove: Option<std::net::SocketAddr>,
    ) -> Result<ZenohLink> {
        let prefix = connect.prefix.as_str();
        let robot_count = config.sim.robot_count;
        let session = connect.open(Role::Server)?;
        let (tx, events) = mpsc::channel();
        let mut declared: Vec<Box<dyn std::any::Any + Send>> = Vec::new();

        let obs = (0..robot_count)
            .map(|k| declare_publisher(&session, keys::obs(prefix, k)))
            .collect::<Result<Vec<_>>>()?;
        // What watchers read never holds the run back: a slow viewer loses samples.
        let truth = declare_watch_publisher(&session, keys::truth(prefix))?;
        let truth_obs = if config.run.publish_truth {
            (0..robot_count)
                .map(|k| declare_watch_publisher(&session, keys::truth_obs(prefix, k)))
                .collect::<Result<Vec<_>>>()?
        } else {
            Vec::new()
        };
        let status = declare_publisher(&session, keys::status(prefix))?;

        let cmd_tx = tx.clone();
        let owned_prefix = prefix.to_string();
        let sub = session
            .declare_subscriber(keys::cmd_vel_all(prefix))
            .callback(move |sample| {
                let event = match keys::robot_of(&owned_prefix, sample.key_expr().as_str()) {
                    Some(robot) if robot < robot_count => Event::Cmd {
                        robot,
                        payload: sample.payload().to_bytes().into_owned(),
                    },
                    _ => Event::UnknownRobot,
                };
                let _ = cmd_tx.send(event);
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe to commands: {e}"))?;
        declared.push(Box::new(sub));

        let telemetry_tx = tx.clone();
        let owned_prefix = prefix.to_string();
        let sub = session
            .declare_subscriber(keys::telemetry_all(prefix))
            .callback(move |sample| {
                if let Some(robot) = keys::robot_of(&owned_prefix, sample.key_expr().as_str()) {
                    if robot < robot_count {
                        let payload = sample.payload().to_bytes().into_owned();
                        let _ = telemetry_tx.send(Event::Telemetry { robot, payload });
                    }
                }
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe to telemetry: {e}"))?;
        declared.push(Box::new(sub));

        let token_tx = tx.clone();
        let owned_prefix = prefix.to_string();
        let tokens = session
            .liveliness()
            .declare_subscriber(keys::agent_token_all(prefix))
            .history(true)
            .callback(move |sample| {
                if let Some(robot) = keys::robot_of(&owned_prefix, sample.key_expr().as_str()) {
                    let alive = sample.kind() == SampleKind::Put;
                    let _ = token_tx.send(Event::Token { robot, alive });
                }
            })
            .wait()
            .map_err(|e| anyhow!("cannot watch agent tokens: {e}"))?;
        declared.push(Box::new(tokens));

        for op in ControlOp::ALL {
            let control_tx: Sender<Event> = tx.clone();
            let queryable = session
                .declare_queryable(keys::control(prefix, op))
                .callback(move |query| {
                    let payload = query
                        .payload()
                        .map(|p| p.to_bytes().into_owned())
                        .unwrap_or_default();
                    let query = ControlQuery::new(payload, move |reply| answer(op, query, reply));
                    let _ = control_tx.send(Event::Control(op, query));
                })
                .wait()
                .map_err(|e| anyhow!("cannot declare control queryable: {e}"))?;
            declared.push(Box::new(queryable));
        }
        // Robots whose commands come from outside, from the graph or a Foxglove client.
        let driven: Vec<usize> = ros2.map_or_else(Vec::new, |r| r.agents.clone());
        let ros2 = match ros2 {
            Some(ros2) => {
                let ros2_tx = tx.clone();
                let node = Ros2Node::declare(&session, robot_count, ros2, move |event| {
                    let _ = ros2_tx.send(external_event(event));
                })?;
                tracing::info!(
                    "on the ROS 2 graph as /{} (domain {})",
                    arena_ros2::node::NODE_NAME,
                    ros2.domain_id
                );
                Some(node)
            }
            None => None,
        };
        let foxglove = match foxglove {
            Some(address) => {
                let fox_tx = tx.clone();
                let live = FoxgloveLive::start(address, robot_count, &driven, move |event| {
                    let _ = fox_tx.send(external_event(event));
                })?;
                tracing::info!("foxglove: ws://{}:{}", address.ip(), live.port());
                Some(live)
            }
            None => None,
        };
        let token = session
            .liveliness()
            .declare_token(keys::server_token(prefix))
            .wait()
            .map_err(|e| anyhow!("cannot declare the server's liveliness token: {e}"))?;
        declared.push(Box::new(token));
        let publishers = Publishers {
            obs,
            truth_obs,
            truth,
            status,
            ros2,
            foxglove,
        };
        let conflate = config.run.clock == ClockMode::Realtime;
        Ok(ZenohLink {
            outbox: Outbox::new(publishers, conflate),
            events,
            _declared: declared,
            session,
        })
    }
}

impl Link for ZenohLink {
    /// Through the outbox: directly in lockstep, by its thread in real time.
    fn put(&mut self, topic: Topic, payload: Vec<u8>) {
        self.outbox.put(topic, payload);
    }

    fn next_event(&mut self, timeout: Duration) -> Option<Event> {
        match self.events.recv_timeout(timeout) {
            Ok(event) => Some(event),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => {
                std::thread::sleep(timeout);
                None
            }
        }
    }

    /// Through the outbox too (docs/design.md §4.7): in real time its thread sends the reply,
    /// so that a querier behind a dead link cannot stop the loop.
    fn answer(&mut self, query: ControlQuery, reply: Reply) {
        self.outbox.reply(Box::new(move || query.answer(reply)));
    }

    fn superseded(&self) -> Option<u64> {
        self.outbox.superseded()
    }

    /// Sends what the outbox still holds and undeclares the publishers, then closes the
    /// session (which undeclares the rest, the server's token included).
    fn close(self: Box<Self>) {
        let link = *self;
        link.outbox.close(DRAIN_TIMEOUT);
        let _ = link.session.close().wait();
    }
}

/// Answers a control query on the calling thread; dropping the query afterwards sends Zenoh's
/// final response, on this thread too.
fn answer(op: ControlOp, query: Query, reply: Reply) {
    let sent = match reply {
        Ok(reply) => query.reply(query.key_expr().clone(), reply).wait(),
        Err(message) => query.reply_err(message).wait(),
    };
    if let Err(e) = sent {
        tracing::warn!("cannot answer control/{}: {e}", op.as_str());
    }
    drop(query);
}

/// A publisher for watchers (viewers, recorders): dropped rather than blocking when a
/// subscriber cannot keep up, so that no watcher can slow the run.
fn declare_watch_publisher(session: &Session, key: String) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .wait()
        .map_err(|e| anyhow!("cannot declare publisher on {key}: {e}"))
}

/// The loop's event for a command or an agent from outside Arena: the ROS 2 graph or a Foxglove
/// client (the same events, handled alike).
fn external_event(event: Ros2Event) -> Event {
    match event {
        Ros2Event::Command { robot, ty, payload } => Event::Ros2Cmd { robot, ty, payload },
        Ros2Event::Agent { robot, alive } => Event::Ros2Agent { robot, alive },
    }
}
