//! The real-time loop: ticks follow the wall clock at `run.rate_hz`; a robot without a fresh
//! command when its tick is due keeps its previous one, and the miss is counted.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Result;
use arena_sim::Command;

use super::serve::Server;

impl Server {
    pub(super) fn run_realtime(&mut self) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / self.config.run.rate_hz);
        let mut held = vec![Command::default(); self.robot_count()];
        let mut deadline = Instant::now() + period;
        self.publish_observations();
        while !self.done() {
            loop {
                let now = Instant::now();
                if now >= deadline && !self.paused {
                    break;
                }
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let wait = if self.paused {
                    Duration::from_millis(50)
                } else {
                    deadline - now
                };
                let was_paused = self.paused;
                self.next_event(wait.min(Duration::from_millis(50)));
                if was_paused && !self.paused {
                    deadline = Instant::now() + period;
                }
                if self.last_status.elapsed().as_secs_f64() >= self.config.run.status_period_secs {
                    self.publish_status(if self.paused { "paused" } else { "running" });
                }
            }
            for (robot, command) in self.commands.iter().enumerate() {
                match command {
                    Some(c) => held[robot] = *c,
                    None => self.records.summary.robots[robot].missed_deadlines += 1,
                }
            }
            let commands = held.clone();
            self.advance(&commands)?;
            deadline += period;
            let now = Instant::now();
            if deadline < now {
                // Too slow to keep up: start the next period now rather than bursting.
                deadline = now + period;
            }
        }
        Ok(())
    }
}
