//! `arena-step`: one tick of an arena without a network, and the batched in-process mode.
//!
//! [`advance_world`] is the world's part of a tick of `arena serve` (docs/design.md §4.9): step
//! the world with the tick's commands or, at an episode's last tick, respawn it for the next
//! episode without applying them. [`observation`] is a robot's observation of the current tick
//! as the server publishes it. The server's loop (arena-server, `net/tick.rs`) calls both; so
//! does [`batch`], which steps N independent arenas of R robots in one call, each seeded like
//! `arena serve --seed S`, and gives each robot the state vector and the reward `RobotEnv` (the
//! Python agent) computes from its observations — the same functions of arena-core on the same
//! messages, not a re-implementation. The tests in tests/e2e (`batch.rs`) compare the two bit for
//! bit.
//!
//! *Layering:* no Zenoh, no I/O, no clock; threads only in [`batch::Batch`] (its persistent
//! workers, created with it and joined when it is dropped). The Python native module (agent-py) links this crate.
#![warn(missing_docs)]

pub mod batch;
mod episodes;

use anyhow::{Context, Result};
use arena_protocol::msg::Observation;
use arena_records::EpisodeRow;
use arena_sim::{Command, SimConfig, StepEvents, World};

pub use batch::{Batch, BatchConfig};
pub use episodes::Episodes;

/// What [`advance_world`] did.
#[derive(Clone, Debug)]
pub struct Advanced {
    /// The events of the step (of the respawn at a boundary).
    pub events: StepEvents,
    /// At an episode's last tick: that episode's row. The world was respawned from the next
    /// episode's seed and the commands were not applied.
    pub ended: Option<EpisodeRow>,
}

/// The world's part of one tick: steps `world` with `commands` or, when `episodes` says the
/// current tick ends an episode (its time limit or a reset asked for), respawns it from the
/// next episode's seed without applying them, and begins that episode.
pub fn advance_world(
    world: &mut World,
    episodes: &mut Episodes,
    commands: &[Command],
) -> Result<Advanced> {
    let tick = world.tick();
    match episodes.boundary(tick) {
        None => Ok(Advanced {
            events: world.step(commands).context("simulation step failed")?,
            ended: None,
        }),
        Some((end, seed)) => {
            let events = world
                .respawn(seed)
                .with_context(|| format!("cannot respawn the world from seed {seed}"))?;
            Ok(Advanced {
                events,
                ended: Some(episodes.begin_next(tick, end, seed)),
            })
        }
    }
}

/// Robot `robot`'s observation of the world's current tick, in the current episode (its final,
/// `truncated` one at the episode's time limit): what the server publishes.
pub fn observation(world: &World, episodes: &Episodes, robot: usize) -> Observation {
    arena_bag::observe::observation(
        world,
        robot,
        episodes.episode,
        episodes.truncates_at(world.tick()),
    )
}

/// [`observation`] written over `obs`, reusing its buffers
/// ([`arena_bag::observe::observation_into`]): the server's per-tick path.
pub fn observation_into(obs: &mut Observation, world: &World, episodes: &Episodes, robot: usize) {
    arena_bag::observe::observation_into(
        obs,
        world,
        robot,
        episodes.episode,
        episodes.truncates_at(world.tick()),
    )
}

/// Whether a command is within the robot's limits (`max_linear_mps`, `max_angular_radps`); a
/// NaN is not. The server refuses a command off its limits; so does the batch.
pub fn within_limits(command: &Command, sim: &SimConfig) -> bool {
    command.linear_mps.abs() <= sim.max_linear_mps
        && command.angular_radps.abs() <= sim.max_angular_radps
}
