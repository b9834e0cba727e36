//! The real-time loop: ticks follow the wall clock at `run.rate_hz` ([`super::clock`] says when
//! each is due and counts late ones); a robot without a fresh command when its tick is due keeps
//! its previous one, and the miss is counted.

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Result;
use arena_sim::Command;

use super::serve::Server;

impl Server {
    /// Publishes tick 0, then for each tick handles events (in slices of at most 50 ms) until
    /// the clock says it is due, and advances with the commands received, each missing one
    /// replaced by the robot's previous command. A pause holds the tick; resuming gives it a
    /// full period. A late tick is counted in the summary's `late_ticks` and logged.
    pub(super) fn run_realtime(&mut self) -> Result<()> {
        let mut held = vec![Command::default(); self.robot_count()];
        self.publish_observations();
        while !self.done() {
            if let Some(overrun) = self.clock.begin_tick() {
                let late_ticks = self.clock.late_ticks();
                self.records.summary.late_ticks = late_ticks;
                // The first few and then every thousandth, so a slow machine cannot flood the log.
                if late_ticks <= 5 || late_ticks.is_multiple_of(1000) {
                    tracing::warn!(
                        "tick {} is late: it began {:.1} ms past its deadline; {late_ticks} so far",
                        self.world.tick(),
                        overrun.as_secs_f64() * 1e3
                    );
                }
            }
            loop {
                let left = self.clock.time_left();
                if left.is_zero() && !self.paused {
                    break;
                }
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let wait = if self.paused {
                    Duration::from_millis(50)
                } else {
                    left
                };
                let was_paused = self.paused;
                self.next_event(wait.min(Duration::from_millis(50)));
                if was_paused && !self.paused {
                    self.clock.restart();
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
            self.records.summary.superseded_publications = self.link.outbox.superseded();
            let commands = held.clone();
            self.advance(&commands)?;
        }
        Ok(())
    }
}
