//! Flags shared by several subcommands: the configuration of `serve` and `run`, and their
//! viewer.

use std::path::PathBuf;

use anyhow::Result;
use arena_server::config::{ClockMode, ServerConfig};
use clap::Args;

/// `--view` and `--http` of `serve` and `run`.
#[derive(Args)]
pub struct ViewFlags {
    /// Serve a live viewer of this run in the browser (the URL is printed).
    #[arg(long)]
    pub view: bool,
    /// Address of the viewer's page with --view (never all interfaces).
    #[arg(long, value_name = "HOST:PORT", default_value = arena_view::DEFAULT_HTTP)]
    pub http: String,
}

impl ViewFlags {
    /// The page's address, if a viewer was asked for.
    pub fn address(&self) -> Option<String> {
        self.view.then(|| self.http.clone())
    }
}

/// `--ros2`, `--ros-domain-id` and `--ros2-agent` of `serve` and `run` (docs/guide/ros2.md).
#[derive(Args)]
pub struct Ros2Flags {
    /// Also be a node, /arena, on the ROS 2 graph (rmw_zenoh): publish each robot's scan, odom
    /// and poses, /tf, /tf_static and /clock, on the server's own Zenoh endpoint. Off by
    /// default; refused with --secure.
    #[arg(long)]
    pub ros2: bool,
    /// The ROS domain of --ros2 (ROS_DOMAIN_ID of the ROS 2 nodes), 0 to 232.
    #[arg(long, value_name = "ID", default_value_t = 0, requires = "ros2",
          value_parser = clap::value_parser!(u32).range(0..=232))]
    pub ros_domain_id: u32,
    /// Robot K takes its commands from /robot_<K>/cmd_vel on the ROS 2 graph (Twist or
    /// TwistStamped) instead of an Arena agent (repeatable; needs --ros2). `arena run` starts
    /// no agent for it.
    #[arg(long = "ros2-agent", value_name = "K", requires = "ros2")]
    pub ros2_agents: Vec<usize>,
    /// Serve the same topics live to the Foxglove app over its WebSocket protocol on HOST:PORT
    /// (default 127.0.0.1:8765; never all interfaces). Its Teleop panel can drive a robot of
    /// --ros2-agent. Refused with --secure.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1,
          default_missing_value = arena_foxglove::DEFAULT_ADDRESS)]
    pub foxglove: Option<String>,
}

impl Ros2Flags {
    /// The mirror's configuration, if `--ros2` was given.
    pub fn config(&self) -> Option<arena_server::net::Ros2Config> {
        self.ros2.then(|| {
            let mut agents = self.ros2_agents.clone();
            agents.sort_unstable();
            agents.dedup();
            arena_server::net::Ros2Config {
                domain_id: self.ros_domain_id,
                agents,
            }
        })
    }
}

impl Ros2Flags {
    /// `--foxglove`'s address, checked (never all interfaces).
    pub fn foxglove(&self) -> Result<Option<std::net::SocketAddr>> {
        self.foxglove
            .as_deref()
            .map(arena_foxglove::parse_address)
            .transpose()
    }
}

/// What `--secure` says of `--ros2` and `--foxglove`: refused, with the reason.
pub fn refuse_ros2_under_secure(secure: bool, ros2: &Ros2Flags) -> Result<()> {
    if secure && ros2.foxglove.is_some() {
        anyhow::bail!(
            "--foxglove is refused with --secure: a Foxglove client is no user of the profile's \
             access-control list (anyone reaching the port sees every robot and can drive a \
             robot given to --ros2-agent); run without --secure"
        );
    }
    if secure && ros2.ros2 {
        anyhow::bail!(
            "--ros2 is refused with --secure: ROS 2 nodes (rmw_zenoh) have no user of the \
             profile's access-control list, so any of them could read every robot's topics and \
             drive a robot given to --ros2-agent; run without --secure, on a trusted link"
        );
    }
    Ok(())
}

/// Configuration flags shared by `serve` and `run`; each overrides the config file, and
/// `--set` items override them.
#[derive(Args)]
pub struct ConfigArgs {
    /// TOML configuration file (`[run]` and `[sim]` tables; see `--print-config`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Ticks (decisions per robot) in the run.
    #[arg(long)]
    pub ticks: Option<u64>,
    /// Seed of every random draw of the world (and of the agents, in `arena run`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Fixed-length episodes of N ticks (the last one each episode's final, truncated
    /// observation; every episode's seed derived from --seed); default 0: one continuing
    /// episode, the paper's protocol (`run.episode_ticks`).
    #[arg(long, value_name = "N")]
    pub episode_ticks: Option<u64>,
    /// Number of robots.
    #[arg(long)]
    pub robots: Option<usize>,
    /// Tick on the wall clock instead of lockstep.
    #[arg(long)]
    pub realtime: bool,
    /// Ticks per wall-clock second with --realtime.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Seconds lockstep waits for a missing agent before the run fails.
    #[arg(long, value_name = "SECS")]
    pub agent_timeout_secs: Option<f64>,
    /// Standard deviation of the lidar noise in metres (0 = noiseless).
    #[arg(long, value_name = "M")]
    pub lidar_noise_std_m: Option<f64>,
    /// Any other parameter, as SECTION.KEY=VALUE (repeatable), e.g. `sim.physics_hz=60`.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory (default: runs/<id>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Do not write run.mcap (the run as a ROS 2 bag; `run.mcap = false`).
    #[arg(long)]
    pub no_mcap: bool,
    /// Print the resolved configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

impl ConfigArgs {
    /// The configuration these flags give ([`ServerConfig::resolve`]).
    pub fn resolve(&self) -> Result<ServerConfig> {
        ServerConfig::resolve(self.config.as_deref(), &self.set, |config| {
            if let Some(ticks) = self.ticks {
                config.run.ticks = ticks;
            }
            if let Some(seed) = self.seed {
                config.sim.seed = seed;
            }
            if let Some(n) = self.episode_ticks {
                config.run.episode_ticks = n;
            }
            if let Some(robots) = self.robots {
                config.sim.robot_count = robots;
            }
            if self.realtime {
                config.run.clock = ClockMode::Realtime;
            }
            if let Some(rate) = self.rate {
                config.run.rate_hz = rate;
            }
            if let Some(secs) = self.agent_timeout_secs {
                config.run.agent_timeout_secs = secs;
            }
            if let Some(sigma) = self.lidar_noise_std_m {
                config.sim.lidar_noise_std_m = sigma;
            }
            if self.no_mcap {
                config.run.mcap = false;
            }
        })
    }

    /// The run directory: `--out`, else `runs/<id>` for the configuration's seed.
    pub fn out_dir(&self, config: &ServerConfig) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            PathBuf::from("runs").join(arena_runner::run::run_id(config.sim.seed))
        })
    }
}
