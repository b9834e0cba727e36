//! `arena view [RUN_DIR | FILE.mcap]`: the browser viewer (`arena-view`), until Ctrl-C.

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::Result;
use arena_transport::ConnectArgs;
use arena_view::{live::Live, replay::Replay, Source, Viewer};
use clap::Args;

#[derive(Args)]
pub struct ViewArgs {
    /// A run directory to replay (its records, and the scans of its run.mcap), or a bare
    /// run.mcap file; without it, watch the arena live.
    #[arg(value_name = "RUN_DIR|FILE.mcap")]
    run_dir: Option<PathBuf>,
    /// Address of the page (never all interfaces); port 0 picks a free port.
    #[arg(long, value_name = "HOST:PORT", default_value = arena_view::DEFAULT_HTTP)]
    http: String,
    /// How the live viewer reaches the arena (it connects to tcp/127.0.0.1:7447 unless told
    /// otherwise); under the secure profile, in client mode with the `viewer` user's
    /// credentials.
    #[command(flatten)]
    connect: ConnectArgs,
}

pub fn main(args: ViewArgs) -> Result<()> {
    let source = match &args.run_dir {
        Some(dir) => Source::Replay(Replay::load(dir)?),
        None => Source::Live(Live::open(&args.connect)?),
    };
    let viewer = Viewer::start(source, &args.http)?;
    match &args.run_dir {
        Some(dir) => println!("replay of {}: {}", dir.display(), viewer.url()),
        None => println!("live viewer: {}", viewer.url()),
    }
    println!("(Ctrl-C to stop)");
    let cancel = crate::cancel_on_ctrl_c();
    while !cancel.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    viewer.close();
    Ok(())
}
