//! The agent's Zenoh client loop: subscribe to robot k's observations, answer each with a
//! `cmd_vel` stamped like the observation it answers, and leave when the run is over.
//!
//! # Life cycle, and a lost link
//!
//! 1. Open the session (bounded retries: a client's `open` fails while its router is down) and
//!    wait, within `wait_server`, for the server's liveliness token.
//! 2. Declare, in this order, the observation subscriber, the watchers of the server's token
//!    and status, the publishers, and the agent's own token last: the server re-sends the
//!    current tick when it sees that token, and declarations arrive in order.
//! 3. Answer every observation; a re-sent tick already decided gets the same command again.
//! 4. Leave when the server's status says the run is over (`completed`, `stopped`, `failed`).
//!
//! The server's token going away does **not** end the agent by itself: it is what a broken link
//! looks like too (a dropped TCP connection, or a lease expired while a cable was out). Zenoh
//! re-connects a session to its `connect` endpoints by itself, retrying with `connect/retry`
//! (ours: every 100 ms, doubling up to 1 s) for as long as the session is open, in peer and in
//! client mode alike; on the new transport each side declares its subscribers before its tokens
//! (zenoh 1.10, `hat/peer` `new_transport_unicast_face`), so the server's "token seen: re-send
//! the current tick" holds as on the first attach. The agent therefore waits for the token to
//! come back, for at most `wait_server`, and goes on where it was: the server matches commands
//! to ticks by their stamp, so a command lost in the gap is re-sent when the tick is, and a late
//! or duplicate one changes nothing. Only a server that does not come back within `wait_server`
//! (it was killed, say) ends the agent without a final status.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys;
use arena_protocol::msg::{Header, Observation, Twist, TwistStamped};
use arena_transport::{declare_publisher, put_logged, wait_for_token, ConnectArgs, Role};
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use crate::policy::Policy;

/// How to attach an agent.
#[derive(Clone, Debug)]
pub struct LinkOptions {
    /// The robot this agent drives.
    pub robot: usize,
    /// Zenoh connection flags.
    pub connect: ConnectArgs,
    /// How long to wait for the server to appear before giving up, at the start and again
    /// whenever its token goes away before the run is over.
    pub wait_server: Duration,
}

/// What an agent did, reported when it leaves.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinkStats {
    /// Observations answered with a fresh decision.
    pub decisions: u64,
    /// Re-sent observations of a tick already decided (answered with the same command).
    pub repeats: u64,
    /// Observations that failed to decode (dropped).
    pub undecodable: u64,
    /// Times the server's token went away before the run was over (a lost link, or a lost
    /// server), each waited for.
    pub server_losses: u64,
}

enum Event {
    /// An observation's bytes, not yet decoded.
    Obs(Vec<u8>),
    /// The server's token appeared (`true`) or went away (`false`).
    ServerToken(bool),
    /// The server's status says the run is over.
    RunOver,
}

/// How the loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ending {
    /// The server's status said the run is over.
    RunOver,
    /// The server's token went and did not come back within `wait_server`.
    ServerLost,
}

/// Opens the agent's session, retrying (100 ms, doubling up to 1 s) until `deadline`: a peer's
/// `open` returns at once and retries in the background, but a client's fails at once while its
/// router (possibly the server itself) is not up yet.
fn open_before(connect: &ConnectArgs, deadline: Instant, robot: usize) -> Result<Session> {
    let mut backoff = Duration::from_millis(100);
    let mut attempts = 0u32;
    loop {
        attempts += 1;
        match connect.open(Role::Agent) {
            Ok(session) => return Ok(session),
            Err(e) if Instant::now() + backoff < deadline => {
                if attempts == 1 {
                    tracing::info!("robot {robot}: no router yet ({e:#}); retrying");
                }
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(Duration::from_secs(1));
            }
            Err(e) => {
                return Err(e.context(format!(
                    "robot {robot}: no Zenoh session after {attempts} attempts; \
                     is the server (or its router) up at {:?}?",
                    connect.connect
                )))
            }
        }
    }
}

/// Whether a `<arena>/status` message says the run ended (`completed`, `stopped` or `failed`).
pub fn run_is_over(status_json: &[u8]) -> bool {
    arena_protocol::control::RunState::of_status(status_json).is_some_and(|s| s.is_over())
}

/// Runs `policy` for robot `opts.robot` until the server's status says the run is over (the
/// server finished or stopped), or its liveliness token has been gone for `opts.wait_server`
/// (module docs). Waits at most `opts.wait_server` for the server to appear.
pub fn run(opts: &LinkOptions, policy: &mut dyn Policy) -> Result<LinkStats> {
    let prefix = opts.connect.prefix.as_str();
    let robot = opts.robot;
    let deadline = Instant::now() + opts.wait_server;
    let session = open_before(&opts.connect, deadline, robot)?;
    tracing::info!(
        "robot {robot}: waiting for the server ({})",
        keys::server_token(prefix)
    );
    let left = deadline.saturating_duration_since(Instant::now());
    wait_for_token(&session, &keys::server_token(prefix), left)?;

    let (tx, rx) = mpsc::channel();
    let obs_tx = tx.clone();
    // Subscriber first, token last: the server re-sends the current tick when it sees the
    // token, and declarations arrive in order, so that observation cannot be missed.
    let _obs_sub = session
        .declare_subscriber(keys::obs(prefix, robot))
        .callback(move |sample| {
            let _ = obs_tx.send(Event::Obs(sample.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(|e| anyhow!("cannot subscribe to observations: {e}"))?;
    let token_tx = tx.clone();
    let _server_sub = session
        .liveliness()
        .declare_subscriber(keys::server_token(prefix))
        .callback(move |sample| {
            let alive = sample.kind() == SampleKind::Put;
            let _ = token_tx.send(Event::ServerToken(alive));
        })
        .wait()
        .map_err(|e| anyhow!("cannot watch the server's token: {e}"))?;
    // The server's last status says the run is over: what ends the agent. (A client whose
    // router is the server itself never even sees the token go: it loses the only node that
    // would tell it.)
    let _status_sub = session
        .declare_subscriber(keys::status(prefix))
        .callback(move |sample| {
            if run_is_over(&sample.payload().to_bytes()) {
                let _ = tx.send(Event::RunOver);
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot watch the server's status: {e}"))?;
    let cmd_pub = declare_publisher(&session, keys::cmd_vel(prefix, robot))?;
    let telemetry_pub = declare_publisher(&session, keys::telemetry(prefix, robot))?;
    let _token = session
        .liveliness()
        .declare_token(keys::agent_token(prefix, robot))
        .wait()
        .map_err(|e| anyhow!("cannot declare the agent's token: {e}"))?;
    tracing::info!("robot {robot}: attached");

    let frame_id = format!("robot_{robot}");
    let mut stats = LinkStats::default();
    let mut last: Option<(u64, Vec<u8>)> = None;
    let mut buf = Vec::with_capacity(128);
    let mut lost = LostServer::default();
    let ending = loop {
        let event = match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(event) => Some(event),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => break Ending::ServerLost,
        };
        let bytes = match event {
            Some(Event::Obs(bytes)) => bytes,
            Some(Event::RunOver) => break Ending::RunOver,
            Some(Event::ServerToken(alive)) => {
                lost.token(alive, robot, opts.wait_server);
                continue;
            }
            None if lost.given_up(opts.wait_server) => break Ending::ServerLost,
            None => continue,
        };
        let obs = match Observation::decode(&bytes) {
            Ok(obs) => obs,
            Err(e) => {
                stats.undecodable += 1;
                tracing::warn!("robot {robot}: undecodable observation dropped: {e}");
                continue;
            }
        };
        if let Some((tick, reply)) = &last {
            if *tick == obs.tick {
                stats.repeats += 1;
                put_logged(&cmd_pub, reply.clone());
                continue;
            }
        }
        let decision = match policy.decide(&obs) {
            Ok(decision) => decision,
            Err(e) => {
                let _ = policy.finish();
                return Err(e.context(format!(
                    "robot {robot}: decision at tick {} failed",
                    obs.tick
                )));
            }
        };
        let action = decision.action;
        // Telemetry first: the server records tick n when it has every tick-n command, and
        // messages of one session arrive in order.
        if let Some(telemetry) = decision.telemetry {
            put_logged(&telemetry_pub, telemetry.encode());
        }
        let cmd = TwistStamped {
            header: Header {
                stamp: obs.header.stamp,
                frame_id: frame_id.clone(),
            },
            twist: Twist::planar(action.linear_mps, action.angular_radps),
        };
        buf.clear();
        cmd.encode_into(&mut buf);
        put_logged(&cmd_pub, buf.clone());
        stats.decisions += 1;
        last = Some((obs.tick, buf.clone()));
    };
    stats.server_losses = lost.count;
    let why = match ending {
        Ending::RunOver => "the run is over",
        Ending::ServerLost => "the server is gone",
    };
    tracing::info!(
        "robot {robot}: {why}; {} decisions, {} repeats, {} undecodable, {} server losses",
        stats.decisions,
        stats.repeats,
        stats.undecodable,
        stats.server_losses
    );
    drop(_token);
    let _ = session.close().wait();
    policy.finish()?;
    Ok(stats)
}

/// The server's token while the run is not over: since when it has been gone, if it is.
#[derive(Debug, Default)]
struct LostServer {
    since: Option<Instant>,
    /// How many times it went away.
    count: u64,
}

impl LostServer {
    /// The server's token appeared (`alive`) or went away.
    fn token(&mut self, alive: bool, robot: usize, wait_server: Duration) {
        match (alive, self.since) {
            (false, None) => {
                self.since = Some(Instant::now());
                self.count += 1;
                tracing::warn!(
                    "robot {robot}: lost the server before the run was over; waiting up to \
                     {:.0} s for it to come back",
                    wait_server.as_secs_f64()
                );
            }
            (true, Some(since)) => {
                self.since = None;
                tracing::info!(
                    "robot {robot}: the server is back after {:.1} s; re-attached",
                    since.elapsed().as_secs_f64()
                );
            }
            _ => {}
        }
    }

    /// Whether the server has been gone for longer than `wait_server`.
    fn given_up(&self, wait_server: Duration) -> bool {
        self.since
            .is_some_and(|since| since.elapsed() > wait_server)
    }
}

#[cfg(test)]
mod tests {
    use super::{run_is_over, LostServer};
    use std::time::Duration;

    #[test]
    fn a_lost_server_is_waited_for_and_forgiven_when_it_comes_back() {
        let mut lost = LostServer::default();
        let wait = Duration::from_millis(30);
        assert!(!lost.given_up(Duration::ZERO), "never lost");
        lost.token(false, 0, wait);
        lost.token(false, 0, wait);
        assert_eq!(lost.count, 1, "one loss, however many deletes");
        assert!(!lost.given_up(wait));
        lost.token(true, 0, wait);
        std::thread::sleep(wait * 2);
        assert!(!lost.given_up(wait), "it came back");
        lost.token(false, 0, wait);
        assert_eq!(lost.count, 2);
        std::thread::sleep(wait * 2);
        assert!(lost.given_up(wait));
    }

    #[test]
    fn only_a_final_status_ends_the_link() {
        for state in ["completed", "stopped", "failed"] {
            let json = format!(r#"{{"tick":3,"state":"{state}","waiting_for":[]}}"#);
            assert!(run_is_over(json.as_bytes()), "{state}");
        }
        for json in [
            r#"{"tick":3,"state":"waiting"}"#,
            r#"{"tick":3,"state":"running"}"#,
            r#"{"tick":3,"state":"paused"}"#,
            r#"{"state":7}"#,
            "not json",
            "",
        ] {
            assert!(!run_is_over(json.as_bytes()), "{json}");
        }
    }
}
