//! One full lockstep run of the server with `straight` agents as threads, each role with its own
//! Zenoh session over loopback: shared by the lockstep bench (`benches/lockstep.rs`) and the
//! allocation test (`tests/tick_alloc.rs`), which include this file.

use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::Arc;
use std::time::Duration;

use arena_agent_rs::link::{self, LinkOptions};
use arena_agent_rs::policy::Straight;
use arena_server::config::ServerConfig;
use arena_server::net::{self, Listening, Outcome, ServeOptions};
use arena_transport::{ConnectArgs, Role, LOOPBACK_ANY_PORT};

/// Runs `config` (its robot count of agents, each driving straight at `speed_mps`) in a
/// temporary directory: `run` is given the listening server and runs it (on the calling
/// thread); the agents are joined before the outcome is returned.
pub fn straight_run(
    config: ServerConfig,
    speed_mps: f64,
    run: impl FnOnce(Listening) -> anyhow::Result<Outcome>,
) -> Outcome {
    let robots = config.sim.robot_count;
    let dir = tempfile::tempdir().unwrap();
    let listening = net::listen(ServeOptions {
        config,
        connect: ConnectArgs::loopback(Role::Server, LOOPBACK_ANY_PORT),
        out_dir: dir.path().join("run"),
        progress: Arc::new(AtomicU64::new(0)),
        cancel: Arc::new(AtomicBool::new(false)),
        ros2: None,
        foxglove: None,
    })
    .unwrap();
    let endpoint = listening.endpoint(LOOPBACK_ANY_PORT).unwrap();
    let agents: Vec<_> = (0..robots)
        .map(|robot| {
            let opts = LinkOptions {
                robot,
                connect: ConnectArgs::loopback(Role::Agent, &endpoint),
                wait_server: Duration::from_secs(30),
            };
            std::thread::spawn(move || {
                link::run(
                    &opts,
                    &mut Straight {
                        linear_mps: speed_mps,
                    },
                )
                .unwrap();
            })
        })
        .collect();
    let outcome = run(listening).unwrap();
    for agent in agents {
        agent.join().unwrap();
    }
    outcome
}
