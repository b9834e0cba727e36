//! One result on every topology (docs/design.md §9): one seed gives byte-identical `ticks.csv`,
//! `telemetry.csv` and `segments.csv` whatever carries the messages and whichever language the
//! agents are written in. One matrix, each cell a real lockstep run of `arena serve` and two agent
//! processes:
//!
//! | network | how |
//! |---|---|
//! | `peer` | server and agents peers on loopback (the default) |
//! | `hosts` | server and agents in two network namespaces joined by a veth pair, peers |
//! | `server-router` | the server as the Zenoh router (`--mode router`), agents its clients |
//! | `router` | a stock Zenoh router (`zenoh-router`: the zenoh crate's, no Arena code) between everyone, server and agents its clients |
//! | `secure` | the secure profile over mutual TLS (`arena certs`; `--secure --tls --mtls`: router, TLS, user/password and certificate, access control) |
//!
//! × agents `rust` (`arena-agent`), `python` (`python -m arena_agent`), `mixed` (robot 0 Rust,
//! robot 1 Python), all with the scripted `avoid` policy, whose decisions are the shared Rust core
//! in both languages (`agent-py/tests/test_twins.py`): every cell must equal `peer`×`rust`.
//! The learning DQN runs in Rust on every network and must equal its own `peer` run. A Python
//! DQN is not in the matrix: PyTorch and arena-nn round differently (the twins test bounds the
//! difference), so its records are equal within tolerances, not bytes.
//!
//! The `hosts` cells need root and iproute2's `ip` (CI has both); without them they are reported
//! as SKIPPED. The Python cells need the repository's `.venv` (`scripts/setup-python.sh`, which
//! `scripts/test.sh` runs before the Rust tests): without it the test fails and says so.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, ensure, Context, Result};
use arena_records::RunStatus;
use arena_tests::{endpoint, free_port, summary, Launch, Proc};

use crate::distributed::{TwoHosts, SERVER_ADDR};
use crate::support::make_certs;

/// Ticks of each run: long enough for the DQN to train (its warm-up is shorter) and for the
/// scripted robots to meet walls and each other.
const TICKS: u64 = 300;
const SEED: u64 = 17;

/// What carries the messages between the server and its agents.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Net {
    Peer,
    Hosts,
    ServerRouter,
    Router,
    Secure,
}

/// Which agents drive the two robots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Agents {
    Rust,
    Python,
    Mixed,
}

impl Net {
    const ALL: [Net; 5] = [
        Net::Peer,
        Net::Hosts,
        Net::ServerRouter,
        Net::Router,
        Net::Secure,
    ];

    fn name(self) -> &'static str {
        match self {
            Net::Peer => "peer",
            Net::Hosts => "hosts",
            Net::ServerRouter => "server-router",
            Net::Router => "router",
            Net::Secure => "secure",
        }
    }
}

impl Agents {
    fn name(self) -> &'static str {
        match self {
            Agents::Rust => "rust",
            Agents::Python => "python",
            Agents::Mixed => "mixed",
        }
    }

    fn is_python(self, robot: usize) -> bool {
        match self {
            Agents::Rust => false,
            Agents::Python => true,
            Agents::Mixed => robot == 1,
        }
    }
}

/// One cell of the matrix.
#[derive(Clone, Copy, Debug)]
struct Cell {
    net: Net,
    agents: Agents,
    policy: &'static str,
}

impl Cell {
    fn name(&self) -> String {
        format!("{}-{}-{}", self.net.name(), self.agents.name(), self.policy)
    }
}

/// The processes of a running cell; dropping it kills whatever still runs (and the namespaces).
struct Running {
    server: Proc,
    agents: Vec<Proc>,
    _router: Option<Proc>,
    _hosts: Option<TwoHosts>,
}

/// Starts `cell` writing to `out`; `None` when it cannot run on this machine (namespaces).
fn start(cell: &Cell, out: &Path, logs: &Path, tag: &str) -> Result<Option<Running>> {
    let port = free_port();
    let mut hosts = None;
    let mut router = None;
    let mut secure_certs: Option<PathBuf> = None;
    let server = Launch::serve().ticks(TICKS).seed(SEED).out(out);
    // The server on its network, and the endpoint the agents connect to.
    let (server, ep) = match cell.net {
        Net::Peer => (server.listen(&endpoint(port)), endpoint(port)),
        Net::Hosts => {
            let Some(two) = TwoHosts::create(tag)? else {
                return Ok(None);
            };
            let ep = format!("tcp/{SERVER_ADDR}:7447");
            let server = server.listen(&ep).netns(&two.server_ns);
            hosts = Some(two);
            (server, ep)
        }
        Net::ServerRouter => (
            server.mode("router").listen(&endpoint(port)),
            endpoint(port),
        ),
        Net::Router => {
            let mut stock =
                Launch::zenoh_router(&endpoint(port)).start(&logs.join("router.log"))?;
            // A client server's session does not open without its router: wait for it.
            stock.listening_endpoints(Duration::from_secs(20))?;
            router = Some(stock);
            (
                server.mode("client").connect(&endpoint(port)),
                endpoint(port),
            )
        }
        Net::Secure => {
            let certs = logs.join("certs");
            make_certs(&certs, 2)?;
            let ep = format!("tls/127.0.0.1:{port}");
            let server = server
                .secure_with(&certs.join("users.txt"), &certs)
                .mtls()
                .listen(&ep);
            secure_certs = Some(certs);
            (server, ep)
        }
    };
    let server = server.start(&logs.join("server.log"))?;
    let mut agents = Vec::new();
    for robot in 0..2 {
        let agent = if cell.agents.is_python(robot) {
            Launch::python_agent(robot)?
        } else {
            Launch::agent(robot)
        };
        let agent = agent
            .policy(cell.policy)
            .seed(10 + robot as u64)
            .wait_server_secs(60);
        let agent = match cell.net {
            Net::ServerRouter | Net::Router => agent.mode("client").connect(&ep),
            _ => agent.connect(&ep),
        };
        let agent = match &secure_certs {
            // Client mode, the password, the authority and the robot's certificate.
            Some(certs) => agent.zenoh_config(&certs.join(format!("robot_{robot}.json5"))),
            None => agent,
        };
        let agent = match &hosts {
            Some(two) => agent.netns(&two.agent_ns),
            None => agent,
        };
        let log = logs.join(format!("agent_{robot}.log"));
        agents.push(agent.name(format!("agent {robot}")).start(&log)?);
    }
    Ok(Some(Running {
        server,
        agents,
        _router: router,
        _hosts: hosts,
    }))
}

/// Runs `cell` to its end in `dir`; the run's directory, or `None` if it cannot run here.
fn run(cell: &Cell, dir: &Path, tag: &str) -> Result<Option<PathBuf>> {
    let name = cell.name();
    let logs = dir.join(format!("{name}-logs"));
    std::fs::create_dir_all(&logs)?;
    let out = dir.join(&name);
    let Some(mut running) = start(cell, &out, &logs, tag)? else {
        return Ok(None);
    };
    let all_logs = |running: &Running| {
        std::iter::once(&running.server)
            .chain(&running.agents)
            .map(|p| format!("--- {}:\n{}", p.name, p.log_text()))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let status = running.server.wait(Duration::from_secs(180))?;
    ensure!(
        status.success(),
        "{name}: server failed\n{}",
        all_logs(&running)
    );
    for i in 0..running.agents.len() {
        let status = running.agents[i].wait(Duration::from_secs(30))?;
        ensure!(
            status.success(),
            "{name}: agent {i} failed\n{}",
            all_logs(&running)
        );
    }
    let s = summary(&out)?;
    ensure!(
        s.status == RunStatus::Completed && s.ticks_completed == TICKS && s.rejected_total == 0,
        "{name}: {s:?}"
    );
    Ok(Some(out))
}

/// The first line where two record files differ, for a failure message.
fn first_difference(a: &str, b: &str) -> String {
    for (n, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}:\n  {x}\n  {y}", n + 1);
        }
    }
    format!(
        "{} lines against {} lines",
        a.lines().count(),
        b.lines().count()
    )
}

/// The three records files of `run` equal those of `reference`, byte for byte.
fn same_records(reference: &Path, run: &Path) -> Result<()> {
    for file in ["ticks.csv", "telemetry.csv", "segments.csv"] {
        let a = std::fs::read_to_string(reference.join(file))
            .with_context(|| format!("{}", reference.join(file).display()))?;
        let b = std::fs::read_to_string(run.join(file))
            .with_context(|| format!("{}", run.join(file).display()))?;
        if a != b {
            bail!(
                "{file} of {} differs from {}'s: {}",
                run.display(),
                reference.display(),
                first_difference(&a, &b)
            );
        }
    }
    Ok(())
}

/// Runs `cells` (at most `parallel` at once, each its own ports and namespaces) and checks every
/// cell's records against the first's. Returns the names of the cells that could not run here.
fn check_matrix(dir: &Path, cells: &[Cell], parallel: usize) -> Result<Vec<String>> {
    let (reference, rest) = cells.split_first().context("no cells")?;
    let reference_out = run(reference, dir, "r")?.context("the reference cell always runs")?;
    let mut skipped = Vec::new();
    for (batch_index, batch) in rest.chunks(parallel).enumerate() {
        let results: Vec<(Cell, Result<Option<PathBuf>>)> = std::thread::scope(|scope| {
            let handles: Vec<_> = batch
                .iter()
                .enumerate()
                .map(|(i, cell)| {
                    let tag = format!("{batch_index}{i}");
                    scope.spawn(move || (*cell, run(cell, dir, &tag)))
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (cell, result) in results {
            match result? {
                Some(out) => same_records(&reference_out, &out)
                    .with_context(|| format!("cell {}", cell.name()))?,
                None => skipped.push(cell.name()),
            }
        }
    }
    Ok(skipped)
}

#[test]
fn one_seed_gives_the_same_records_on_every_network_and_in_every_language() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cells = Vec::new();
    for net in Net::ALL {
        for agents in [Agents::Rust, Agents::Python, Agents::Mixed] {
            cells.push(Cell {
                net,
                agents,
                policy: "avoid",
            });
        }
    }
    let skipped = check_matrix(tmp.path(), &cells, 3).unwrap();
    eprintln!(
        "{} scripted cells equal to peer-rust-avoid; SKIPPED (no network namespaces here): {skipped:?}",
        cells.len() - skipped.len()
    );
}

#[test]
fn one_seed_gives_the_same_learning_run_on_every_network() {
    let tmp = tempfile::tempdir().unwrap();
    let cells: Vec<Cell> = Net::ALL
        .iter()
        .map(|&net| Cell {
            net,
            agents: Agents::Rust,
            policy: "dqn",
        })
        .collect();
    let skipped = check_matrix(tmp.path(), &cells, 2).unwrap();
    eprintln!(
        "{} DQN cells equal to peer-rust-dqn; SKIPPED (no network namespaces here): {skipped:?}",
        cells.len() - skipped.len()
    );
}
