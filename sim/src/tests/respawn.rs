//! An episode boundary: [`World::respawn`] gives the world [`World::new`] builds from that seed,
//! at the next tick (docs/design.md §4.9).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Command, SimConfig, World};

fn config(seed: u64) -> SimConfig {
    SimConfig {
        seed,
        robot_count: 3,
        pose_noise_std_m: 0.01, // every RNG consumer
        ..SimConfig::default()
    }
}

fn commands(rng: &mut ChaCha8Rng) -> Vec<Command> {
    (0..3)
        .map(|_| Command::new(0.25, [-0.5, 0.0, 0.5][rng.random_range(0..3)]))
        .collect()
}

/// The fingerprint without its first word, the tick.
fn state(world: &World) -> Vec<u64> {
    world.state_fingerprint()[1..].to_vec()
}

#[test]
fn respawn_is_a_fresh_world_of_that_seed_at_the_next_tick() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut world = World::new(config(11)).unwrap();
    for _ in 0..150 {
        world.step(&commands(&mut rng)).unwrap();
    }
    let events = world.respawn(7).unwrap();
    assert_eq!(events.tick, 150);
    assert!(events.contacts.is_empty() && events.reflex_triggers.is_empty());
    assert_eq!(events.min_robot_distance_m, f64::INFINITY);
    assert_eq!(world.tick(), 151);
    assert_eq!(world.config().seed, 7);

    let mut fresh = World::new(config(7)).unwrap();
    assert_eq!(
        state(&world),
        state(&fresh),
        "state right after the respawn"
    );
    assert_eq!(world.shuffled_ids(), fresh.shuffled_ids());
    // And it stays the same world under the same commands (contacts and reflexes included).
    let mut triggers = 0;
    for tick in 0..300 {
        let cmds = commands(&mut rng);
        let mut a = world.step(&cmds).unwrap();
        let b = fresh.step(&cmds).unwrap();
        a.tick -= 151;
        assert_eq!(a, b, "events {tick} ticks after the respawn");
        assert_eq!(
            state(&world),
            state(&fresh),
            "{tick} ticks after the respawn"
        );
        triggers += b.reflex_triggers.len();
    }
    assert!(triggers > 0, "a trivial comparison: no reflex fired");
}

#[test]
fn respawn_before_the_first_step_reports_the_spawn_triggers_with_the_boundary() {
    // Spawned within the reflex threshold of a wall (a wall margin of 0.15 m < 0.225 m), a
    // robot fires at tick 0; that trigger belongs to the ended episode's boundary, not to the
    // new world.
    let tight = |seed| SimConfig {
        spawn_clearance_m: 0.3,
        ..config(seed)
    };
    let seed = (0..500)
        .find(|&s| !World::new(tight(s)).unwrap().pending_triggers.is_empty())
        .expect("no seed in 500 spawns a robot within the threshold");
    let mut world = World::new(tight(seed)).unwrap();
    let pending = world.pending_triggers.clone();
    let events = world.respawn(seed).unwrap();
    assert_eq!(events.reflex_triggers, pending);
    // The new world has its own (the same spawn: the same seed), for its first step.
    assert_eq!(world.pending_triggers, pending);
}
