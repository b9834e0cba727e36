//! Same seed + same commands ⇒ bit-identical runs (docs/design.md §3 invariant).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Command, SimConfig, World};

/// Varied commands, some out of range (clamped) and some backwards, from their own seed.
fn commands(rng: &mut ChaCha8Rng, robot_count: usize) -> Vec<Command> {
    (0..robot_count)
        .map(|_| {
            if rng.random_bool(0.7) {
                let omega = [-0.15, 0.0, 0.15][rng.random_range(0..3)];
                Command::new(0.25, omega)
            } else {
                Command::new(rng.random_range(-0.3..0.3), rng.random_range(-3.0..3.0))
            }
        })
        .collect()
}

fn config(seed: u64) -> SimConfig {
    SimConfig {
        seed,
        pose_noise_std_m: 0.01, // exercise every RNG consumer (lidar noise is on by default)
        ..SimConfig::default()
    }
}

#[test]
fn same_seed_same_commands_bitwise_identical_for_1000_ticks() {
    let mut a = World::new(config(42)).unwrap();
    let mut b = World::new(config(42)).unwrap();
    let mut commands_rng = ChaCha8Rng::seed_from_u64(9);
    assert_eq!(a.state_fingerprint(), b.state_fingerprint());
    let (mut triggers, mut contacts) = (0, 0);
    for tick in 0..1000 {
        let cmds = commands(&mut commands_rng, 2);
        let ea = a.step(&cmds).unwrap();
        let eb = b.step(&cmds).unwrap();
        assert_eq!(ea, eb, "events at tick {tick}");
        assert_eq!(
            a.state_fingerprint(),
            b.state_fingerprint(),
            "state at tick {}",
            tick + 1
        );
        triggers += ea.reflex_triggers.len();
        contacts += ea.contacts.len();
    }
    assert_eq!(a.tick(), 1000);
    // The run is not trivial: the reflex fired along the way.
    assert!(
        triggers > 0,
        "no reflex in 1000 ticks ({contacts} contacts)"
    );
}

#[test]
fn different_seed_different_run() {
    let mut a = World::new(config(1)).unwrap();
    let mut b = World::new(config(2)).unwrap();
    assert_ne!(a.state_fingerprint(), b.state_fingerprint());
    let cmds = [Command::new(0.25, 0.0); 2];
    for _ in 0..10 {
        a.step(&cmds).unwrap();
        b.step(&cmds).unwrap();
    }
    assert_ne!(a.truth(0).pose, b.truth(0).pose);
    assert_ne!(a.scan(0), b.scan(0));
}

#[test]
fn noise_alone_changes_with_the_seed_but_not_the_spawn_stream_order() {
    // Same seed, lidar noise off vs on: spawn identical (drawn first), scans differ.
    let quiet = World::new(SimConfig {
        lidar_noise_std_m: 0.0,
        ..config(5)
    })
    .unwrap();
    let noisy = World::new(config(5)).unwrap();
    assert_eq!(quiet.truth(0).pose, noisy.truth(0).pose);
    assert_ne!(quiet.scan(0), noisy.scan(0));
}

#[test]
fn bad_commands_are_errors_and_change_nothing() {
    let mut world = World::new(config(3)).unwrap();
    let before = world.state_fingerprint();
    assert!(world.step(&[Command::default()]).is_err());
    assert!(world
        .step(&[Command::new(f64::NAN, 0.0), Command::default()])
        .is_err());
    assert_eq!(world.state_fingerprint(), before);
    world
        .step(&[Command::new(1.0, -10.0), Command::new(-1.0, 10.0)])
        .unwrap();
    assert_eq!(world.truth(0).commanded, Command::new(0.26, -2.84));
    assert_eq!(world.truth(1).commanded, Command::new(-0.26, 2.84));
}

#[test]
fn contact_free_shortcut_is_bit_identical_to_rapier_every_substep() {
    // Four robots in the 2.5 m square with random and wild commands: walls, robot encounters,
    // the reflex and real contacts, so rapier and the shortcut take turns all along.
    let make = |contact_free_shortcut| {
        World::new(SimConfig {
            robot_count: 4,
            contact_free_shortcut,
            ..config(7)
        })
        .unwrap()
    };
    let (mut fast, mut exact) = (make(true), make(false));
    let mut commands_rng = ChaCha8Rng::seed_from_u64(11);
    let mut contacts = 0;
    for tick in 0..3000 {
        let cmds = commands(&mut commands_rng, 4);
        let ef = fast.step(&cmds).unwrap();
        let ee = exact.step(&cmds).unwrap();
        assert_eq!(ef, ee, "events at tick {tick}");
        assert_eq!(
            fast.state_fingerprint(),
            exact.state_fingerprint(),
            "state at tick {}",
            tick + 1
        );
        contacts += ef.contacts.len();
    }
    let counts = fast.substep_counts();
    assert_eq!(exact.substep_counts().shortcut, 0);
    assert!(contacts > 0, "no contact in 3000 ticks");
    assert!(
        counts.shortcut > counts.rapier && counts.rapier > 0,
        "both paths must be exercised: {counts:?}"
    );
}
