//! `arena`: serve a simulated arena over Zenoh, run a whole experiment in one command, watch a
//! run, report a study, make the secure profile's credentials. One module per subcommand; each
//! parses its flags and calls the crate that does the work.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod certs;
mod flags;
mod logging;
mod run;
mod serve;
mod study;
mod summary;
mod view;

#[derive(Parser)]
#[command(
    name = "arena",
    version,
    about = "Multi-robot RL arena server (rapier2d + Zenoh)"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Serve the arena: publish observations, wait for commands, write records.
    Serve(serve::ServeArgs),
    /// Run one experiment: the server plus one `arena-agent` process per robot.
    Run(run::RunArgs),
    /// Reproduce the paper: tests 1–4 per seed (DQN, LSTMs, anticipation), then DIR/report.md
    /// (the study file studies/paper.toml).
    Paper(study::PaperArgs),
    /// Run a study file: its baselines and variants per seed, then DIR/report.md.
    Study(study::StudyArgs),
    /// Watch a run in the browser: live over Zenoh, or replayed from RUN_DIR's records.
    View(view::ViewArgs),
    /// Recompute DIR/report.md and its figures from the records of a study directory.
    Report {
        /// The `arena study` / `arena paper` output directory.
        dir: std::path::PathBuf,
    },
    /// Make the secure profile's credentials in DIR: a certificate authority, the server's
    /// certificate, and per user (robot_<k>, viewer) a random password, a client certificate and
    /// a Zenoh configuration file (DIR/<user>.json5) for `--zenoh-config`.
    Certs(certs::CertsArgs),
}

fn main() {
    let cli = Cli::parse();
    logging::init(logging::level_for(&cli.command));
    let outcome = match cli.command {
        Cmd::Serve(args) => serve::main(args),
        Cmd::Run(args) => run::main(args),
        Cmd::Paper(args) => study::paper(args),
        Cmd::Study(args) => study::study(args),
        Cmd::View(args) => view::main(args),
        Cmd::Report { dir } => report(&dir),
        Cmd::Certs(args) => certs::main(args),
    };
    if let Err(e) = outcome {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// `arena report DIR`.
fn report(dir: &std::path::Path) -> Result<()> {
    let report = arena_report::write_report(dir)?.markdown;
    println!("report: {}", report.display());
    Ok(())
}

/// A flag set by Ctrl-C (the run stops within a tick, its records complete).
pub(crate) fn cancel_on_ctrl_c() -> Arc<AtomicBool> {
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = cancel.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        tracing::warn!("cannot install the Ctrl-C handler: {e}");
    }
    cancel
}
