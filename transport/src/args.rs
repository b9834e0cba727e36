//! The connection flags of every Arena process ([`ConnectArgs`]): plain data, no Zenoh, so
//! that what only declares or forwards the flags (the agent's option schema, the Python
//! module's) builds without a Zenoh session stack.

use std::path::PathBuf;

/// Default endpoint the server listens on and agents connect to.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Port 0 on loopback: the kernel picks a free port as Zenoh binds it, so nothing can take it
/// in between (`arena run` without `--listen`, runs side by side, the benches);
/// [`bound_endpoint`] then tells the port it got.
pub const LOOPBACK_ANY_PORT: &str = "tcp/127.0.0.1:0";

/// Zenoh session mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Peer-to-peer (default): lowest latency.
    Peer,
    /// Client of a router (`zenohd`, or an Arena server in router mode).
    Client,
    /// Router: other processes may connect in client mode.
    Router,
}

impl Mode {
    /// Zenoh's name of the mode.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// What a process does on the network, which decides its default endpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Listens on [`DEFAULT_ENDPOINT`] unless told otherwise (nowhere with `--mode client`).
    Server,
    /// Connects to [`DEFAULT_ENDPOINT`] unless told otherwise and listens nowhere.
    Agent,
}

/// Connection flags shared by `arena`, `arena-agent` and the Python agent (whose parser is built
/// from the agent's option schema, `arena_agent_rs::options`). Serialised by their long names
/// (underscores) into `agent.json`'s options.
#[derive(Clone, Debug, Default, clap::Args, serde::Serialize)]
pub struct ConnectArgs {
    /// Zenoh mode.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint to listen on (repeatable), e.g. `tcp/127.0.0.1:7447`; port 0 lets the kernel
    /// pick a free one (the server logs `listening on …`). Default: `arena serve` listens on
    /// tcp/127.0.0.1:7447 (nowhere with `--mode client`), `arena run` on tcp/127.0.0.1:0, an
    /// agent nowhere.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint to connect to (repeatable). Default: an agent connects to tcp/127.0.0.1:7447.
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file, applied before the flags.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Extra Zenoh configuration as `KEY:JSON5_VALUE` (repeatable), applied last.
    #[arg(long = "cfg", value_name = "KEY:VALUE")]
    pub cfg: Vec<String>,
    /// Key prefix of the arena (several arenas can share one Zenoh network).
    #[arg(long, default_value = arena_protocol::keys::DEFAULT_PREFIX)]
    pub prefix: String,
}

impl ConnectArgs {
    /// Arguments for a process of `role` that talks to `endpoint` (listens on it for a server,
    /// connects to it for an agent).
    pub fn loopback(role: Role, endpoint: &str) -> Self {
        let mut args = ConnectArgs {
            prefix: arena_protocol::keys::DEFAULT_PREFIX.to_string(),
            ..ConnectArgs::default()
        };
        match role {
            Role::Server => args.listen.push(endpoint.to_string()),
            Role::Agent => args.connect.push(endpoint.to_string()),
        }
        args
    }

    /// The flags as command-line arguments, to hand them to a child process.
    pub fn to_cli_args(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(mode) = self.mode {
            out.extend(["--mode".to_string(), mode.as_str().to_string()]);
        }
        for e in &self.listen {
            out.extend(["--listen".to_string(), e.clone()]);
        }
        for e in &self.connect {
            out.extend(["--connect".to_string(), e.clone()]);
        }
        if let Some(file) = &self.zenoh_config {
            out.extend(["--zenoh-config".to_string(), file.display().to_string()]);
        }
        for c in &self.cfg {
            out.extend(["--cfg".to_string(), c.clone()]);
        }
        out.extend(["--prefix".to_string(), self.prefix.clone()]);
        out
    }
}
