//! What several tests share: control queries, whole plain runs, the secure profile's
//! credentials, undecodable commands, the messages of a `run.mcap` and the JSON lines and hex
//! that the ROS 2 and Foxglove clients write.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use arena_protocol::keys::{self, ControlOp};
use arena_records::{read_csv, RunStatus, RunSummary, TickRow};
use arena_tests::{endpoint, summary, Launch, Proc};
use zenoh::Wait;

/// Sends a control query and returns the JSON reply.
pub fn control(session: &zenoh::Session, op: ControlOp) -> Result<serde_json::Value> {
    control_with(session, op, "")
}

/// Sends a control query with `payload` and returns the JSON reply; an error reply is an `Err`
/// carrying the server's message.
pub fn control_with(
    session: &zenoh::Session,
    op: ControlOp,
    payload: &str,
) -> Result<serde_json::Value> {
    let replies = session
        .get(keys::control(keys::DEFAULT_PREFIX, op))
        .payload(payload)
        .timeout(Duration::from_secs(5))
        .wait()
        .map_err(|e| anyhow!("control query: {e}"))?;
    let reply = replies
        .recv()
        .map_err(|e| anyhow!("no reply to control/{}: {e}", op.as_str()))?;
    let sample = reply.result().map_err(|e| {
        anyhow!(
            "control/{} failed: {}",
            op.as_str(),
            String::from_utf8_lossy(&e.payload().to_bytes())
        )
    })?;
    Ok(serde_json::from_slice(&sample.payload().to_bytes())?)
}

/// The server of [`plain_run`]: `arena serve` on `port`, `ticks` ticks of `seed`, lidar noise
/// 0.01 m, records in `out` (its log beside them).
pub fn plain_server(out: &Path, port: u16, ticks: u64, seed: u64) -> Result<Proc> {
    Launch::serve()
        .listen(&endpoint(port))
        .ticks(ticks)
        .seed(seed)
        .out(out)
        .args(["--lidar-noise-std-m", "0.01"])
        .start(&out.with_extension("server.log"))
}

/// Runs a whole `arena serve` + 2 agents experiment and returns when the server exits.
pub fn plain_run(dir: &Path, ticks: u64, seed: u64) -> Result<()> {
    let port = arena_tests::free_port();
    let out = dir.join("run");
    let mut server = plain_server(&out, port, ticks, seed)?;
    let mut agents = Vec::new();
    for robot in 0..2 {
        agents.push(
            Launch::random_agent(robot, seed + 1 + robot as u64, &endpoint(port))
                .name(format!("agent {robot} (a)"))
                .start(&dir.join(format!("agent_{robot}_a.log")))?,
        );
    }
    let status = server.wait(Duration::from_secs(120))?;
    anyhow::ensure!(status.success(), "server failed: {}", server.log_text());
    for agent in &mut agents {
        let status = agent.wait(Duration::from_secs(20))?;
        anyhow::ensure!(
            status.success(),
            "{} failed: {}",
            agent.name,
            agent.log_text()
        );
    }
    Ok(())
}

/// Makes the secure profile's credentials for `robots` robots in `dir` with `arena certs`
/// (certificates for 127.0.0.1 and localhost, passwords, each user's Zenoh configuration).
pub fn make_certs(dir: &Path, robots: usize) -> Result<()> {
    let mut certs = Launch::arena("certs")
        .robots(robots)
        .arg(dir.display().to_string())
        .start(&dir.with_extension("certs.log"))?;
    let status = certs.wait(Duration::from_secs(30))?;
    anyhow::ensure!(status.success(), "arena certs failed: {}", certs.log_text());
    Ok(())
}

/// `user`'s password in the `users.txt` of a directory made by [`make_certs`].
pub fn password(dir: &Path, user: &str) -> Result<String> {
    let text = std::fs::read_to_string(dir.join("users.txt"))?;
    text.lines()
        .filter_map(|l| l.split_once(':'))
        .find(|(u, _)| *u == user)
        .map(|(_, p)| p.to_string())
        .ok_or_else(|| anyhow!("no {user} in {}", dir.display()))
}

/// Undecodable commands being sent by [`garbage_commands`]; [`finish_under_garbage`] stops them.
pub struct Garbage {
    stop: Arc<AtomicBool>,
    sender: std::thread::JoinHandle<()>,
}

/// Starts sending undecodable commands on robot 0's and robot 1's `cmd_vel` (`0xdead`) from
/// `both`, and on robot 1's (`0xbeef`) from `robot_1`, every 5 ms until stopped (15 s at most):
/// what reaches the server shows up as `rejected_undecodable` in its summary.
pub fn garbage_commands(both: zenoh::Session, robot_1: zenoh::Session) -> Garbage {
    let stop = Arc::new(AtomicBool::new(false));
    let stopped = stop.clone();
    let sender = std::thread::spawn(move || {
        for _ in 0..3000 {
            if stopped.load(Ordering::Relaxed) {
                break;
            }
            for robot in [0, 1] {
                let _ = both
                    .put(keys::cmd_vel(keys::DEFAULT_PREFIX, robot), vec![0xde, 0xad])
                    .wait();
            }
            let _ = robot_1
                .put(keys::cmd_vel(keys::DEFAULT_PREFIX, 1), vec![0xbe, 0xef])
                .wait();
            std::thread::sleep(Duration::from_millis(5));
        }
    });
    Garbage { stop, sender }
}

/// Waits (at most `timeout`) for `server` to end while `garbage` is sent, stops it, and checks
/// that the server and every agent succeeded and that the run in `out` completed `ticks`
/// ticks; returns its summary.
pub fn finish_under_garbage(
    server: &mut Proc,
    agents: &mut [Proc],
    garbage: Garbage,
    (out, ticks): (&Path, u64),
    timeout: Duration,
) -> RunSummary {
    let status = server.wait(timeout).unwrap();
    garbage.stop.store(true, Ordering::Relaxed);
    garbage.sender.join().unwrap();
    assert!(status.success(), "server failed:\n{}", server.log_text());
    for agent in agents {
        agent.expect_success(Duration::from_secs(30));
    }
    let s = summary(out).unwrap();
    assert_eq!(s.status, RunStatus::Completed);
    assert_eq!(s.ticks_completed, ticks);
    s
}

/// The messages of `topic` in a `run.mcap`, by log time (ns): their CDR bytes.
pub fn mcap_messages(path: &Path, topic: &str) -> Result<BTreeMap<u64, Vec<u8>>> {
    let bytes = std::fs::read(path)?;
    let mut out = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes)? {
        let message = message?;
        if message.channel.topic == topic {
            out.insert(message.log_time, message.data.into_owned());
        }
    }
    Ok(out)
}

/// The bytes of a hex string (as the clients write payloads).
pub fn unhex(hex: &str) -> Vec<u8> {
    (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect()
}

/// The JSON values of a file of JSON lines.
pub fn json_lines(path: &Path) -> Result<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    text.lines().map(|l| Ok(serde_json::from_str(l)?)).collect()
}

/// Checks that robot `robot` of the lockstep run in `run_dir` (`ticks` ticks, completed) took
/// the commands an outside client wrote to `commands` (JSON lines of `tick`, `linear_mps`,
/// `angular_radps`): one per observation, and its rows of `ticks.csv` those, tick by tick, none
/// rejected or duplicated.
pub fn assert_driven_by(run_dir: &Path, robot: usize, ticks: u64, commands: &Path) -> Result<()> {
    let commands: BTreeMap<u64, (f64, f64)> = json_lines(commands)?
        .into_iter()
        .map(|c| {
            Ok((
                c["tick"].as_u64().context("tick")?,
                (
                    c["linear_mps"].as_f64().context("linear")?,
                    c["angular_radps"].as_f64().context("angular")?,
                ),
            ))
        })
        .collect::<Result<_>>()?;
    assert_eq!(
        commands.keys().copied().collect::<Vec<_>>(),
        (0..ticks).collect::<Vec<_>>(),
        "one command per observation"
    );
    let rows: Vec<TickRow> = read_csv(&run_dir.join("ticks.csv"))?.context("ticks.csv")?;
    let driven: Vec<&TickRow> = rows.iter().filter(|r| r.robot == robot).collect();
    assert_eq!(driven.len(), ticks as usize);
    for row in driven {
        assert_eq!(
            Some(&(row.cmd_linear_mps, row.cmd_angular_radps)),
            commands.get(&row.tick),
            "tick {}",
            row.tick
        );
    }
    let summary = summary(run_dir)?;
    assert_eq!(summary.status, RunStatus::Completed);
    assert_eq!(summary.robots[robot].rejected(), 0);
    assert_eq!(summary.robots[robot].duplicates, 0);
    Ok(())
}

/// `arena run --ros2 --ros2-agent 1` into `run_dir`: `ticks` lockstep ticks, 2 robots, seed 5,
/// robot 0 an Arena agent (`straight`), robot 1 waiting for an agent from outside.
pub fn driven_from_outside(ticks: u64, run_dir: &Path) -> Launch {
    Launch::run()
        .robots(2)
        .ticks(ticks)
        .seed(5)
        .policy("straight")
        .out(run_dir)
        .quiet()
        .args(["--ros2", "--ros2-agent", "1"])
}
