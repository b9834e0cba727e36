//! The work of one tick, shared by both loops: step the world, publish the next observations and
//! the ground truth, record (`ticks.csv` and the rest, and `run.mcap`).

use std::sync::atomic::Ordering;

use anyhow::{Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_sim::{Command, RobotTruth};

use super::outbox::Topic;
use super::serve::Server;
use arena_bag::observe;
use arena_bag::write::TickRecord;

impl Server {
    /// Encodes and publishes the current tick's observation of every robot, keeping the bytes
    /// for re-sending to an agent that (re)joins (and the observations, for `run.mcap`).
    pub(super) fn publish_observations(&mut self) {
        self.observations.clear();
        for robot in 0..self.robot_count() {
            let buf = &mut self.obs_bytes[robot];
            buf.clear();
            let observation = observe::observation(
                &self.world,
                robot,
                self.episodes.episode,
                self.episodes.truncates_at(self.world.tick()),
            );
            observation.encode_into(buf);
            self.link.outbox.put(Topic::Obs(robot), buf.clone());
            if self.mcap.is_some() {
                self.observations.push(observation);
            }
        }
    }

    /// Steps the world with `commands` — or, at an episode's last tick, respawns it for the
    /// next episode without applying them (docs/design.md §4.9) — publishes the next tick's
    /// observations, then records the tick: recording and ground truth happen while the agents
    /// compute their next answer, off the lockstep critical path.
    pub(super) fn advance(&mut self, commands: &[Command]) -> Result<()> {
        let tick = self.world.tick();
        let stamp = observe::tick_stamp(tick, self.config.sim.period_secs);
        let watched =
            self.config.run.publish_truth && self.watch.due(tick + 1 == self.config.run.ticks);
        if watched {
            // This tick's observations, beside this tick's truth: a viewer draws a scan at the
            // pose it was taken from.
            for (robot, bytes) in self.obs_bytes.iter().enumerate() {
                self.link.outbox.put(Topic::TruthObs(robot), bytes.clone());
            }
        }
        let before: Vec<RobotTruth> = (0..self.robot_count())
            .map(|r| *self.world.truth(r))
            .collect();
        let boundary = self.episodes.boundary(tick);
        let events = match boundary {
            None => self
                .world
                .step(commands)
                .context("simulation step failed")?,
            Some((end, seed)) => {
                let events = self
                    .world
                    .respawn(seed)
                    .with_context(|| format!("cannot respawn the world from seed {seed}"))?;
                let ended = self.episodes.begin_next(tick, end, seed);
                tracing::info!(
                    "episode {} ended at tick {tick} ({end}); episode {} from seed {seed}",
                    ended.episode,
                    self.episodes.episode
                );
                self.records.record_episode(&ended)?;
                events
            }
        };
        self.commands.iter_mut().for_each(|c| *c = None);
        let command_bytes: Vec<Option<Vec<u8>>> =
            self.command_bytes.iter_mut().map(Option::take).collect();
        let observations = std::mem::take(&mut self.observations);
        if !self.done() {
            self.publish_observations();
        }
        let telemetry: Vec<_> = self.telemetry.iter_mut().map(Option::take).collect();
        if self.config.run.publish_truth {
            self.watch.count(tick, &events, &telemetry);
        }
        if watched {
            let truth = self.watch.message(&self.config.sim, tick, &before, &events);
            self.link.outbox.put(Topic::Truth, truth.encode());
        }
        // The same reward function the agents use, on the noiseless ground truth; none at an
        // episode's last tick, whose command was not applied.
        let reward = arena_core::RewardConfig {
            collision_threshold_m: self.config.run.reward_collision_m,
            near_threshold_m: self.config.run.reward_near_m,
            ..arena_core::RewardConfig::default()
        };
        let truth_rewards: Option<Vec<f64>> = boundary.is_none().then(|| {
            (0..self.robot_count())
                .map(|r| reward.reward(self.world.truth(r).frontal_min_m))
                .collect()
        });
        self.records.record_tick(
            tick,
            &before,
            commands,
            &events,
            truth_rewards.as_deref(),
            &telemetry,
        )?;
        if let Some(mcap) = &mut self.mcap {
            mcap.record_tick(&TickRecord {
                tick,
                stamp,
                observations: &observations,
                commands: &command_bytes,
                truth: &before,
            })?;
        }
        let completed = tick + 1;
        if completed == 1 {
            self.records
                .set_startup_secs(self.started.elapsed().as_secs_f64());
        }
        self.opts_progress.store(completed, Ordering::Relaxed);
        if completed.is_multiple_of(self.config.run.flush_every_ticks) {
            // run.mcap first, so that it always holds at least the ticks of ticks.csv.
            if let Some(mcap) = &mut self.mcap {
                mcap.flush()?;
            }
            self.records.flush(self.started.elapsed().as_secs_f64())?;
        }
        Ok(())
    }
}
