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
    /// Policy of every agent: dqn, random, straight, avoid (a reactive baseline) or orca
    /// (optimal reciprocal collision avoidance, from the anonymous pose lists).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Anticipation of the DQN agents: none, lstm (needs --model), or a control without a
    /// model: hindsight, present, constant_velocity.
    #[arg(long, default_value = "none")]
    anticipation: String,
    /// LSTM model of each agent; `{robot}` is replaced by the robot index,
    /// e.g. `runs/base/robot_{robot}/lstm.safetensors`.
    #[arg(long, value_name = "FILE")]
    model: Option<String>,
    /// Distance of the anticipation term: euclidean, manhattan, squared_euclidean.
    #[arg(long)]
    metric: Option<String>,
    /// Weight k of the anticipation term.
    #[arg(long)]
    k: Option<f64>,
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

impl RunArgs {
    /// The policy's flags for every agent, or why they cannot work.
    fn agent_args(&self) -> Result<Vec<String>> {
        let mut agent_args = vec!["--policy".to_string(), self.policy.clone()];
        if self.policy == "dqn" {
            agent_args.extend(["--anticipation".into(), self.anticipation.clone()]);
            if let Some(model) = &self.model {
                agent_args.extend(["--model".into(), model.clone()]);
            }
            if let Some(metric) = &self.metric {
                agent_args.extend(["--metric".into(), metric.clone()]);
            }
            if let Some(k) = self.k {
                agent_args.extend(["--k".into(), k.to_string()]);
            }
            if !self.no_history {
                agent_args.extend(["--record".into(), "{run}/robot_{robot}/history.csv".into()]);
            }
        } else if self.anticipation != "none" || self.model.is_some() {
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
        },
        crate::cancel_on_ctrl_c(),
    )
    .context("the run failed")?;
    crate::summary::print(&outcome);
    Ok(())
}
