//! The batched in-process mode: N independent arenas of R robots, stepped for one array of
//! commands in one call, without a network.
//!
//! Each arena is what `arena serve --seed S --episode-ticks E` serves in lockstep: the world
//! [`World::new`] builds from the configuration with seed S, advanced tick by tick by
//! [`advance_world`] (so the same reflex, lidar noise stream, respawns and episode seeds), and
//! each robot's observation is [`observation`], the server's message. From it each robot gets
//! what `RobotEnv` gives: self-identification ([`SelfIdentifier`], reset at each new episode),
//! the state vector ([`build_state`]) and the reward R of the action from the next scan
//! ([`RewardConfig::reward_for_scan`]).
//!
//! One [`Batch::step`] is one tick of every arena. At an episode's last tick (the observation
//! said `truncated`) the commands are not applied, the world respawns and the step returns the
//! first observation of the next episode with reward 0: Gymnasium's next-step autoreset.

use std::panic::AssertUnwindSafe;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use anyhow::{anyhow, bail, Context, Result};
use arena_core::{
    build_state, IdentifyConfig, Pose2, RewardConfig, SelfIdentifier, StateConfig, STATE_LEN,
};
use arena_protocol::msg::{Observation, Pose};
use arena_sim::{Command, SimConfig, World};

use crate::{advance_world, observation, within_limits, Episodes};

/// What every arena of a batch shares.
#[derive(Clone, Debug)]
pub struct BatchConfig {
    /// The world (`[sim]` of the server's configuration); its seed is replaced by each arena's.
    pub sim: SimConfig,
    /// Ticks per episode (`run.episode_ticks`, `arena serve --episode-ticks`); 0: one continuing
    /// episode.
    pub episode_ticks: u64,
    /// The state vector's normalisers and pose order (`RobotEnv`'s `pose_order`).
    pub state: StateConfig,
    /// The reward R.
    pub reward: RewardConfig,
    /// Self-identification (`RobotEnv` builds it with the state's arena side and range).
    pub identify: IdentifyConfig,
}

impl Default for BatchConfig {
    /// The paper's world and the defaults of `RobotEnv`, continuing episodes.
    fn default() -> Self {
        BatchConfig::new(SimConfig::default(), 0)
    }
}

impl BatchConfig {
    /// `sim` with `episode_ticks`, and `RobotEnv`'s state, reward and identification.
    pub fn new(sim: SimConfig, episode_ticks: u64) -> BatchConfig {
        let state = StateConfig::default();
        let identify = IdentifyConfig {
            arena_side_m: state.arena_side_m,
            range_max_m: state.range_max_m,
            ..IdentifyConfig::default()
        };
        BatchConfig {
            sim,
            episode_ticks,
            state,
            reward: RewardConfig::default(),
            identify,
        }
    }
}

/// A wire pose as the agents read it: position and the quaternion's yaw.
fn pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.position.x, p.position.y, p.orientation.yaw_rad())
}

/// One arena: its world, its episodes, each robot's identifier and current observation.
pub struct Arena {
    world: World,
    episodes: Episodes,
    identifiers: Vec<SelfIdentifier>,
    observations: Vec<Observation>,
}

/// One robot's outputs of a tick, written in place.
struct Out<'a> {
    states: &'a mut [f32],
    rewards: &'a mut [f64],
    truncated: &'a mut [bool],
}

impl Arena {
    /// The arena `arena serve --seed seed` starts: tick 0 of episode 0.
    pub fn new(config: &BatchConfig, seed: u64) -> Result<Arena> {
        let sim = SimConfig {
            seed,
            ..config.sim.clone()
        };
        let robots = sim.robot_count;
        let world =
            World::new(sim).with_context(|| format!("cannot build the world of seed {seed}"))?;
        let episodes = Episodes::new(seed, config.episode_ticks, u64::MAX);
        let mut arena = Arena {
            world,
            episodes,
            identifiers: (0..robots)
                .map(|_| SelfIdentifier::new(config.identify))
                .collect(),
            observations: Vec::with_capacity(robots),
        };
        arena.observe();
        Ok(arena)
    }

    /// The world (ground truth: poses, scans, tick).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Robot `robot`'s observation of the current tick, as the server would publish it.
    pub fn observation(&self, robot: usize) -> &Observation {
        &self.observations[robot]
    }

    /// The current episode's number and seed.
    pub fn episode(&self) -> (u32, u64) {
        (self.episodes.episode, self.episodes.seed)
    }

    fn observe(&mut self) {
        self.observations.clear();
        for robot in 0..self.world.robot_count() {
            self.observations
                .push(observation(&self.world, &self.episodes, robot));
        }
    }

    /// Identification and state of every robot from the current observations.
    fn perceive(&mut self, config: &BatchConfig, states: &mut [f32]) -> Result<()> {
        for (robot, (obs, identifier)) in self
            .observations
            .iter()
            .zip(&mut self.identifiers)
            .enumerate()
        {
            let poses: Vec<Pose2> = obs.poses.poses.iter().map(pose2).collect();
            let odom = pose2(&obs.odom.pose.pose);
            let me = identifier.identify(odom, &obs.scan.ranges, &poses)?;
            let state = build_state(
                &config.state,
                obs.odom.twist.twist.linear.x,
                &obs.scan.ranges,
                &poses,
                me.self_index,
            )?;
            states[robot * STATE_LEN..(robot + 1) * STATE_LEN].copy_from_slice(&state);
        }
        Ok(())
    }

    /// One tick with `commands` (one per robot): see the module docs.
    fn step(&mut self, config: &BatchConfig, commands: &[Command], out: Out<'_>) -> Result<()> {
        let advanced = advance_world(&mut self.world, &mut self.episodes, commands)?;
        self.observe();
        if advanced.ended.is_some() {
            // A respawn: the odometry restarted from the new spawn poses.
            self.identifiers.iter_mut().for_each(SelfIdentifier::reset);
        }
        for (robot, obs) in self.observations.iter().enumerate() {
            out.rewards[robot] = if advanced.ended.is_some() {
                0.0
            } else {
                config.reward.reward_for_scan(&obs.scan.ranges)
            };
            out.truncated[robot] = obs.truncated;
        }
        self.perceive(config, out.states)
    }
}

/// A share of a batch's arenas, stepped by one thread: the arenas, their commands and their
/// rows of the outputs (robot r of the part's arena i is its row `i·R + r`). It moves to its
/// worker and back at each step (a move of its vectors, no copy), so the worker owns what it
/// steps and no state is shared between threads.
#[derive(Default)]
struct Part {
    arenas: Vec<Arena>,
    commands: Vec<Command>,
    states: Vec<f32>,
    rewards: Vec<f64>,
    truncated: Vec<bool>,
}

impl Part {
    /// A part for `arenas` arenas of `robots` robots, none built yet.
    fn with_rows(arenas: usize, robots: usize) -> Part {
        let rows = arenas * robots;
        Part {
            arenas: Vec::with_capacity(arenas),
            commands: vec![Command::default(); rows],
            states: vec![0.0; rows * STATE_LEN],
            rewards: vec![0.0; rows],
            truncated: vec![false; rows],
        }
    }

    fn step(&mut self, config: &BatchConfig, robots: usize) -> Result<()> {
        for (i, arena) in self.arenas.iter_mut().enumerate() {
            let rows = i * robots..(i + 1) * robots;
            arena.step(
                config,
                &self.commands[rows.clone()],
                Out {
                    states: &mut self.states[rows.start * STATE_LEN..rows.end * STATE_LEN],
                    rewards: &mut self.rewards[rows.clone()],
                    truncated: &mut self.truncated[rows],
                },
            )?;
        }
        Ok(())
    }
}

/// A persistent thread of a batch: parked in `recv` between steps, it steps each part it is
/// sent and sends it back with the result.
struct Worker {
    jobs: Option<SyncSender<Part>>,
    /// In a mutex only so that a batch is `Sync` (a receiver is not); never contended.
    done: Mutex<Receiver<(Part, Result<()>)>>,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    fn spawn(index: usize, config: Arc<BatchConfig>) -> Result<Worker> {
        // Capacity 1: one part in flight, no allocation per message.
        let (jobs, inbox) = sync_channel::<Part>(1);
        let (outbox, done) = sync_channel(1);
        let handle = std::thread::Builder::new()
            .name(format!("arena-batch-{index}"))
            .spawn(move || {
                let robots = config.sim.robot_count;
                while let Ok(mut part) = inbox.recv() {
                    let result =
                        std::panic::catch_unwind(AssertUnwindSafe(|| part.step(&config, robots)))
                            .unwrap_or_else(|_| Err(anyhow!("an arena's thread panicked")));
                    if outbox.send((part, result)).is_err() {
                        break;
                    }
                }
            })
            .context("cannot start a batch thread")?;
        Ok(Worker {
            jobs: Some(jobs),
            done: Mutex::new(done),
            handle: Some(handle),
        })
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing the channel ends the worker's loop.
        self.jobs = None;
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}

/// N arenas of R robots; robot r of arena i is row `i·R + r` of every output.
///
/// The arenas are split once, in order, into at most `threads` parts of `⌈N / threads⌉`
/// arenas; the first part is stepped by the calling thread, each other by its own persistent
/// thread, created with the batch, parked between steps and ended when the batch is dropped.
/// Each arena is stepped alone, so the results do not depend on the number of threads.
pub struct Batch {
    config: Arc<BatchConfig>,
    /// `parts[0]`: the calling thread's; `parts[k]`: `workers[k − 1]`'s.
    parts: Vec<Part>,
    workers: Vec<Worker>,
    n_arenas: usize,
    states: Vec<f32>,
    rewards: Vec<f64>,
    truncated: Vec<bool>,
    /// A worker that vanished took its arenas: every later step is refused.
    broken: bool,
}

impl Batch {
    /// `seeds.len()` arenas, arena i seeded `seeds[i]`, stepped over at most `threads` threads
    /// (at least one; the calling thread is one of them).
    pub fn new(config: BatchConfig, seeds: &[u64], threads: usize) -> Result<Batch> {
        if seeds.is_empty() {
            bail!("a batch needs at least one arena");
        }
        let robots = config.sim.robot_count;
        let n = seeds.len();
        let per_part = n.div_ceil(threads.clamp(1, n));
        let config = Arc::new(config);
        let parts: Vec<Part> = (0..n)
            .step_by(per_part)
            .map(|start| Part::with_rows(per_part.min(n - start), robots))
            .collect();
        let workers = (1..parts.len())
            .map(|k| Worker::spawn(k, Arc::clone(&config)))
            .collect::<Result<Vec<_>>>()?;
        let rows = n * robots;
        let mut batch = Batch {
            config,
            parts,
            workers,
            n_arenas: n,
            states: vec![0.0; rows * STATE_LEN],
            rewards: vec![0.0; rows],
            truncated: vec![false; rows],
            broken: false,
        };
        batch.reset(seeds)?;
        Ok(batch)
    }

    /// Starts every arena again, arena i as `arena serve --seed seeds[i]` (the number of arenas
    /// stays); the states are those of tick 0, rewards 0.
    pub fn reset(&mut self, seeds: &[u64]) -> Result<()> {
        if seeds.len() != self.n_arenas {
            bail!("{} seeds for {} arenas", seeds.len(), self.n_arenas);
        }
        if self.broken {
            bail!("a thread of this batch vanished with its arenas: build a new batch");
        }
        let robots = self.robots();
        let mut seeds = seeds.iter();
        for part in &mut self.parts {
            let count = part.rewards.len() / robots;
            let mut arenas = Vec::with_capacity(count);
            for (i, &seed) in seeds.by_ref().take(count).enumerate() {
                let mut arena = Arena::new(&self.config, seed)?;
                arena.perceive(
                    &self.config,
                    &mut part.states[i * robots * STATE_LEN..(i + 1) * robots * STATE_LEN],
                )?;
                arenas.push(arena);
            }
            part.arenas = arenas;
            part.rewards.iter_mut().for_each(|r| *r = 0.0);
            part.truncated.iter_mut().for_each(|t| *t = false);
        }
        self.gather();
        Ok(())
    }

    /// Copies the parts' outputs into the batch's rows.
    fn gather(&mut self) {
        let (mut row, robots) = (0, self.robots());
        for part in &self.parts {
            let rows = part.arenas.len() * robots;
            self.states[row * STATE_LEN..(row + rows) * STATE_LEN].copy_from_slice(&part.states);
            self.rewards[row..row + rows].copy_from_slice(&part.rewards);
            self.truncated[row..row + rows].copy_from_slice(&part.truncated);
            row += rows;
        }
    }

    /// Robots per arena.
    pub fn robots(&self) -> usize {
        self.config.sim.robot_count
    }

    /// Number of arenas.
    pub fn n_arenas(&self) -> usize {
        self.n_arenas
    }

    /// Arena `i`.
    pub fn arena(&self, i: usize) -> &Arena {
        self.arenas()
            .nth(i)
            .unwrap_or_else(|| panic!("arena {i} of {}", self.n_arenas))
    }

    /// The arenas, in order.
    pub fn arenas(&self) -> impl Iterator<Item = &Arena> {
        self.parts.iter().flat_map(|p| &p.arenas)
    }

    /// The number of threads that step the arenas (the calling one included).
    pub fn threads(&self) -> usize {
        self.parts.len()
    }

    /// The shared configuration.
    pub fn config(&self) -> &BatchConfig {
        &self.config
    }

    /// One tick of every arena, `commands[i·R + r]` for robot r of arena i. A command off the
    /// robot's limits is refused before any arena moves.
    pub fn step(&mut self, commands: &[Command]) -> Result<()> {
        let robots = self.robots();
        if commands.len() != self.n_arenas * robots {
            bail!(
                "{} commands for {} arenas of {robots} robots",
                commands.len(),
                self.n_arenas
            );
        }
        if let Some((row, c)) = commands
            .iter()
            .enumerate()
            .find(|(_, c)| !within_limits(c, &self.config.sim))
        {
            bail!(
                "command {row} off the limits: linear {} m/s, angular {} rad/s",
                c.linear_mps,
                c.angular_radps
            );
        }
        if self.broken {
            bail!("a thread of this batch vanished with its arenas: build a new batch");
        }
        let mut row = 0;
        for part in &mut self.parts {
            let rows = part.commands.len();
            part.commands.copy_from_slice(&commands[row..row + rows]);
            row += rows;
        }
        // Hand the other parts to their workers, step the first here, take them back in order.
        let mut sent = 0;
        for (part, worker) in self.parts[1..].iter_mut().zip(&self.workers) {
            let jobs = worker.jobs.as_ref().expect("open until dropped");
            if jobs.send(std::mem::take(part)).is_err() {
                self.broken = true;
                break;
            }
            sent += 1;
        }
        let mut result = self.parts[0].step(&self.config, robots);
        for (part, worker) in self.parts[1..].iter_mut().zip(&self.workers).take(sent) {
            let back = worker
                .done
                .lock()
                .map_err(|_| ())
                .and_then(|d| d.recv().map_err(|_| ()));
            match back {
                Ok((back, r)) => {
                    *part = back;
                    result = result.and(r);
                }
                Err(_) => self.broken = true,
            }
        }
        if self.broken {
            bail!("a thread of this batch vanished with its arenas: build a new batch");
        }
        self.gather();
        result
    }

    /// The state vectors, `[N·R, STATE_LEN]` row-major.
    pub fn states(&self) -> &[f32] {
        &self.states
    }

    /// The rewards of the last step (0 at a respawn and after a reset).
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// Whether each robot's current observation is the final one of its episode.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn turning(tick: u64, rows: usize) -> Vec<Command> {
        (0..rows)
            .map(|row| Command {
                linear_mps: 0.25,
                angular_radps: [-0.5, 0.0, 0.5][(tick as usize + row) % 3],
            })
            .collect()
    }

    /// The same seeds and commands give the same states and rewards, bit for bit, on one thread,
    /// three or one per arena (the workers persist across steps and resets); arena i of a batch
    /// is the arena of its seed alone.
    #[test]
    fn threads_change_nothing_and_arenas_are_independent() {
        let config = BatchConfig::new(SimConfig::default(), 6);
        let seeds = [3, 4, 5, 6, 7];
        let mut one = Batch::new(config.clone(), &seeds, 1).unwrap();
        let mut three = Batch::new(config.clone(), &seeds, 3).unwrap();
        // More threads than arenas: one arena per thread.
        let mut eight = Batch::new(config.clone(), &seeds, 8).unwrap();
        let mut alone = Batch::new(config, &[5], 1).unwrap();
        assert_eq!((one.threads(), three.threads(), eight.threads()), (1, 3, 5));
        for tick in 0..15 {
            let commands = turning(tick, 10);
            one.step(&commands).unwrap();
            three.step(&commands).unwrap();
            eight.step(&commands).unwrap();
            alone.step(&commands[4..6]).unwrap();
            let bits = |b: &Batch| {
                (
                    b.states().iter().map(|s| s.to_bits()).collect::<Vec<_>>(),
                    b.rewards().iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
                    b.truncated().to_vec(),
                )
            };
            assert_eq!(bits(&one), bits(&three), "tick {tick}");
            assert_eq!(bits(&one), bits(&eight), "tick {tick}");
            assert_eq!(
                one.arena(2).world().state_fingerprint(),
                alone.arena(0).world().state_fingerprint()
            );
            assert_eq!(&one.states()[44..66], alone.states());
            if tick == 7 {
                for b in [&mut one, &mut three, &mut eight] {
                    b.reset(&seeds).unwrap();
                }
                alone.reset(&[5]).unwrap();
            }
        }
    }

    /// Episodes of 4 ticks: the step onto tick 3 returns `truncated`; the next step applies no
    /// command, respawns from the next episode's seed and returns reward 0 — next-step
    /// autoreset — and the world is then the one that seed spawns.
    #[test]
    fn the_step_after_a_truncation_respawns_without_applying_the_commands() {
        let sim = SimConfig::default();
        let mut batch = Batch::new(BatchConfig::new(sim.clone(), 4), &[9], 1).unwrap();
        let mut truncations = Vec::new();
        for tick in 0..4 {
            batch.step(&turning(tick, 2)).unwrap();
            truncations.push(batch.truncated()[0]);
            // R is −1, −0.2 or 1: never 0 but after a respawn.
            assert_eq!(
                batch.rewards().iter().all(|&r| r != 0.0),
                tick < 3,
                "tick {tick}"
            );
        }
        assert_eq!(truncations, [false, false, true, false]);
        assert_eq!(batch.rewards(), [0.0, 0.0]);
        assert_eq!(batch.arena(0).episode().0, 1);
        let seed = arena_core::derive_seed(9, arena_core::SeedPurpose::Episode, 1);
        let fresh = World::new(SimConfig { seed, ..sim }).unwrap();
        for robot in 0..2 {
            assert_eq!(
                batch.arena(0).world().truth(robot).pose,
                fresh.truth(robot).pose
            );
        }
        // Off the limits: refused, nothing moves.
        let tick = batch.arena(0).world().tick();
        let mut commands = turning(0, 2);
        commands[1].linear_mps = 1.0;
        assert!(batch.step(&commands).is_err());
        assert_eq!(batch.arena(0).world().tick(), tick);
    }
}
