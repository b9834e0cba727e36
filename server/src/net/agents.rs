//! What agents send: commands (validated, one per robot and tick), telemetry (scored for
//! self-identification) and liveliness tokens (attach, leave, re-send the current tick).

use arena_protocol::telemetry::Telemetry;

use super::command::{check_command, Reject};
use super::link::Topic;
use super::serve::Server;
use arena_bag::observe;

impl Server {
    /// Validates a command for the current tick and keeps the first valid one per robot;
    /// everything else is counted (rejects by kind, duplicates).
    pub(super) fn on_command(&mut self, robot: usize, payload: &[u8]) {
        let stamp = observe::tick_stamp(self.world.tick(), self.config.sim.period_secs);
        let counters = &mut self.records.summary.robots[robot];
        match check_command(payload, stamp, &self.config.sim) {
            Ok(command) => {
                if self.commands[robot].is_some() {
                    counters.duplicates += 1;
                } else {
                    self.commands[robot] = Some(command);
                    if self.mcap.is_some() {
                        let mut bytes = self.spare_command_bytes.pop().unwrap_or_default();
                        bytes.clear();
                        bytes.extend_from_slice(payload);
                        self.command_bytes[robot] = Some(bytes);
                    }
                }
            }
            // The answer to the previous tick's observation, repeated for a re-send of it that
            // arrived after that tick was decided: a late duplicate, not a wrong command.
            Err(Reject::WrongStamp { got, .. })
                if self.answered_previous[robot]
                    && self.world.tick() > 0
                    && got
                        == observe::tick_stamp(
                            self.world.tick() - 1,
                            self.config.sim.period_secs,
                        ) =>
            {
                counters.duplicates += 1;
            }
            Err(reject) => self.count_reject(robot, &reject),
        }
    }

    /// Counts a rejected command of `robot` by kind, logging the first few.
    pub(super) fn count_reject(&mut self, robot: usize, reject: &Reject) {
        let counters = &mut self.records.summary.robots[robot];
        match reject {
            Reject::Undecodable(_) => counters.rejected_undecodable += 1,
            Reject::NonFinite(_) => counters.rejected_non_finite += 1,
            Reject::OutOfRange { .. } => counters.rejected_out_of_range += 1,
            Reject::WrongStamp { .. } => counters.rejected_wrong_stamp += 1,
        }
        let rejected = counters.rejected();
        // Log the first few and then every thousandth, so garbage cannot flood the log.
        if rejected <= 5 || rejected.is_multiple_of(1000) {
            tracing::warn!("robot {robot}: command rejected ({reject}); {rejected} so far");
        }
    }

    /// Keeps the current tick's telemetry of `robot` with its self-identification score;
    /// anything else is counted as rejected.
    pub(super) fn on_telemetry(&mut self, robot: usize, payload: &[u8]) {
        match Telemetry::decode(payload) {
            Ok(t) if t.tick == self.world.tick() => {
                let ids = self.world.shuffled_ids();
                let correct = t.self_index.map(|i| ids.get(i) == Some(&robot));
                self.telemetry[robot] = Some((t, correct));
            }
            Ok(_) | Err(_) => self.records.summary.telemetry_rejected += 1,
        }
    }

    /// An agent's token appeared or went: counts it, and re-sends the current observation to an
    /// agent that has not answered this tick yet.
    pub(super) fn on_token(&mut self, robot: usize, alive: bool) {
        if robot >= self.robot_count() {
            tracing::warn!("an agent attached to robot {robot}, which does not exist");
            return;
        }
        let counters = &mut self.records.summary.robots[robot];
        if alive {
            counters.joins += 1;
            self.attached[robot] = true;
            tracing::info!(
                "agent of robot {robot} attached at tick {}",
                self.world.tick()
            );
            if self.commands[robot].is_none() && !self.obs_bytes[robot].is_empty() {
                // A subscriber that joins late misses earlier puts: send it the current tick.
                let bytes = self.obs_bytes[robot].clone();
                self.link.put(Topic::Obs(robot), bytes);
            }
        } else {
            counters.leaves += 1;
            self.attached[robot] = false;
            tracing::warn!("agent of robot {robot} left at tick {}", self.world.tick());
        }
        self.publish_status(arena_protocol::control::RunState::Waiting);
    }
}
