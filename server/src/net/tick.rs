//! The work of one tick, shared by both loops: step the world, publish the next observations and
//! the ground truth, record (`ticks.csv` and the rest, and `run.mcap`).

use std::sync::atomic::Ordering;

use anyhow::Result;
use arena_protocol::cdr::CdrMessage;
use arena_sim::Command;

use super::link::Topic;
use super::profile::Phase;
use super::serve::Server;
use arena_bag::observe;
use arena_bag::write::TickRecord;

impl Server {
    /// Encodes and publishes the current tick's observation of every robot, keeping the bytes
    /// for re-sending to an agent that (re)joins and the observations (for `run.mcap` and the
    /// ROS 2 mirror): both written over the last tick's buffers.
    pub(super) fn publish_observations(&mut self) {
        let mut lap = self.profile.start();
        for robot in 0..self.robot_count() {
            let observation = &mut self.observations[robot];
            arena_step::observation_into(observation, &self.world, &self.episodes, robot);
            self.profile.lap(Phase::Observation, &mut lap);
            let buf = &mut self.obs_bytes[robot];
            buf.clear();
            observation.encode_into(buf);
            self.profile.lap(Phase::Encoding, &mut lap);
            self.link.put(Topic::Obs(robot), buf.clone());
            self.profile.lap(Phase::Publishing, &mut lap);
        }
        if self.ros2.is_some() {
            self.publish_ros2();
        }
    }

    /// Steps the world with `commands` — or, at an episode's last tick, respawns it for the
    /// next episode without applying them (docs/design.md §4.9) — publishes the next tick's
    /// observations, then records the tick: recording and ground truth happen while the agents
    /// compute their next answer, off the lockstep critical path. In the steady state it
    /// allocates nothing itself: every per-tick buffer is the server's, reused.
    pub(super) fn advance(&mut self, commands: &[Command]) -> Result<()> {
        let mut lap = self.profile.start();
        let tick = self.world.tick();
        let stamp = observe::tick_stamp(tick, self.config.sim.period_secs);
        let watched = self.config.run.publish_truth
            && self
                .watch
                .due(self.clock.now(), tick + 1 == self.config.run.ticks);
        if watched {
            // This tick's observations, beside this tick's truth: a viewer draws a scan at the
            // pose it was taken from.
            for (robot, bytes) in self.obs_bytes.iter().enumerate() {
                self.link.put(Topic::TruthObs(robot), bytes.clone());
            }
            self.profile.lap(Phase::Truth, &mut lap);
        }
        self.before.clear();
        self.before
            .extend((0..self.attached.len()).map(|r| *self.world.truth(r)));
        self.profile.lap(Phase::Other, &mut lap);
        let advanced = arena_step::advance_world(&mut self.world, &mut self.episodes, commands)?;
        self.profile.lap(Phase::Physics, &mut lap);
        if let Some(ended) = &advanced.ended {
            tracing::info!(
                "episode {} ended at tick {tick} ({}); episode {} from seed {}",
                ended.episode,
                ended.end,
                self.episodes.episode,
                self.episodes.seed
            );
            self.records.record_episode(ended)?;
        }
        let events = advanced.events;
        for (answered, command) in self.answered_previous.iter_mut().zip(&mut self.commands) {
            *answered = command.take().is_some();
        }
        // This tick's commands, telemetry and observations move to the recording side; the
        // buffers they leave are the next tick's.
        for (recorded, received) in self
            .recorded_commands
            .iter_mut()
            .zip(&mut self.command_bytes)
        {
            if let Some(spare) = recorded.take() {
                self.spare_command_bytes.push(spare);
            }
            *recorded = received.take();
        }
        std::mem::swap(&mut self.telemetry, &mut self.recorded_telemetry);
        self.telemetry.iter_mut().for_each(|t| *t = None);
        std::mem::swap(&mut self.observations, &mut self.recorded_observations);
        self.profile.lap(Phase::Other, &mut lap);
        if !self.done() {
            self.publish_observations();
        }
        let mut lap = self.profile.start();
        let telemetry = &self.recorded_telemetry;
        if self.config.run.publish_truth {
            self.watch.count(tick, &events, telemetry);
        }
        if watched {
            let truth = self
                .watch
                .message(&self.config.sim, tick, &self.before, &events);
            self.link.put(Topic::Truth, truth.encode());
        }
        self.profile.lap(Phase::Truth, &mut lap);
        // The same reward function the agents use, on the noiseless ground truth; none at an
        // episode's last tick, whose command was not applied.
        let reward = arena_core::RewardConfig {
            collision_threshold_m: self.config.run.reward_collision_m,
            near_threshold_m: self.config.run.reward_near_m,
            ..arena_core::RewardConfig::default()
        };
        self.truth_rewards.clear();
        self.truth_rewards.extend(
            (0..self.attached.len()).map(|r| reward.reward(self.world.truth(r).frontal_min_m)),
        );
        let truth_rewards = advanced.ended.is_none().then_some(&self.truth_rewards[..]);
        self.records
            .record_tick(tick, &self.before, commands, &events, telemetry)?;
        self.profile.lap(Phase::Records, &mut lap);
        self.records
            .record_metrics(tick, &events, truth_rewards, telemetry)?;
        self.profile.lap(Phase::Metrics, &mut lap);
        if let Some(mcap) = &mut self.mcap {
            mcap.record_tick(&TickRecord {
                tick,
                stamp,
                observations: &self.recorded_observations,
                commands: &self.recorded_commands,
                truth: &self.before,
            })?;
        }
        self.profile.lap(Phase::Mcap, &mut lap);
        let completed = tick + 1;
        if completed == 1 {
            self.records.set_startup_secs(self.elapsed_secs());
        }
        self.opts_progress.store(completed, Ordering::Relaxed);
        if completed.is_multiple_of(self.config.run.flush_every_ticks) {
            // run.mcap first, so that it always holds at least the ticks of ticks.csv: the
            // records' writer appends ticks.csv once run.mcap's writer has flushed.
            self.profile.lap(Phase::Other, &mut lap);
            let mcap_flushed = match &mut self.mcap {
                Some(mcap) => Some(mcap.request_flush()?),
                None => None,
            };
            self.profile.lap(Phase::Mcap, &mut lap);
            self.records.flush(self.elapsed_secs(), mcap_flushed)?;
            self.profile.lap(Phase::Records, &mut lap);
        }
        self.profile.lap(Phase::Other, &mut lap);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use arena_bag::observe;
    use arena_core::{derive_seed, SeedPurpose};
    use arena_protocol::cdr::CdrMessage;
    use arena_records::{read_csv, EpisodeEnd, EpisodeRow, RunStatus, TickRow};
    use arena_sim::{Command, SimConfig, World};

    use super::super::clock::ManualClock;
    use super::super::memory::{config, observations, scripted_command, server, MemoryLink};

    /// `run.episode_ticks = 4` over 10 ticks: episodes [0, 3], [4, 7], [8, 9]. The final
    /// observation of each full episode says `truncated`, its answers are recorded but not
    /// applied, and the next tick is the first of the next episode, respawned from its derived
    /// seed: every observation is that of a world stepped with the applied commands and
    /// respawned at the boundaries (docs/design.md §4.9).
    #[test]
    fn an_episode_ends_on_its_truncated_observation_and_the_next_starts_respawned() {
        const TICKS: u64 = 10;
        const EPISODE: u64 = 4;
        let dir = tempfile::tempdir().unwrap();
        let mut config = config(TICKS);
        config.run.episode_ticks = EPISODE;
        let sim = config.sim.clone();
        let time = ManualClock::new();
        let link = MemoryLink::new(
            2,
            &time,
            Box::new(|robot, tick| Some((Duration::from_millis(5), scripted_command(robot, tick)))),
        );
        let log = link.log();
        let outcome = server(config, dir.path(), link, &time).run().unwrap();
        assert_eq!(outcome.summary.status, RunStatus::Completed);
        let log = log.lock().unwrap().clone();

        let seed_of = |episode: u32| match episode {
            0 => sim.seed,
            e => derive_seed(sim.seed, SeedPurpose::Episode, u64::from(e)),
        };
        let mut world = World::new(sim.clone()).unwrap();
        let observations = observations(&log);
        assert_eq!(observations.len(), 2 * TICKS as usize);
        for (i, (_, robot, obs)) in observations.iter().enumerate() {
            let tick = i as u64 / 2;
            let episode = (tick / EPISODE) as u32;
            let last = tick % EPISODE == EPISODE - 1;
            assert_eq!(
                (obs.tick, *robot, obs.episode, obs.truncated),
                (tick, i % 2, episode, last),
                "publication {i}"
            );
            assert_eq!(
                obs.encode(),
                observe::observation(&world, *robot, episode, last).encode(),
                "tick {tick}, robot {robot}"
            );
            if *robot == 1 {
                if last {
                    world.respawn(seed_of(episode + 1)).unwrap();
                } else {
                    let commands: Vec<Command> =
                        (0..2).map(|r| scripted_command(r, tick)).collect();
                    world.step(&commands).unwrap();
                }
            }
        }
        // The first tick of an episode is the world that seed builds, at that tick.
        let fresh = World::new(SimConfig {
            seed: seed_of(1),
            ..sim.clone()
        })
        .unwrap();
        let first = &observations[2 * EPISODE as usize].2;
        let fresh = observe::observation(&fresh, 0, 1, false);
        assert_eq!(
            (&first.scan.ranges, &first.poses.poses),
            (&fresh.scan.ranges, &fresh.poses.poses)
        );

        let episodes: Vec<EpisodeRow> = read_csv(&outcome.dir.join("episodes.csv"))
            .unwrap()
            .unwrap();
        let row = |episode: u32, first_tick, last_tick, end| EpisodeRow {
            episode,
            seed: seed_of(episode),
            first_tick,
            last_tick,
            end,
        };
        assert_eq!(
            episodes,
            [
                row(0, 0, 3, EpisodeEnd::Truncated),
                row(1, 4, 7, EpisodeEnd::Truncated),
                row(2, 8, 9, EpisodeEnd::RunEnd),
            ]
        );
        // Row 3 records the answers received, though they were not applied.
        let rows: Vec<TickRow> = read_csv(&outcome.dir.join("ticks.csv")).unwrap().unwrap();
        let row3 = rows.iter().find(|r| (r.tick, r.robot) == (3, 1)).unwrap();
        let answer = scripted_command(1, 3);
        assert_eq!(
            (row3.cmd_linear_mps, row3.cmd_angular_radps),
            (answer.linear_mps, answer.angular_radps)
        );
        assert!(row3.contacts.is_empty() && row3.min_robot_distance_m == f64::INFINITY);
    }
}
