//! Helpers for the end-to-end tests: locate the workspace's binaries, pick free loopback ports,
//! start processes ([`Launch`]) that are killed (by PID) when dropped ([`Proc`]), and wait with
//! deadlines.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};

mod launch;
pub use launch::Launch;

/// Path of a binary of the workspace, in the target directory that holds the running test.
/// (`CARGO_BIN_EXE_*` only exists for binaries of the test's own package.)
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/e2e-<hash> → target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target directory");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: run the tests with `cargo test --release --workspace` so that it is built",
        path.display()
    );
    path
}

/// The Python interpreter of the repository's virtual environment (`<repo>/.venv/bin/python`,
/// made by `scripts/setup-python.sh`), or `$ARENA_PYTHON`: the one whose `arena_agent` the tests
/// run as Python agents. An error says how to make it when it is missing.
pub fn python() -> Result<PathBuf> {
    let path = match std::env::var_os("ARENA_PYTHON") {
        Some(python) => PathBuf::from(python),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"),
    };
    if !path.is_file() {
        bail!(
            "{} is missing: the Python agents' tests need scripts/setup-python.sh (scripts/test.sh \
             runs it before the Rust tests), or ARENA_PYTHON=<python with arena_agent>",
            path.display()
        );
    }
    Ok(path)
}

/// A free TCP port on 127.0.0.1 (bound then released; tests use a fresh one each). Another
/// process may take it before it is used: prefer [`LOOPBACK_ANY_PORT`] for a server.
pub fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
    listener.local_addr().expect("local addr").port()
}

/// The loopback endpoint of `port`.
pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A child process that is killed by its PID when dropped, so a failing test leaves nothing.
pub struct Proc {
    /// What it is, for messages.
    pub name: String,
    child: Option<Child>,
    log: PathBuf,
}

impl Proc {
    /// `child`, started by [`Launch::start`] with its output going to `log`.
    fn new(name: &str, child: Child, log: &Path) -> Proc {
        Proc {
            name: name.to_string(),
            child: Some(child),
            log: log.to_path_buf(),
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(Child::id).unwrap_or(0)
    }

    /// Sends SIGKILL and reaps the process.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Waits for the process to exit by itself, at most `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let child = self
            .child
            .as_mut()
            .ok_or_else(|| anyhow!("{} already reaped", self.name))?;
        match wait_child(child, timeout)? {
            Some(status) => {
                self.child = None;
                Ok(status)
            }
            None => bail!(
                "{} did not exit within {timeout:?}; log:\n{}",
                self.name,
                self.log_text()
            ),
        }
    }

    /// Waits (at most `timeout`) for the process to exit by itself and panics, with its log,
    /// unless it succeeded.
    pub fn expect_success(&mut self, timeout: Duration) {
        let status = self.wait(timeout).unwrap();
        assert!(
            status.success(),
            "{} failed:\n{}",
            self.name,
            self.log_text()
        );
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        matches!(self.child.as_mut().map(|c| c.try_wait()), Some(Ok(None)))
    }

    /// Its log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The endpoints an `arena` server logged that it listens on (`listening on tcp/…`), waiting
    /// at most `timeout` for the line: with `--listen tcp/127.0.0.1:0`, the port the kernel gave.
    pub fn listening_endpoints(&mut self, timeout: Duration) -> Result<Vec<String>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(endpoints) = listening_endpoints(&self.log_text()) {
                return Ok(endpoints);
            }
            if !self.running() || Instant::now() >= deadline {
                bail!(
                    "{} logged no `listening on` line within {timeout:?}; log:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// The endpoints of the first `listening on A, B` line of an `arena` log, if any.
pub fn listening_endpoints(log: &str) -> Option<Vec<String>> {
    let line = log.lines().find(|l| l.contains("listening on "))?;
    let list = line.split("listening on ").nth(1)?;
    Some(list.split(", ").map(|e| e.trim().to_string()).collect())
}

/// A loopback listen endpoint on port 0: the kernel picks a free port as Zenoh binds it (read
/// it back with [`Proc::listening_endpoints`]), so no other test can take it in between.
pub const LOOPBACK_ANY_PORT: &str = "tcp/127.0.0.1:0";

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Waits for `child` to exit, polling every 20 ms: its status, or `None` once `timeout` passed.
fn wait_child(child: &mut Child, timeout: Duration) -> Result<Option<ExitStatus>> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status));
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls `condition` every 20 ms until it holds or `timeout` passes.
pub fn wait_until(
    timeout: Duration,
    what: &str,
    mut condition: impl FnMut() -> bool,
) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if condition() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    bail!("timed out after {timeout:?} waiting for {what}")
}

/// Reads a run's `summary.json` as its record type (the error names the file and, for a bad
/// record, the field).
pub fn summary(dir: &Path) -> Result<arena_records::RunSummary> {
    Ok(arena_records::read_json(&dir.join("summary.json"))?)
}

/// The (tick, robot) pairs of a run's `ticks.csv`, in file order.
pub fn tick_rows(dir: &Path) -> Result<Vec<(u64, usize)>> {
    let text = std::fs::read_to_string(dir.join("ticks.csv"))?;
    let mut rows = Vec::new();
    for line in text.lines().skip(1) {
        let mut fields = line.split(',');
        let tick = fields.next().ok_or_else(|| anyhow!("empty row"))?.parse()?;
        let robot = fields.next().ok_or_else(|| anyhow!("short row"))?.parse()?;
        rows.push((tick, robot));
    }
    Ok(rows)
}

/// A Zenoh session for a test process, connected to the server at `port` (loopback only,
/// multicast scouting off, as every Arena session).
pub fn test_session(port: u16) -> Result<zenoh::Session> {
    arena_transport::ConnectArgs::loopback(arena_transport::Role::Agent, &endpoint(port))
        .open(arena_transport::Role::Agent)
}
