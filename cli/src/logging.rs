//! What `arena` prints of its log (`RUST_LOG` overrides it): INFO for the commands a user
//! watches one run of (`serve`, `run`, `view`); warnings and errors only for `paper` and
//! `study`, whose stages each log to their own directory (`arena_runner::log`), unless
//! `--verbose`. Zenoh's gossip warning is never shown ([`arena_runner::log::QUIET_ZENOH`]).

use crate::Cmd;

/// The default level of `command`'s log on the terminal.
pub fn level_for(command: &Cmd) -> &'static str {
    match command {
        Cmd::Paper(args) if !args.common.verbose => "warn",
        Cmd::Study(args) if !args.common.verbose => "warn",
        _ => "info",
    }
}

/// Installs the global subscriber: standard error, at `level` unless `RUST_LOG` says otherwise.
pub fn init(level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| arena_runner::log::filter(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .init();
}
