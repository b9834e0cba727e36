//! Zenoh sessions from [`ConnectArgs`] (feature `zenoh`): the layered configuration, its
//! safety rules, and the helpers every process uses to publish and to wait.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use zenoh::qos::CongestionControl;
use zenoh::{Config, Session, Wait};

use crate::{ConnectArgs, Mode, Role, DEFAULT_ENDPOINT};

impl ConnectArgs {
    /// Builds the Zenoh configuration for a process of `role`.
    pub fn to_config(&self, role: Role) -> Result<Config> {
        arena_protocol::keys::validate_prefix(&self.prefix)
            .map_err(|e| anyhow!("invalid --prefix {:?}: {e}", self.prefix))?;
        let pristine = Config::default();
        let mut config = match &self.zenoh_config {
            Some(path) => Config::from_file(path)
                .map_err(|e| anyhow!("cannot load Zenoh config {}: {e}", path.display()))?,
            None => Config::default(),
        };
        let unchanged =
            |config: &Config, key: &str| config.get_json(key).ok() == pristine.get_json(key).ok();
        if let Some(mode) = self.mode {
            insert(&mut config, "mode", &json_string(mode.as_str()))?;
        }
        let (default_listen, default_connect): (&[&str], &[&str]) = match role {
            // A server that is a client of a router (`--mode client`) reaches its agents
            // through it: it listens nowhere unless told.
            Role::Server if self.mode == Some(Mode::Client) => (&[], &[]),
            Role::Server => (&[DEFAULT_ENDPOINT], &[]),
            Role::Agent => (&[], &[DEFAULT_ENDPOINT]),
        };
        let listen = endpoints(&self.listen, default_listen);
        let connect = endpoints(&self.connect, default_connect);
        if !self.listen.is_empty() || unchanged(&config, "listen/endpoints") {
            insert(&mut config, "listen/endpoints", &json_list(&listen))?;
        }
        if !self.connect.is_empty() || unchanged(&config, "connect/endpoints") {
            insert(&mut config, "connect/endpoints", &json_list(&connect))?;
        }
        if role == Role::Agent && unchanged(&config, "connect/retry") {
            // An agent started before its server should notice the server within a second.
            insert(
                &mut config,
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
            )?;
        }
        if unchanged(&config, "transport/unicast/lowlatency") {
            insert(&mut config, "transport/unicast/lowlatency", "true")?;
            insert(&mut config, "transport/unicast/qos/enabled", "false")?;
        }
        if unchanged(&config, "scouting/gossip/enabled") {
            insert(&mut config, "scouting/gossip/enabled", "false")?;
        }
        for item in &self.cfg {
            let (key, value) = item
                .split_once(':')
                .ok_or_else(|| anyhow!("--cfg expects KEY:VALUE, got {item:?}"))?;
            insert(&mut config, key, value)?;
        }
        // The safety rules come last so that no layer can undo them.
        insert(&mut config, "scouting/multicast/enabled", "false")?;
        check_no_wildcard_listen(&config)?;
        Ok(config)
    }

    /// Opens a session of `role` with [`ConnectArgs::to_config`].
    pub fn open(&self, role: Role) -> Result<Session> {
        let config = self.to_config(role)?;
        zenoh::open(config)
            .wait()
            .map_err(|e| anyhow!("cannot open Zenoh session: {e}"))
    }
}

fn endpoints(given: &[String], default: &[&str]) -> Vec<String> {
    if given.is_empty() {
        default.iter().map(|s| s.to_string()).collect()
    } else {
        given.to_vec()
    }
}

fn insert(config: &mut Config, key: &str, value: &str) -> Result<()> {
    config
        .insert_json5(key, value)
        .map_err(|e| anyhow!("invalid Zenoh config {key} = {value}: {e}"))
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

fn json_list(items: &[String]) -> String {
    serde_json::Value::from(items.to_vec()).to_string()
}

/// Refuses to listen on all interfaces: `0.0.0.0`, `[::]`, or zenoh's own default.
fn check_no_wildcard_listen(config: &Config) -> Result<()> {
    let json = config
        .get_json("listen/endpoints")
        .map_err(|e| anyhow!("cannot read listen/endpoints: {e}"))?;
    for bad in ["0.0.0.0", "[::]", "//:"] {
        if json.contains(bad) {
            bail!(
                "refusing to listen on all interfaces ({json}): give explicit addresses, \
                 e.g. --listen {DEFAULT_ENDPOINT}"
            );
        }
    }
    Ok(())
}

/// Declares a publisher with the settings lockstep needs: `CongestionControl::Block` (a dropped
/// message would stall the lockstep loop) and `express` (no batching delay).
pub fn declare_publisher(
    session: &Session,
    key: String,
) -> Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("cannot declare publisher on {key}: {e}"))
}

/// Puts `payload` on `publisher`, logging (not returning) a failure: a lost publication is the
/// receiver's to detect (lockstep waits, then re-sends), never a reason to stop a loop.
pub fn put_logged(publisher: &zenoh::pubsub::Publisher<'_>, payload: Vec<u8>) {
    if let Err(e) = publisher.put(payload).wait() {
        tracing::warn!("publication on {} failed: {e}", publisher.key_expr());
    }
}

/// Waits until a liveliness token matching `key` is alive, for at most `timeout`, logging every
/// few seconds what it waits for. Returns an error naming the key when the time is up.
pub fn wait_for_token(session: &Session, key: &str, timeout: Duration) -> Result<()> {
    let start = Instant::now();
    let mut next_report = Duration::from_secs(2);
    loop {
        let replies = session
            .liveliness()
            .get(key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| anyhow!("liveliness query on {key} failed: {e}"))?;
        let mut alive = false;
        while let Ok(reply) = replies.recv() {
            if reply.result().is_ok() {
                alive = true;
            }
        }
        if alive {
            return Ok(());
        }
        let waited = start.elapsed();
        if waited >= timeout {
            bail!(
                "gave up after {:.1} s waiting for {key}",
                waited.as_secs_f64()
            );
        }
        if waited >= next_report {
            tracing::info!("still waiting for {key} ({:.0} s)", waited.as_secs_f64());
            next_report += Duration::from_secs(5);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The endpoint that the listen endpoint `requested` of `session` became: `requested` itself
/// when it names a port, else the locator Zenoh bound for it (`tcp/127.0.0.1:0` →
/// `tcp/127.0.0.1:41234`, the port the kernel gave). Listening on port 0 and reading the port
/// back leaves no moment where another process could take it, as picking a free port first
/// would.
pub fn bound_endpoint(session: &Session, requested: &str) -> Result<String> {
    let locators = listening_locators(session);
    pick_bound(requested, &locators).ok_or_else(|| {
        anyhow!("cannot tell which of the session's locators {locators:?} {requested} became")
    })
}

/// Where `session` listens (Zenoh's locators, ports resolved), e.g. `["tcp/127.0.0.1:7447"]`.
pub fn listening_locators(session: &Session) -> Vec<String> {
    session
        .info()
        .locators()
        .wait()
        .iter()
        .map(|l| l.to_string())
        .collect()
}

/// `(protocol, host, port)` of an endpoint or locator such as `tcp/127.0.0.1:7447?x#y`.
fn split_endpoint(endpoint: &str) -> Option<(&str, &str, &str)> {
    let (protocol, rest) = endpoint.split_once('/')?;
    let address = rest.split(['?', '#']).next()?;
    let (host, port) = address.rsplit_once(':')?;
    Some((protocol, host, port))
}

/// [`bound_endpoint`] on a list of locators.
fn pick_bound(requested: &str, locators: &[String]) -> Option<String> {
    let (protocol, host, port) = split_endpoint(requested)?;
    if port != "0" {
        return Some(requested.to_string());
    }
    locators.iter().find_map(|locator| {
        let (p, h, bound_port) = split_endpoint(locator)?;
        (p == protocol && h == host && bound_port != "0").then(|| format!("{p}/{h}:{bound_port}"))
    })
}

/// Reads a `.with_context` friendly error from a Zenoh result.
pub fn zerr<T>(result: zenoh::Result<T>, what: &str) -> Result<T> {
    result
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| what.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn server_defaults_are_loopback_without_multicast() {
        let config = ConnectArgs::loopback(Role::Server, DEFAULT_ENDPOINT)
            .to_config(Role::Server)
            .unwrap();
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
        assert!(config
            .get_json("listen/endpoints")
            .unwrap()
            .contains("127.0.0.1:7447"));
        assert_eq!(
            config.get_json("transport/unicast/lowlatency").unwrap(),
            "true"
        );
    }

    #[test]
    fn agent_defaults_listen_nowhere() {
        let config = ConnectArgs::default().to_config(Role::Agent);
        // The empty prefix is invalid: defaults come from clap, so build them explicitly.
        assert!(config.is_err());
        let args = ConnectArgs::loopback(Role::Agent, DEFAULT_ENDPOINT);
        let config = args.to_config(Role::Agent).unwrap();
        assert!(config
            .get_json("connect/endpoints")
            .unwrap()
            .contains("127.0.0.1:7447"));
        assert!(!config.get_json("listen/endpoints").unwrap().contains("tcp"));
    }

    #[test]
    fn the_bound_endpoint_is_the_locator_of_the_requested_host() {
        let locators = [
            "tcp/192.0.2.10:40001".to_string(),
            "tcp/127.0.0.1:40002".to_string(),
            "tcp/[::1]:40003?iface=lo".to_string(),
        ];
        let pick = |requested: &str| pick_bound(requested, &locators);
        assert_eq!(
            pick("tcp/127.0.0.1:0").as_deref(),
            Some("tcp/127.0.0.1:40002")
        );
        assert_eq!(pick("tcp/[::1]:0").as_deref(), Some("tcp/[::1]:40003"));
        assert_eq!(
            pick("tcp/192.0.2.10:0#x").as_deref(),
            Some("tcp/192.0.2.10:40001")
        );
        // A given port is kept as written.
        assert_eq!(
            pick("tcp/127.0.0.1:7447").as_deref(),
            Some("tcp/127.0.0.1:7447")
        );
        assert_eq!(pick("tcp/127.0.0.2:0"), None);
        assert_eq!(pick("udp/127.0.0.1:0"), None);
        assert_eq!(pick("nonsense"), None);
    }

    #[test]
    fn a_listener_on_port_0_reports_the_port_the_kernel_gave_it() {
        let requested = "tcp/127.0.0.1:0";
        let open = || ConnectArgs::loopback(Role::Server, requested).open(Role::Server);
        let (a, b) = (open().unwrap(), open().unwrap());
        let (ea, eb) = (
            bound_endpoint(&a, requested).unwrap(),
            bound_endpoint(&b, requested).unwrap(),
        );
        assert_ne!(ea, eb, "two listeners, two ports");
        for endpoint in [&ea, &eb] {
            let (_, host, port) = split_endpoint(endpoint).unwrap();
            assert_eq!(host, "127.0.0.1");
            let port: u16 = port.parse().unwrap();
            assert_ne!(port, 0);
            // Zenoh really listens there: a connection is accepted, and the port is taken.
            std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
            assert!(
                std::net::TcpListener::bind(("127.0.0.1", port)).is_err(),
                "{endpoint} is not bound"
            );
        }
        let _ = a.close().wait();
        let _ = b.close().wait();
    }

    #[test]
    fn wildcard_listen_is_refused() {
        let mut args = ConnectArgs::loopback(Role::Server, DEFAULT_ENDPOINT);
        args.listen = vec!["tcp/0.0.0.0:7447".into()];
        assert!(args.to_config(Role::Server).is_err());
        args.listen = vec!["tcp/[::]:7447".into()];
        assert!(args.to_config(Role::Server).is_err());
    }

    #[test]
    fn cfg_cannot_enable_multicast() {
        let mut args = ConnectArgs::loopback(Role::Server, DEFAULT_ENDPOINT);
        args.cfg = vec!["scouting/multicast/enabled:true".into()];
        let config = args.to_config(Role::Server).unwrap();
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
    }

    #[test]
    fn every_key_builder_makes_a_valid_zenoh_key_expression() {
        use arena_protocol::keys::{self, ControlOp};
        let p = keys::DEFAULT_PREFIX;
        let mut all = vec![
            keys::obs(p, 3),
            keys::cmd_vel(p, 3),
            keys::telemetry(p, 3),
            keys::agent_token(p, 3),
            keys::truth(p),
            keys::status(p),
            keys::server_token(p),
            keys::cmd_vel_all(p),
            keys::agent_token_all(p),
            keys::telemetry_all(p),
            keys::control_all(p),
        ];
        all.extend(ControlOp::ALL.iter().map(|&op| keys::control(p, op)));
        for key in all {
            zenoh::key_expr::KeyExpr::try_from(key.clone())
                .unwrap_or_else(|e| panic!("{key} is not a valid key expression: {e}"));
        }
        let all = zenoh::key_expr::KeyExpr::try_from(keys::cmd_vel_all(p)).unwrap();
        let one = zenoh::key_expr::KeyExpr::try_from(keys::cmd_vel(p, 12)).unwrap();
        assert!(all.intersects(&one));
    }

    #[test]
    fn cli_args_round_trip() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            connect: ConnectArgs,
        }
        let mut args = ConnectArgs::loopback(Role::Agent, "tcp/127.0.0.1:9000");
        args.mode = Some(Mode::Client);
        let mut argv = vec!["x".to_string()];
        argv.extend(args.to_cli_args());
        let parsed = Cli::parse_from(argv).connect;
        assert_eq!(parsed.connect, args.connect);
        assert_eq!(parsed.mode, Some(Mode::Client));
        assert_eq!(parsed.prefix, "arena");
    }
}
