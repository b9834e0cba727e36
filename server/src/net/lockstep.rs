//! The lockstep loop: tick n+1 starts when every robot has answered tick n, so a run's records do
//! not depend on how fast anything is.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use arena_sim::Command;

use super::serve::Server;

impl Server {
    /// Publishes tick 0, then for each tick waits (handling events in slices of at most 50 ms)
    /// for one valid command per robot, and advances. A pause holds the tick and restarts the
    /// agent timeout; a robot silent for `run.agent_timeout_secs` fails the run.
    pub(super) fn run_lockstep(&mut self) -> Result<()> {
        self.publish_observations();
        while !self.done() {
            let mut wait_started = Instant::now();
            while self.commands.iter().any(Option::is_none) || self.paused {
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let was_paused = self.paused;
                self.next_event(Duration::from_millis(50));
                if self.paused || was_paused {
                    wait_started = Instant::now();
                }
                let waited = wait_started.elapsed();
                if self.last_status.elapsed().as_secs_f64() >= self.config.run.status_period_secs {
                    self.publish_status(if self.paused { "paused" } else { "waiting" });
                }
                if waited.as_secs_f64() > self.config.run.agent_timeout_secs {
                    let missing = self.missing();
                    return Err(anyhow!(
                        "no command from robot(s) {missing:?} for tick {} within {} s \
                         (attached agents: {:?}); is an agent running for each robot?",
                        self.world.tick(),
                        self.config.run.agent_timeout_secs,
                        self.attached_list()
                    ));
                }
            }
            let commands: Vec<Command> = self
                .commands
                .iter()
                .map(|c| c.unwrap_or_default())
                .collect();
            self.advance(&commands)?;
        }
        Ok(())
    }
}
