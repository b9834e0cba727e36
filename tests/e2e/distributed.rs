//! Distributed runs (docs/design.md §9): the server on one "host", the agents on another. Each
//! host is a network namespace that this test creates, joined by a veth pair whose two addresses
//! exist only inside them; both are removed when the test ends, whatever happens. Needs root and
//! iproute2's `ip`; without them the test says SKIPPED and passes (CI runs it as root).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use arena_records::RunStatus;
use arena_tests::{summary, tick_rows, Launch, Proc};

/// The server's host's address on the veth (inside its namespace only).
pub const SERVER_ADDR: &str = "10.213.0.1";
const AGENT_ADDR: &str = "10.213.0.2";

/// Two network namespaces ("hosts") joined by a veth pair; deleted on drop.
pub struct TwoHosts {
    /// The server's namespace.
    pub server_ns: String,
    /// The agents' namespace.
    pub agent_ns: String,
    /// The server's end of the veth pair (in `server_ns`).
    veth_server: String,
}

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .with_context(|| format!("run ip {}", args.join(" ")))?;
    if !out.status.success() {
        bail!(
            "ip {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

fn euid() -> Option<u32> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("Uid:"))?;
    line.split_whitespace().nth(2)?.parse().ok()
}

impl TwoHosts {
    /// `None` when this machine cannot make namespaces (not root, or no `ip`).
    pub fn create(tag: &str) -> Result<Option<TwoHosts>> {
        let has_ip = Command::new("ip").arg("-V").output().is_ok();
        if euid() != Some(0) || !has_ip {
            return Ok(None);
        }
        let pid = std::process::id();
        // Interface names are at most 15 bytes and live in the root namespace until moved.
        let (veth_s, veth_a) = (format!("ar{pid}{tag}s"), format!("ar{pid}{tag}a"));
        let hosts = TwoHosts {
            server_ns: format!("arena-{pid}-{tag}-srv"),
            agent_ns: format!("arena-{pid}-{tag}-agt"),
            veth_server: veth_s.clone(),
        };
        ip(&["netns", "add", &hosts.server_ns])?;
        ip(&["netns", "add", &hosts.agent_ns])?;
        ip(&[
            "link", "add", &veth_s, "type", "veth", "peer", "name", &veth_a,
        ])?;
        ip(&["link", "set", &veth_s, "netns", &hosts.server_ns])?;
        ip(&["link", "set", &veth_a, "netns", &hosts.agent_ns])?;
        for (ns, dev, addr) in [
            (&hosts.server_ns, &veth_s, SERVER_ADDR),
            (&hosts.agent_ns, &veth_a, AGENT_ADDR),
        ] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(Some(hosts))
    }

    /// Takes the link between the hosts down (`ip link set <veth> down`: both ends lose their
    /// carrier, packets are dropped, sockets stay open) or brings it back up.
    pub fn set_link(&self, up: bool) -> Result<()> {
        let state = if up { "up" } else { "down" };
        ip(&[
            "-n",
            &self.server_ns,
            "link",
            "set",
            &self.veth_server,
            state,
        ])
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        // Deleting a namespace destroys its end of the veth pair, and so the pair.
        let _ = ip(&["netns", "del", &self.server_ns]);
        let _ = ip(&["netns", "del", &self.agent_ns]);
    }
}

/// One 300-tick run with the server listening on `SERVER_ADDR` in its namespace (with `mode`)
/// and both agents connecting from the other namespace (with `agent_mode`).
fn run_across(hosts: &TwoHosts, dir: &Path, mode: &str, agent_mode: &str) {
    let out = dir.join(format!("run-{mode}"));
    let endpoint = format!("tcp/{SERVER_ADDR}:7447");
    let mut server = Launch::serve()
        .mode(mode)
        .listen(&endpoint)
        .ticks(300)
        .seed(3)
        .out(&out)
        .netns(&hosts.server_ns)
        .name(format!("server ({mode})"))
        .start(&dir.join(format!("server-{mode}.log")))
        .unwrap();
    let mut agents: Vec<Proc> = (0..2)
        .map(|robot| {
            Launch::agent(robot)
                .policy("random")
                .seed(10 + robot as u64)
                .mode(agent_mode)
                .connect(&endpoint)
                .wait_server_secs(30)
                .netns(&hosts.agent_ns)
                .name(format!("agent {robot} ({agent_mode})"))
                .start(&dir.join(format!("agent-{robot}-{agent_mode}.log")))
                .unwrap()
        })
        .collect();
    let status = server.wait(Duration::from_secs(120)).unwrap();
    assert!(
        status.success(),
        "server failed:\n{}\nagents:\n{}",
        server.log_text(),
        agents
            .iter()
            .map(|a| format!("{}:\n{}", a.name, a.log_text()))
            .collect::<Vec<_>>()
            .join("\n")
    );
    for agent in &mut agents {
        agent.expect_success(Duration::from_secs(30));
        assert!(
            agent.log_text().contains("attached"),
            "{}",
            agent.log_text()
        );
    }
    let s = summary(&out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, 300);
    assert_eq!(s.rejected_total, 0);
    let rows = tick_rows(&out).unwrap();
    let expected: Vec<(u64, usize)> = (0..300).flat_map(|t| [(t, 0), (t, 1)]).collect();
    assert_eq!(rows, expected, "every tick of every robot, in order");
}

#[test]
fn agents_on_another_host_drive_the_server_peer_to_peer_and_through_it_as_a_router() {
    let Some(hosts) = TwoHosts::create("p").unwrap() else {
        eprintln!("SKIPPED: network namespaces need root and iproute2's `ip`");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // The agents' host has no server on its loopback: only the veth address reaches it.
    run_across(&hosts, tmp.path(), "peer", "peer");
    // The server as the Zenoh router of the experiment, the agents as its clients.
    run_across(&hosts, tmp.path(), "router", "client");
}
