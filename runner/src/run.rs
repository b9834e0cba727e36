//! `arena run`: the one-command experiment. Serves the world in this process and starts one
//! `arena-agent` process per robot, connected over Zenoh loopback; shows progress; reports where
//! the records are.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context, Result};
use arena_transport::ConnectArgs;

use arena_server::config::ServerConfig;
use arena_server::net::{self, Outcome, ServeOptions};

/// What `arena run` needs besides the server configuration.
pub struct RunOptions {
    /// Server configuration (resolved).
    pub config: ServerConfig,
    /// The server's connection flags; agents connect to its first listen endpoint, with the
    /// port it was given if it asks for port 0 (no `--listen`: [`LOOPBACK_ANY_PORT`]).
    pub connect: ConnectArgs,
    /// Run directory (`arena run`'s default, `runs/<id>`, is the command line's:
    /// `ConfigArgs::out_dir`, from [`run_id`]).
    pub out_dir: PathBuf,
    /// How to start each robot's agent.
    pub agents: AgentLaunch,
    /// Extra arguments for every agent (policy and its options). `--robot`, `--seed`, the
    /// connection flags and `--agent-record {run}/robot_{robot}/agent.json` are added per robot;
    /// in each argument `{robot}` becomes the robot index and `{run}` the run directory.
    pub agent_args: Vec<String>,
    /// Draw a progress bar on the terminal.
    pub progress_bar: bool,
    /// Completed ticks, for a caller that draws its own progress (e.g. `arena paper`).
    pub progress: Option<Arc<AtomicU64>>,
    /// Serve a live viewer beside the run on this HTTP address (`--view`, `--http`).
    pub view: Option<String>,
    /// The secure profile (`--secure`, docs/design.md §8.3) with credentials made for this run:
    /// mutual TLS, a password per robot, the access-control list. They live in a private
    /// temporary directory removed when the run ends; the run directory gets none of them.
    pub secure: bool,
    /// Also be a node on the ROS 2 graph (`--ros2`); robots of its `agents` get no Arena agent:
    /// their commands come from the graph.
    pub ros2: Option<net::Ros2Config>,
    /// Serve the ROS 2 mirror's topics to Foxglove on this address (`--foxglove`).
    pub foxglove: Option<std::net::SocketAddr>,
    /// Robots driven by one agent process (`--agents-per-process`; 1: a process per robot). A
    /// process of several robots runs each on its own thread with its own session and state
    /// (`arena-agent --robots`); Rust agents only, not with `secure`.
    pub agents_per_process: usize,
}

/// The credentials of one `arena run --secure` ([`arena_server::certs::generate`]), in a private
/// temporary directory that is removed when this is dropped.
struct RunCredentials {
    dir: tempfile::TempDir,
    tls: arena_server::secure::Tls,
}

impl RunCredentials {
    /// Fresh credentials for `robot_count` robots, valid for a server on loopback and on the
    /// host of `listen` (its first TLS endpoint, which the agents connect to).
    fn new(robot_count: usize, listen: &str) -> Result<RunCredentials> {
        let dir = tempfile::Builder::new()
            .prefix("arena-secure-")
            .tempdir()
            .context("cannot make a private directory for the run's credentials")?;
        let mut names = arena_server::certs::LOOPBACK_NAMES.to_vec();
        let host = listen
            .trim_start_matches("tls/")
            .rsplit_once(':')
            .map(|(host, _)| host.trim_start_matches('[').trim_end_matches(']'));
        if let Some(host) = host.filter(|h| !names.contains(h)) {
            names.push(host);
        }
        arena_server::certs::generate(dir.path(), robot_count, &names)?;
        let tls = arena_server::secure::Tls {
            dir: dir.path().to_path_buf(),
            mutual: true,
        };
        Ok(RunCredentials { dir, tls })
    }

    fn credentials(&self) -> PathBuf {
        self.dir.path().join(arena_server::certs::CREDENTIALS)
    }

    /// Robot `robot`'s Zenoh configuration file (client mode, password, certificates).
    fn agent_config(&self, robot: usize) -> PathBuf {
        arena_server::certs::client_config(
            self.dir.path(),
            &arena_server::secure::robot_user(robot),
        )
    }
}

/// Which language drives which robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AgentKind {
    /// Every robot: `arena-agent`.
    Rust,
    /// Every robot: `python -m arena_agent run`.
    Python,
    /// Even robots Rust, odd robots Python (robot 0 Rust, robot 1 Python).
    Mixed,
}

impl AgentKind {
    /// Every kind.
    pub const ALL: [AgentKind; 3] = [AgentKind::Rust, AgentKind::Python, AgentKind::Mixed];

    /// The kind named `name` ([`AgentKind::as_str`]), if any.
    pub fn parse(name: &str) -> Option<AgentKind> {
        AgentKind::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            AgentKind::Rust => "rust",
            AgentKind::Python => "python",
            AgentKind::Mixed => "mixed",
        }
    }
}

/// The programs that start agents: both take the same flags.
#[derive(Clone, Debug)]
pub struct AgentLaunch {
    /// Which robots get which language.
    pub kind: AgentKind,
    /// The `arena-agent` executable.
    pub rust_bin: PathBuf,
    /// The Python interpreter of the environment where `arena_agent` is installed.
    pub python: PathBuf,
}

impl AgentLaunch {
    /// The launch for `kind`: `arena-agent` from `rust_bin` or next to `arena`, Python from
    /// `python` or the repository's `.venv`.
    pub fn resolve(
        kind: AgentKind,
        rust_bin: Option<PathBuf>,
        python: Option<PathBuf>,
    ) -> Result<AgentLaunch> {
        let rust_bin = match rust_bin {
            Some(path) => path,
            // Not needed, and `check` does not look for it.
            None if kind == AgentKind::Python => PathBuf::new(),
            None => sibling_binary("arena-agent")?,
        };
        Ok(AgentLaunch {
            kind,
            rust_bin,
            python: python.unwrap_or_else(default_python),
        })
    }

    fn is_python(&self, robot: usize) -> bool {
        match self.kind {
            AgentKind::Rust => false,
            AgentKind::Python => true,
            AgentKind::Mixed => robot % 2 == 1,
        }
    }

    /// The command (program and leading arguments) that starts robot `robot`'s agent.
    pub fn command(&self, robot: usize) -> Command {
        self.subcommand(robot, "run")
    }

    /// The command that trains robot `robot`'s LSTM (`train-lstm`, same options in both languages).
    pub fn train_command(&self, robot: usize) -> Command {
        let mut command = self.subcommand(robot, "train-lstm");
        if !self.is_python(robot) {
            command.arg("train-lstm");
        }
        command
    }

    fn subcommand(&self, robot: usize, python_subcommand: &str) -> Command {
        if self.is_python(robot) {
            let mut command = Command::new(&self.python);
            command.args(["-m", "arena_agent", python_subcommand]);
            command
        } else {
            Command::new(&self.rust_bin)
        }
    }

    /// Checks that the programs this launch needs exist, with a hint if not.
    pub fn check(&self) -> Result<()> {
        if self.kind != AgentKind::Rust && !self.python.is_file() {
            bail!(
                "no Python environment at {}: run scripts/setup-python.sh (or pass --python)",
                self.python.display()
            );
        }
        if self.kind != AgentKind::Python && !self.rust_bin.is_file() {
            bail!("no agent binary at {}", self.rust_bin.display());
        }
        Ok(())
    }
}

/// The Python environment the agents run in: the one `arena` is installed in (the wheel puts it
/// beside that environment's `python`), else the repository's (`<repo>/.venv/bin/python`, found
/// from the executable's place in `<repo>/target/<profile>/`).
pub fn default_python() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let beside = exe.with_file_name("python");
    if beside.is_file() {
        return beside;
    }
    exe.ancestors()
        .nth(3)
        .map(Path::to_path_buf)
        .unwrap_or_default()
        .join(".venv/bin/python")
}

/// A fresh run id: UTC time and seed, e.g. `20261213-120501-seed0`.
pub fn run_id(seed: u64) -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}-seed{seed}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// Where a run that was given no `--listen` listens ([`arena_transport::LOOPBACK_ANY_PORT`]):
/// the agents are told the port it got ([`net::Listening::endpoint`]).
pub use arena_transport::LOOPBACK_ANY_PORT;

/// Finds `name` beside the running executable (`target/<profile>/`), as cargo lays binaries out.
pub fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot locate the running executable")?;
    let dir = exe
        .parent()
        .ok_or_else(|| anyhow!("executable has no directory"))?;
    for candidate in [dir.join(name), dir.join("..").join(name)] {
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    bail!(
        "cannot find {name} next to {}: build it with `cargo build --release --workspace` \
         or pass --agent-bin",
        exe.display()
    )
}

struct Agents {
    /// Each agent process and what it drives ("robot 3", "robots 0-15").
    children: Vec<(String, Child)>,
}

impl Agents {
    fn spawn(
        opts: &RunOptions,
        dir: &Path,
        endpoint: &str,
        credentials: Option<&RunCredentials>,
    ) -> Result<Agents> {
        let from_graph = opts.ros2.as_ref().map_or(&[][..], |r| &r.agents[..]);
        let robots: Vec<usize> = (0..opts.config.sim.robot_count)
            .filter(|robot| {
                let graph = from_graph.contains(robot);
                if graph {
                    tracing::info!("robot {robot} takes its commands from the ROS 2 graph");
                }
                !graph
            })
            .collect();
        let per_process = opts.agents_per_process.max(1);
        if per_process > 1 {
            if robots.iter().any(|&robot| opts.agents.is_python(robot)) {
                bail!("--agents-per-process needs Rust agents (the Python agent drives one robot)");
            }
            if credentials.is_some() {
                bail!(
                    "--agents-per-process is not available with --secure: each robot's \
                     credentials are its own, for its own process"
                );
            }
        }
        let mut children = Vec::new();
        for group in robots.chunks(per_process) {
            let (first, last) = (group[0], group[group.len() - 1]);
            let (label, log_name) = if group.len() == 1 {
                (format!("robot {first}"), format!("agent_{first}.log"))
            } else {
                (
                    format!("robots {first}-{last}"),
                    format!("agents_{first}-{last}.log"),
                )
            };
            let log_path = dir.join(log_name);
            let log = File::create(&log_path)
                .with_context(|| format!("cannot create {}", log_path.display()))?;
            let mut connect = opts.connect.clone();
            connect.listen.clear();
            connect.connect = vec![endpoint.to_string()];
            connect.mode = None;
            if let Some(credentials) = credentials {
                // A file, not --cfg items: the password is not on a command line (`ps`), nor in
                // the agent's record (robot_<k>/agent.json lists its options).
                connect.mode = Some(arena_transport::Mode::Client);
                connect.zenoh_config = Some(credentials.agent_config(first));
            }
            let mut command = opts.agents.command(first);
            if group.len() == 1 {
                command
                    .arg("--robot")
                    .arg(first.to_string())
                    .arg("--seed")
                    .arg(agent_seed(opts.config.sim.seed, first).to_string());
            } else {
                // The agent derives each robot's seed and replaces `{robot}` itself.
                let list: Vec<String> = group.iter().map(usize::to_string).collect();
                command
                    .arg("--robots")
                    .arg(list.join(","))
                    .arg("--run-seed")
                    .arg(opts.config.sim.seed.to_string());
            }
            let robot_dir = if group.len() == 1 {
                format!("robot_{first}")
            } else {
                "robot_{robot}".to_string()
            };
            let child = command
                .args(connect.to_cli_args())
                .arg("--agent-record")
                .arg(dir.join(robot_dir).join("agent.json"))
                .args(opts.agent_args.iter().map(|a| {
                    let a = a.replace("{run}", &dir.display().to_string());
                    if group.len() == 1 {
                        a.replace("{robot}", &first.to_string())
                    } else {
                        a
                    }
                }))
                .stdin(Stdio::null())
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()
                .with_context(|| format!("cannot start the agent of {label}"))?;
            children.push((label, child));
        }
        Ok(Agents { children })
    }

    /// The first agent that exited with a failure, if any.
    fn failed(&mut self) -> Option<String> {
        for (label, child) in &mut self.children {
            if let Ok(Some(status)) = child.try_wait() {
                if !status.success() {
                    return Some(format!("the agent of {label} exited with {status}"));
                }
            }
        }
        None
    }

    /// Waits for every agent to exit by itself (they leave when the server's token goes), then
    /// kills, by PID, any that did not within `grace`.
    fn reap(mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        for (label, child) in &mut self.children {
            loop {
                match child.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        tracing::warn!("agent of {label} did not exit; killing it");
                        let _ = child.kill();
                        let _ = child.wait();
                        break;
                    }
                }
            }
        }
    }
}

pub use arena_core::agent_seed;

/// How long `run` waits for the server to stop once asked to before it gives up on it.
const STOP_GRACE: Duration = Duration::from_secs(30);

/// Runs the experiment; returns when the server is done and the agents have exited (or fails
/// [`STOP_GRACE`] after it was asked to stop, if the server does not).
pub fn run(mut opts: RunOptions, cancel: Arc<AtomicBool>) -> Result<Outcome> {
    if opts.connect.listen.is_empty() {
        opts.connect.listen = vec![if opts.secure {
            LOOPBACK_ANY_PORT.replacen("tcp/", "tls/", 1)
        } else {
            LOOPBACK_ANY_PORT.to_string()
        }];
    }
    // The agents' programs are checked before any credential or record is made (the endpoints
    // are: the server opens its link before it writes a record).
    opts.agents.check()?;
    if opts.secure && (opts.ros2.is_some() || opts.foxglove.is_some()) {
        bail!(
            "--ros2 and --foxglove are refused with --secure (their clients have no user of the \
             access-control list)"
        );
    }
    let credentials = if opts.secure {
        if opts.connect.zenoh_config.is_some() {
            bail!("--secure gives every agent its own Zenoh configuration: drop --zenoh-config");
        }
        arena_server::secure::check_tls_listen(&opts.connect.listen)?;
        Some(RunCredentials::new(
            opts.config.sim.robot_count,
            &opts.connect.listen[0],
        )?)
    } else {
        None
    };
    let mut server_connect = opts.connect.clone();
    let mut viewer_cfg = Vec::new();
    if let Some(credentials) = &credentials {
        viewer_cfg = arena_server::secure::apply(
            &mut server_connect,
            &credentials.credentials(),
            &credentials.tls,
            opts.config.sim.robot_count,
            opts.view.is_some(),
        )?;
    }
    let dir = opts.out_dir.clone();
    let progress = opts.progress.clone().unwrap_or_default();
    // This run's own stop flag: set by `cancel` (Ctrl-C, a study being stopped) or by a failed
    // agent. A failed agent stops its run, never the caller's other runs (a study's stages
    // share `cancel`).
    let stop = Arc::new(AtomicBool::new(false));
    let serve_opts = ServeOptions {
        config: opts.config.clone(),
        connect: server_connect,
        out_dir: dir.clone(),
        progress: progress.clone(),
        cancel: stop.clone(),
        ros2: opts.ros2.clone(),
        foxglove: opts.foxglove,
    };
    // Bound before any agent starts, so that they are given the port the listener really got.
    let listening = net::listen(serve_opts)?;
    let endpoint = listening.endpoint(&opts.connect.listen[0])?;
    // Before the agents: the viewer sees the run from its first tick.
    let viewer = match &opts.view {
        Some(http) => Some(arena_view::beside(
            &endpoint,
            &opts.connect,
            &viewer_cfg,
            http,
        )?),
        None => None,
    };
    // The server logs where this thread does (a study stage's log file, else the terminal).
    let server = crate::log::spawn_here("arena-server", move || listening.run())?;
    let mut agents = Agents::spawn(&opts, &dir, &endpoint, credentials.as_ref())?;

    let total = opts.config.run.ticks;
    let bar = if opts.progress_bar {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} ticks  {per_sec}  eta {eta}",
        )
        .expect("valid template"),
    );
    let mut agent_failure = None;
    let mut stopping_since: Option<Instant> = None;
    while !server.is_finished() {
        bar.set_position(progress.load(Ordering::Relaxed));
        if agent_failure.is_none() {
            if let Some(failure) = agents.failed() {
                tracing::error!("{failure}; stopping the run");
                agent_failure = Some(failure);
                stop.store(true, Ordering::Relaxed);
            }
        }
        if cancel.load(Ordering::Relaxed) {
            stop.store(true, Ordering::Relaxed);
        }
        if stop.load(Ordering::Relaxed) {
            // Asked to stop (an agent failed, or Ctrl-C): the server stops within a tick; if
            // its thread is stuck (seen once inside Zenoh), the run must still end.
            let since = *stopping_since.get_or_insert_with(Instant::now);
            if since.elapsed() > STOP_GRACE {
                bar.finish_and_clear();
                agents.reap(Duration::from_secs(1));
                let why = agent_failure.unwrap_or_else(|| "asked to stop".to_string());
                bail!(
                    "{why}, and the server did not stop within {} s: its records in {} may \
                     lack the last ticks",
                    STOP_GRACE.as_secs(),
                    dir.display()
                );
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    bar.set_position(progress.load(Ordering::Relaxed));
    bar.finish_and_clear();
    let outcome = server
        .join()
        .map_err(|_| anyhow!("the server thread panicked"))?;
    agents.reap(Duration::from_secs(10));
    if let Some(viewer) = viewer {
        viewer.close();
    }
    let outcome = outcome?;
    if let Some(failure) = agent_failure {
        bail!("{failure} (agent logs in {})", dir.display());
    }
    Ok(outcome)
}
