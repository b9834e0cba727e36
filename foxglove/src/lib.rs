//! `--foxglove [HOST:PORT]`: the arena live in the Foxglove app, over Foxglove's WebSocket
//! protocol (subprotocol `foxglove.sdk.v1`, the `foxglove` crate's server): one channel per topic
//! of the ROS 2 mirror ([`Ros2Topic`]), `ros2msg` schemas from `arena-protocol`, CDR payloads —
//! the bytes the ROS 2 graph gets. A client may publish `geometry_msgs/msg/Twist` (or
//! `TwistStamped`, CDR) on `/robot_<k>/cmd_vel` of a robot driven from outside
//! (`--ros2-agent K`): Foxglove's Teleop panel. What it publishes goes to a callback, never
//! decoded here.
//!
//! Logging a message only queues it for each subscribed client (the crate's per-client backlog,
//! oldest dropped when full): a slow client loses messages, it never holds the tick loop back,
//! nor the server's exit (stopping waits a bounded time for the connections to close).

#![warn(missing_docs)]

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _, Result};
use arena_ros2::{CommandType, Ros2Topic};
use foxglove::websocket::{Capability, Client, ClientChannel, ServerListener};
use foxglove::{
    ChannelBuilder, Context, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

/// Where `--foxglove` listens when given no address (Foxglove's usual port, on loopback).
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";

/// Messages each client may have queued before the oldest are dropped.
const CLIENT_BACKLOG: usize = 1024;

/// How long stopping the server waits for the clients' connections to close.
const SHUTDOWN_WAIT: Duration = Duration::from_secs(2);

/// What a Foxglove client sent that the tick loop must see: a command on
/// `/robot_<robot>/cmd_vel` of a robot driven from outside, or such a channel advertised or
/// withdrawn — the same events as the ROS 2 graph's, handled alike by the server.
pub use arena_ros2::Ros2Event as FoxgloveEvent;

/// `HOST:PORT` for `--foxglove`: an IP address and port; all interfaces are refused (as for the
/// viewer), port 0 lets the kernel choose.
pub fn parse_address(address: &str) -> Result<SocketAddr> {
    let addr: SocketAddr = address
        .parse()
        .with_context(|| format!("--foxglove {address}: not IP:PORT (e.g. {DEFAULT_ADDRESS})"))?;
    if addr.ip().is_unspecified() {
        bail!(
            "--foxglove {address}: refusing to listen on all interfaces; give an address of one \
             interface (default {DEFAULT_ADDRESS})"
        );
    }
    Ok(addr)
}

/// The robot of a `/robot_<k>/cmd_vel` topic and the command type of a schema name.
fn command_of(channel: &ClientChannel, driven: &[usize]) -> Option<(usize, CommandType)> {
    let robot: usize = channel
        .topic
        .strip_prefix("/robot_")?
        .strip_suffix("/cmd_vel")?
        .parse()
        .ok()?;
    if !driven.contains(&robot) || channel.encoding != "cdr" {
        return None;
    }
    let ty = CommandType::ALL
        .into_iter()
        .find(|ty| ty.type_name() == channel.schema_name)?;
    Some((robot, ty))
}

struct Listener {
    driven: Vec<usize>,
    on_event: Box<dyn Fn(FoxgloveEvent) + Send + Sync>,
}

impl ServerListener for Listener {
    fn on_message_data(&self, _client: Client, channel: &ClientChannel, payload: &[u8]) {
        if let Some((robot, ty)) = command_of(channel, &self.driven) {
            (self.on_event)(FoxgloveEvent::Command {
                robot,
                ty,
                payload: payload.to_vec(),
            });
        }
    }

    fn on_client_advertise(&self, _client: Client, channel: &ClientChannel) {
        if let Some((robot, _)) = command_of(channel, &self.driven) {
            (self.on_event)(FoxgloveEvent::Agent { robot, alive: true });
        }
    }

    fn on_client_unadvertise(&self, _client: Client, channel: &ClientChannel) {
        if let Some((robot, _)) = command_of(channel, &self.driven) {
            (self.on_event)(FoxgloveEvent::Agent {
                robot,
                alive: false,
            });
        }
    }
}

/// The WebSocket server and its channels; dropping it stops the server.
pub struct FoxgloveLive {
    server: Option<WebSocketServerHandle>,
    /// The channels' context: the server advertises the channels of a live context only.
    _context: Arc<Context>,
    /// One channel per [`Ros2Topic`], by [`Ros2Topic::slot`].
    channels: Vec<Arc<RawChannel>>,
    robot_count: usize,
}

impl FoxgloveLive {
    /// Starts the server on `address` for an arena of `robot_count` robots, with a channel per
    /// topic of the mirror; clients may publish commands for the robots of `driven`, which go
    /// to `on_event` (on the server's threads).
    pub fn start(
        address: SocketAddr,
        robot_count: usize,
        driven: &[usize],
        on_event: impl Fn(FoxgloveEvent) + Send + Sync + 'static,
    ) -> Result<FoxgloveLive> {
        let context = Context::new();
        let mut channels = Vec::with_capacity(Ros2Topic::count(robot_count));
        for topic in Ros2Topic::all(robot_count) {
            let ty = topic.type_name();
            let text = arena_protocol::schema::ros2msg(ty)
                .with_context(|| format!("no ros2msg schema for {ty}"))?;
            let channel = ChannelBuilder::new(topic.name())
                .message_encoding("cdr")
                .schema(Schema::new(ty, "ros2msg", text.into_bytes()))
                .context(&context)
                .build_raw()
                .map_err(|e| {
                    anyhow!("cannot declare the Foxglove channel {}: {e}", topic.name())
                })?;
            channels.push(channel);
        }
        let listener = Listener {
            driven: driven.to_vec(),
            on_event: Box::new(on_event),
        };
        let server = WebSocketServer::new()
            .name("arena")
            .bind(address.ip().to_string(), address.port())
            .context(&context)
            .capabilities([Capability::ClientPublish])
            .supported_encodings(["cdr"])
            .message_backlog_size(CLIENT_BACKLOG)
            .listener(Arc::new(listener))
            .start_blocking()
            .map_err(|e| anyhow!("cannot start the Foxglove server on {address}: {e}"))?;
        Ok(FoxgloveLive {
            server: Some(server),
            _context: context,
            channels,
            robot_count,
        })
    }

    /// The port the server listens on (the one the kernel chose for port 0).
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Logs `payload` (CDR) on `topic`'s channel, for the clients subscribed to it.
    pub fn log(&self, topic: Ros2Topic, payload: &[u8]) {
        if let Some(channel) = self.channels.get(topic.slot(self.robot_count)) {
            channel.log(payload);
        }
    }
}

impl Drop for FoxgloveLive {
    /// Stops the server and waits at most [`SHUTDOWN_WAIT`] for its clients' connections to
    /// close: a client that stopped reading never completes the closing handshake, and must
    /// not keep the arena from exiting (its connection is left to the process's end).
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            let shutdown = server.stop();
            let (done, finished) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                shutdown.wait_blocking();
                let _ = done.send(());
            });
            if finished.recv_timeout(SHUTDOWN_WAIT).is_err() {
                tracing::warn!(
                    "a Foxglove client did not close its connection within {SHUTDOWN_WAIT:?}: \
                     left to the end of the process"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_are_ip_and_port_and_never_all_interfaces() {
        assert_eq!(parse_address(DEFAULT_ADDRESS).unwrap().port(), 8765);
        assert!(parse_address("127.0.0.1:0").is_ok());
        for bad in ["0.0.0.0:8765", "[::]:8765", "localhost:8765", "127.0.0.1"] {
            assert!(parse_address(bad).is_err(), "{bad}");
        }
        let err = parse_address("0.0.0.0:1").unwrap_err().to_string();
        assert!(err.contains("all interfaces"), "{err}");
    }

    #[test]
    fn only_cdr_commands_of_driven_robots_are_taken() {
        let channel = |topic: &str, schema: &str, encoding: &str| ClientChannel {
            id: foxglove::websocket::ClientChannelId::new(1),
            topic: topic.into(),
            encoding: encoding.into(),
            schema_name: schema.into(),
            schema_encoding: None,
            schema: None,
        };
        let twist = "geometry_msgs/msg/Twist";
        assert_eq!(
            command_of(&channel("/robot_1/cmd_vel", twist, "cdr"), &[1]),
            Some((1, CommandType::Twist))
        );
        let stamped = "geometry_msgs/msg/TwistStamped";
        assert_eq!(
            command_of(&channel("/robot_1/cmd_vel", stamped, "cdr"), &[1]),
            Some((1, CommandType::TwistStamped))
        );
        assert_eq!(
            command_of(&channel("/robot_0/cmd_vel", twist, "cdr"), &[1]),
            None
        );
        assert_eq!(
            command_of(&channel("/robot_1/cmd_vel", twist, "json"), &[1]),
            None
        );
        assert_eq!(
            command_of(&channel("/robot_1/odom", twist, "cdr"), &[1]),
            None
        );
    }
}
