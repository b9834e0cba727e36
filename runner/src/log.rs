//! Each stage's log in its own directory: a study's runs share one process, so their INFO
//! lines (a tick's progress, an agent attached) would interleave on the terminal. A stage's
//! thread logs through a dispatcher of its own, which writes to a file in the stage's
//! directory, and also to standard error with `verbose`; the terminal's subscriber keeps the
//! warnings and errors of everything else (Zenoh's threads).

use std::fs::File;
use std::path::Path;
use std::sync::Mutex;

use anyhow::{Context, Result};
use tracing::Dispatch;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::{EnvFilter, Layer};

/// The name of a run stage's log in its run directory.
pub const SERVER_LOG: &str = "server.log";

/// Zenoh's one warning of every session that says nothing a user can act on ("Gossip is
/// disabled: cannot de-duplicate data traversing region gateways": Arena turns gossip off on
/// purpose, docs/design.md §8) is the only warning of its module; its errors still show.
pub const QUIET_ZENOH: &str = "zenoh=warn,zenoh::net::routing::hat::peer=error";

/// The filter of a log at `level` (`info`, `warn`, …) with Zenoh's noise removed.
pub fn filter(level: &str) -> EnvFilter {
    EnvFilter::new(format!("{level},{QUIET_ZENOH}"))
}

/// A dispatcher that writes INFO and above to `path` (created; ANSI-free), and, with
/// `verbose`, to standard error as well.
pub fn to_file(path: &Path, verbose: bool) -> Result<Dispatch> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let file_layer = tracing_subscriber::fmt::layer()
        .with_ansi(false)
        .with_writer(Mutex::new(file))
        .with_filter(filter("info"));
    let stderr_layer = verbose.then(|| {
        tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_filter(filter("info"))
    });
    let subscriber = tracing_subscriber::registry()
        .with(file_layer)
        .with(stderr_layer);
    Ok(Dispatch::new(subscriber))
}

/// Runs `f` on a new thread named `name` that logs where the calling thread logs (its default
/// dispatcher: a stage's file, else the global one).
pub fn spawn_here<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> std::io::Result<std::thread::JoinHandle<T>> {
    let dispatch = tracing::dispatcher::get_default(Dispatch::clone);
    std::thread::Builder::new()
        .name(name.into())
        .spawn(move || tracing::dispatcher::with_default(&dispatch, f))
}
