//! `arena-agent`: drive robot K of an arena with a policy.

use std::time::Duration;

use anyhow::{bail, Result};
use arena_agent::link::{self, LinkOptions};
use arena_agent::policy::{Policy, RandomTurns, Straight, PAPER_LINEAR_MPS};
use arena_transport::ConnectArgs;
use clap::Parser;

#[derive(Parser)]
#[command(name = "arena-agent", version, about = "Arena robot agent (Rust)")]
struct Cli {
    /// Robot index to drive.
    #[arg(long)]
    robot: usize,
    /// Policy: `straight` or `random` (uniform over the paper's three turn rates).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Seed of the policy's random draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Forward speed of the scripted policies in m/s.
    #[arg(long, default_value_t = PAPER_LINEAR_MPS)]
    speed_mps: f64,
    /// Seconds to wait for the server before giving up.
    #[arg(long, default_value_t = 30.0)]
    wait_server_secs: f64,
    #[command(flatten)]
    connect: ConnectArgs,
}

fn main() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = real_main() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    let mut policy: Box<dyn Policy> = match cli.policy.as_str() {
        "straight" => Box::new(Straight {
            linear_mps: cli.speed_mps,
        }),
        "random" => Box::new(RandomTurns::new(cli.speed_mps, cli.seed)),
        other => bail!("unknown --policy {other:?}: expected straight or random"),
    };
    if !(cli.wait_server_secs.is_finite() && cli.wait_server_secs > 0.0) {
        bail!("--wait-server-secs must be positive");
    }
    let opts = LinkOptions {
        robot: cli.robot,
        connect: cli.connect,
        wait_server: Duration::from_secs_f64(cli.wait_server_secs),
    };
    link::run(&opts, policy.as_mut())?;
    Ok(())
}
