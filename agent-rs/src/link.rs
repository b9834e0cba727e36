//! The agent's Zenoh client loop: subscribe to robot k's observations, answer each with a
//! `cmd_vel` stamped like the observation it answers, and leave when the server goes away.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys;
use arena_protocol::msg::{Header, Observation, Twist, TwistStamped, Vector3};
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
    /// How long to wait for the server to appear before giving up.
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
}

enum Event {
    Obs(Vec<u8>),
    ServerGone,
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
    #[derive(serde::Deserialize)]
    struct Status {
        state: String,
    }
    serde_json::from_slice::<Status>(status_json)
        .is_ok_and(|s| matches!(s.state.as_str(), "completed" | "stopped" | "failed"))
}

/// Runs `policy` for robot `opts.robot` until the server's liveliness token disappears or its
/// status says the run is over (the server finished or stopped). Waits at most
/// `opts.wait_server` for the server to appear.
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
            if sample.kind() == SampleKind::Delete {
                let _ = token_tx.send(Event::ServerGone);
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot watch the server's token: {e}"))?;
    // The server's last status says the run is over. A client whose router is the server
    // itself never sees the token go (it loses the only node that would tell it), so this is
    // what ends it there.
    let _status_sub = session
        .declare_subscriber(keys::status(prefix))
        .callback(move |sample| {
            if run_is_over(&sample.payload().to_bytes()) {
                let _ = tx.send(Event::ServerGone);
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
    loop {
        let bytes = match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(Event::Obs(bytes)) => bytes,
            Ok(Event::ServerGone) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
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
            twist: Twist {
                linear: Vector3 {
                    x: action.linear_mps,
                    y: 0.0,
                    z: 0.0,
                },
                angular: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: action.angular_radps,
                },
            },
        };
        buf.clear();
        cmd.encode_into(&mut buf);
        put_logged(&cmd_pub, buf.clone());
        stats.decisions += 1;
        last = Some((obs.tick, buf.clone()));
    }
    tracing::info!(
        "robot {robot}: server gone; {} decisions, {} repeats, {} undecodable",
        stats.decisions,
        stats.repeats,
        stats.undecodable
    );
    drop(_token);
    let _ = session.close().wait();
    policy.finish()?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::run_is_over;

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
