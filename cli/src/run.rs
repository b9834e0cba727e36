//! `arena run`: one experiment in one command — the server in this process, one agent process
//! per robot (`arena_runner::run`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use arena_runner::run::{self, AgentKind, AgentLaunch, RunOptions};
use arena_transport::ConnectArgs;
use clap::Args;

use crate::flags::{ConfigArgs, Ros2Flags, ViewFlags};

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Listen endpoint of the server (default: a free port on 127.0.0.1); agents connect to it.
    #[command(flatten)]
    connect: ConnectArgs,
    /// The agent options `arena run` takes itself and hands to every agent.
    #[command(flatten)]
    agent: AgentFlags,
    /// Do not record each DQN agent's history (robot_<k>/history.csv in the run directory).
    #[arg(long)]
    no_history: bool,
    /// The `arena-agent` executable (default: next to `arena`).
    #[arg(long, value_name = "FILE")]
    agent_bin: Option<PathBuf>,
    /// Agents' language: rust, python, or mixed (robot 0 Rust, robot 1 Python, …).
    #[arg(long, value_enum, default_value = "rust")]
    agents: AgentKind,
    /// Python interpreter with `arena_agent` installed (default: the `python` beside `arena`, as
    /// in the virtual environment the wheel installed it in, else <repo>/.venv/bin/python).
    #[arg(long, value_name = "FILE")]
    python: Option<PathBuf>,
    /// Robots driven by each agent process: 1 (default) starts a process per robot; N > 1 one
    /// `arena-agent --robots …` per N robots, each robot on its own thread with its own Zenoh
    /// session and state (the same decisions as separate processes). Rust agents only.
    #[arg(long, value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u64).range(1..))]
    agents_per_process: u64,
    /// Extra argument passed to every agent (repeatable), e.g. `--agent-arg=--speed-mps=0.2`.
    #[arg(long = "agent-arg", value_name = "ARG", allow_hyphen_values = true)]
    agent_args: Vec<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    view: ViewFlags,
    #[command(flatten)]
    ros2: Ros2Flags,
    /// The secure profile with credentials made for this run (mutual TLS, a random password
    /// per robot, the access-control list), in a private temporary directory removed at the
    /// end: none of them goes into the run directory.
    #[arg(long)]
    secure: bool,
}

/// The agent options `arena run` takes itself, declared by the agent
/// (`arena_agent_rs::options`): the same names, values, defaults and help as `arena-agent`'s.
const AGENT_OPTIONS: [&str; 5] = ["policy", "anticipation", "model", "metric", "k"];

/// What `arena run` was given of [`AGENT_OPTIONS`].
#[derive(Clone, Debug, Default)]
struct AgentFlags {
    /// `--policy` (the agent's default if not given).
    policy: String,
    /// `--anticipation` (the agent's default if not given).
    anticipation: String,
    /// The other options given on the command line, as (flag, value) in [`AGENT_OPTIONS`]'
    /// order; those not given are left to the agent's defaults.
    given: Vec<(String, String)>,
}

impl clap::FromArgMatches for AgentFlags {
    fn from_arg_matches(matches: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut flags = AgentFlags::default();
        flags.update_from_arg_matches(matches)?;
        Ok(flags)
    }

    fn update_from_arg_matches(&mut self, matches: &clap::ArgMatches) -> Result<(), clap::Error> {
        for arg in arena_agent_rs::options::run_args(&AGENT_OPTIONS) {
            let id = arg.get_id().as_str();
            let Some(value) = matches.get_raw(id).and_then(|mut values| values.next()) else {
                continue;
            };
            let value = value.to_string_lossy().into_owned();
            match id {
                "policy" => self.policy = value,
                "anticipation" => self.anticipation = value,
                _ if matches.value_source(id) == Some(clap::parser::ValueSource::CommandLine) => {
                    let flag = format!("--{}", arg.get_long().expect("agent options are long"));
                    self.given.push((flag, value));
                }
                _ => {}
            }
        }
        Ok(())
    }
}

impl clap::Args for AgentFlags {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        cmd.args(
            arena_agent_rs::options::run_args(&AGENT_OPTIONS)
                .into_iter()
                // Listed where `arena run` declares them, not where the agent does.
                .map(|arg| arg.display_order(None))
                .map(|arg| match arg.get_id().as_str() {
                    "model" => arg.help(
                        "LSTM model of each agent; `{robot}` is replaced by the robot index, \
                         e.g. `runs/base/robot_{robot}/lstm.safetensors`",
                    ),
                    _ => arg,
                }),
        )
    }

    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

impl RunArgs {
    /// The policy's flags for every agent, or why they cannot work.
    fn agent_args(&self) -> Result<Vec<String>> {
        let agent = &self.agent;
        let mut agent_args = vec!["--policy".to_string(), agent.policy.clone()];
        if agent.policy == "dqn" {
            agent_args.extend(["--anticipation".into(), agent.anticipation.clone()]);
            for (flag, value) in &agent.given {
                agent_args.extend([flag.clone(), value.clone()]);
            }
            if !self.no_history {
                agent_args.extend(["--record".into(), "{run}/robot_{robot}/history.csv".into()]);
            }
        } else if agent.anticipation != "none" || agent.given.iter().any(|(f, _)| f == "--model") {
            anyhow::bail!("--anticipation and --model need --policy dqn");
        }
        agent_args.extend(self.agent_args.iter().cloned());
        Ok(agent_args)
    }
}

pub fn main(args: RunArgs) -> Result<()> {
    let config = args.config.resolve()?;
    if args.config.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    crate::flags::refuse_ros2_under_secure(args.secure, &args.ros2)?;
    let agent_args = args.agent_args()?;
    let agents = AgentLaunch::resolve(args.agents, args.agent_bin, args.python)?;
    let out_dir = args.config.out_dir(&config);
    let outcome = run::run(
        RunOptions {
            config,
            connect: args.connect,
            out_dir,
            agents,
            agent_args,
            progress_bar: !args.quiet,
            progress: None,
            view: args.view.address(),
            secure: args.secure,
            ros2: args.ros2.config(),
            foxglove: args.ros2.foxglove()?,
            agents_per_process: args.agents_per_process as usize,
        },
        crate::cancel_on_ctrl_c(),
    )
    .context("the run failed")?;
    crate::summary::print(&outcome);
    Ok(())
}
