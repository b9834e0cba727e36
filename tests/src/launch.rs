//! [`Launch`]: the one way the tests start a process — `arena serve`, `arena run` (or another
//! subcommand), an agent in Rust or Python, the stock Zenoh router, a script.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};

use crate::{bin, python, wait_child, Proc};

/// A command line built flag by flag, then started as a [`Proc`] ([`Launch::start`]) or run to
/// its end ([`Launch::output`]). Each method appends its flag, so the arguments are in the order
/// of the calls; the flags without a method of their own go in with [`Launch::arg`] and
/// [`Launch::args`].
#[derive(Clone, Debug)]
#[must_use]
pub struct Launch {
    name: String,
    program: PathBuf,
    args: Vec<String>,
    rust_log: String,
    netns: Option<String>,
    env: Vec<(String, String)>,
}

impl Launch {
    /// `program`, named `name` in messages: for a program that is neither Arena's nor Zenoh's
    /// (a script).
    pub fn new(name: impl Into<String>, program: impl Into<PathBuf>) -> Launch {
        Launch {
            name: name.into(),
            program: program.into(),
            args: Vec::new(),
            rust_log: "info,zenoh=warn".into(),
            netns: None,
            env: Vec::new(),
        }
    }

    /// `arena <subcommand>` (`paper`, `study`, `view`, `certs`, …), named `arena <subcommand>`.
    pub fn arena(subcommand: &str) -> Launch {
        Launch::new(format!("arena {subcommand}"), bin("arena")).arg(subcommand)
    }

    /// `arena serve`, named `server`.
    pub fn serve() -> Launch {
        Launch::arena("serve").name("server")
    }

    /// `arena run` (a server and its agents in one command), named `arena run`.
    pub fn run() -> Launch {
        Launch::arena("run")
    }

    /// `arena-agent --robot <robot>`: the Rust agent of `robot`, named `agent <robot>`.
    pub fn agent(robot: usize) -> Launch {
        Launch::new(format!("agent {robot}"), bin("arena-agent")).flag("--robot", robot)
    }

    /// `arena-agent --robot <robot> --policy random --seed <seed> --connect <endpoint>
    /// --wait-server-secs 30`: the agent most tests run, named `agent <robot>`.
    pub fn random_agent(robot: usize, seed: u64, endpoint: &str) -> Launch {
        Launch::agent(robot)
            .policy("random")
            .seed(seed)
            .connect(endpoint)
            .wait_server_secs(30)
    }

    /// `python -m arena_agent run --robot <robot>` with the repository's Python ([`python`]):
    /// the Python agent of `robot`, named `python agent <robot>`; an error when there is no such
    /// Python.
    pub fn python_agent(robot: usize) -> Result<Launch> {
        Ok(Launch::new(format!("python agent {robot}"), python()?)
            .args(["-m", "arena_agent", "run"])
            .flag("--robot", robot))
    }

    /// `arena-agent <subcommand>` (`train-lstm`, …): the agent's binary as a tool, not an agent
    /// of a run; named `arena-agent <subcommand>`.
    pub fn agent_tool(subcommand: &str) -> Launch {
        Launch::new(format!("arena-agent {subcommand}"), bin("arena-agent")).arg(subcommand)
    }

    /// `zenoh-router <endpoint>`: a stock Zenoh router (`src/bin/zenoh-router.rs`) listening on
    /// `endpoint`, named `zenoh-router`.
    pub fn zenoh_router(endpoint: &str) -> Launch {
        Launch::new("zenoh-router", bin("zenoh-router")).arg(endpoint)
    }

    /// Names it `name` in messages.
    pub fn name(mut self, name: impl Into<String>) -> Launch {
        self.name = name.into();
        self
    }

    /// Runs it with `RUST_LOG=<filter>` instead of `info,zenoh=warn`, e.g. to see a debug
    /// message of Zenoh.
    pub fn rust_log(mut self, filter: &str) -> Launch {
        self.rust_log = filter.into();
        self
    }

    /// Runs it in the network namespace `ns` (`ip netns exec <ns> …`, which execs the program:
    /// the process's PID is the program's).
    pub fn netns(mut self, ns: &str) -> Launch {
        self.netns = Some(ns.into());
        self
    }

    /// Runs it with the environment variable `key` = `value` (e.g. `SLURM_CONF`, which every
    /// Slurm command reads).
    pub fn env(mut self, key: &str, value: impl Into<String>) -> Launch {
        self.env.push((key.into(), value.into()));
        self
    }

    /// Appends one argument.
    pub fn arg(mut self, arg: impl Into<String>) -> Launch {
        self.args.push(arg.into());
        self
    }

    /// Appends arguments.
    pub fn args<S: AsRef<str>>(mut self, args: impl IntoIterator<Item = S>) -> Launch {
        self.args
            .extend(args.into_iter().map(|a| a.as_ref().to_string()));
        self
    }

    /// Appends `flag value`.
    fn flag(self, flag: &str, value: impl ToString) -> Launch {
        self.arg(flag).arg(value.to_string())
    }

    /// `--ticks <ticks>`: the run's length.
    pub fn ticks(self, ticks: u64) -> Launch {
        self.flag("--ticks", ticks)
    }

    /// `--seed <seed>`: the world's seed (a server's) or the agent's.
    pub fn seed(self, seed: u64) -> Launch {
        self.flag("--seed", seed)
    }

    /// `--robots <robots>`: how many robots (`arena run`), or credentials for how many
    /// (`arena certs`).
    pub fn robots(self, robots: usize) -> Launch {
        self.flag("--robots", robots)
    }

    /// `--policy <policy>`: an agent's policy (`random`, `avoid`, `dqn`), or that of the agents
    /// of an `arena run`.
    pub fn policy(self, policy: &str) -> Launch {
        self.flag("--policy", policy)
    }

    /// `--realtime --rate <rate_hz>`: ticks on the wall clock, `rate_hz` of them a second.
    pub fn realtime(self, rate_hz: u64) -> Launch {
        self.arg("--realtime").flag("--rate", rate_hz)
    }

    /// `--episode-ticks <ticks>`: fixed-length episodes.
    pub fn episode_ticks(self, ticks: u64) -> Launch {
        self.flag("--episode-ticks", ticks)
    }

    /// `--epochs <epochs>`: LSTM training epochs (`arena paper`, `arena-agent train-lstm`).
    pub fn epochs(self, epochs: u64) -> Launch {
        self.flag("--epochs", epochs)
    }

    /// `--jobs <jobs>`: how many runs at once (`arena study`, `arena paper`).
    pub fn jobs(self, jobs: usize) -> Launch {
        self.flag("--jobs", jobs)
    }

    /// `--out <path>`: where it writes (a run's records, a study's directory, a trained model).
    pub fn out(self, path: &Path) -> Launch {
        self.flag("--out", path.display())
    }

    /// `--set <item>`: one `section.key=value` of the configuration.
    pub fn set(self, item: &str) -> Launch {
        self.flag("--set", item)
    }

    /// `--quiet`: no progress bar.
    pub fn quiet(self) -> Launch {
        self.arg("--quiet")
    }

    /// `--no-mcap`: no `run.mcap`.
    pub fn no_mcap(self) -> Launch {
        self.arg("--no-mcap")
    }

    /// `--view`: the live viewer of the run.
    pub fn view(self) -> Launch {
        self.arg("--view")
    }

    /// `--http 127.0.0.1:0`: the viewer's HTTP server on a loopback port the kernel picks (the
    /// process prints its URL).
    pub fn http_any_port(self) -> Launch {
        self.flag("--http", "127.0.0.1:0")
    }

    /// `--prefix <prefix>`: the key prefix of the arena.
    pub fn prefix(self, prefix: &str) -> Launch {
        self.flag("--prefix", prefix)
    }

    /// `--mode <mode>`: the Zenoh session's mode (`peer`, `client`, `router`).
    pub fn mode(self, mode: &str) -> Launch {
        self.flag("--mode", mode)
    }

    /// `--listen <endpoint>`: with [`crate::LOOPBACK_ANY_PORT`] (or `tls/127.0.0.1:0`) the
    /// kernel picks the port as Zenoh binds it; read it back with [`Proc::listening_endpoints`].
    pub fn listen(self, endpoint: &str) -> Launch {
        self.flag("--listen", endpoint)
    }

    /// `--connect <endpoint>`.
    pub fn connect(self, endpoint: &str) -> Launch {
        self.flag("--connect", endpoint)
    }

    /// `--cfg <item>` for each item: Zenoh settings (`path:json5 value`).
    pub fn cfg<S: AsRef<str>>(self, items: impl IntoIterator<Item = S>) -> Launch {
        items
            .into_iter()
            .fold(self, |launch, item| launch.flag("--cfg", item.as_ref()))
    }

    /// `--zenoh-config <file>`: a Zenoh configuration file (`arena certs` makes one per user).
    pub fn zenoh_config(self, file: &Path) -> Launch {
        self.flag("--zenoh-config", file.display())
    }

    /// `--wait-server-secs <secs>`: how long an agent waits for its server at the start, and
    /// again whenever the server's token goes before the run is over.
    pub fn wait_server_secs(self, secs: u64) -> Launch {
        self.flag("--wait-server-secs", secs)
    }

    /// `--secure` of `arena run`, `study` and `paper`: the secure profile, with credentials
    /// the command makes for itself.
    pub fn secure(self) -> Launch {
        self.arg("--secure")
    }

    /// `--secure <users> --tls <dir>` of `arena serve`: the secure profile with the passwords
    /// of `users` and the certificates of `dir` (as `arena certs` makes them).
    pub fn secure_with(self, users: &Path, tls: &Path) -> Launch {
        self.flag("--secure", users.display())
            .flag("--tls", tls.display())
    }

    /// `--mtls`: mutual TLS, every client shows a certificate of the authority.
    pub fn mtls(self) -> Launch {
        self.arg("--mtls")
    }

    /// The command to spawn, in its namespace if it has one.
    fn command(&self) -> Command {
        let mut command = match &self.netns {
            Some(ns) => {
                let mut ip = Command::new("ip");
                ip.args(["netns", "exec", ns]).arg(&self.program);
                ip
            }
            None => Command::new(&self.program),
        };
        command
            .args(&self.args)
            .stdin(Stdio::null())
            .env("RUST_LOG", &self.rust_log)
            .envs(self.env.iter().map(|(k, v)| (k, v)));
        command
    }

    /// Starts it, stdout and stderr going to `log` (its directory made if need be); the
    /// [`Proc`] kills it (by PID) when dropped.
    pub fn start(&self, log: &Path) -> Result<Proc> {
        if let Some(dir) = log.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
        }
        let file =
            std::fs::File::create(log).with_context(|| format!("create {}", log.display()))?;
        let child = self
            .command()
            .stdout(file.try_clone()?)
            .stderr(file)
            .spawn()
            .with_context(|| format!("start {}", self.program.display()))?;
        Ok(Proc::new(&self.name, child, log))
    }

    /// Runs it to its end, at most `timeout` (then kills it), and returns its exit status,
    /// stdout and stderr, apart: for a command that starts no process of its own (whose pipes
    /// close when it exits).
    pub fn output(&self, timeout: Duration) -> Result<Output> {
        let mut child = self
            .command()
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("start {}", self.program.display()))?;
        let stdout = read_to_end(child.stdout.take());
        let stderr = read_to_end(child.stderr.take());
        let Some(status) = wait_child(&mut child, timeout)? else {
            let _ = child.kill();
            let _ = child.wait();
            bail!("{} did not exit within {timeout:?}", self.name);
        };
        let joined = |reader: JoinHandle<Vec<u8>>| {
            reader
                .join()
                .map_err(|_| anyhow!("reading the output of {}", self.name))
        };
        Ok(Output {
            status,
            stdout: joined(stdout)?,
            stderr: joined(stderr)?,
        })
    }
}

/// Reads `pipe` to its end on a thread of its own: the bytes, once it closes.
fn read_to_end(pipe: Option<impl Read + Send + 'static>) -> JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        if let Some(mut pipe) = pipe {
            let _ = pipe.read_to_end(&mut bytes);
        }
        bytes
    })
}
