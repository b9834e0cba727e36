//! `World::step` timing: 2 robots, 1 s tick, lidar noise on (the server's lockstep hot path);
//! then 2, 8 and 32 robots in a 5 m arena, per robot (how the step scales).
//!
//! Plain `Instant` timing: a warm-up, then ≥ 2 000 timed steps; prints median, p10 and p90 in µs.
//! For attribution it also times the bare rapier part (the same walls and balls, the same number
//! of substeps per tick, velocities set every substep) with nothing of ours around it.
//!
//! Run: `cargo bench -p arena-sim --bench sim_step`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use arena_sim::{Command, SimConfig, World};
use rapier2d::prelude::{ColliderBuilder, PhysicsWorld, RigidBodyBuilder, Vector};

const WARM_UP: usize = 300;
const TIMED: usize = 3000;

fn percentiles(mut samples: Vec<Duration>) -> (f64, f64, f64) {
    samples.sort();
    let at =
        |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize].as_secs_f64() * 1e6;
    (at(0.5), at(0.1), at(0.9))
}

fn report(name: &str, samples: Vec<Duration>) -> f64 {
    let n = samples.len();
    let (median, p10, p90) = percentiles(samples);
    println!("{name:<44} median {median:8.1} µs   p10 {p10:8.1} µs   p90 {p90:8.1} µs   (n = {n})");
    median
}

/// Agent-like commands for `robots` robots: the paper's 0.25 m/s with ω ∈ {−0.15, 0, 0.15},
/// cycling.
fn commands(tick: usize, robots: usize) -> Vec<Command> {
    let omega = |k: usize| [-0.15, 0.0, 0.15][(tick / 7 + k) % 3];
    (0..robots).map(|k| Command::new(0.25, omega(k))).collect()
}

fn bench_world(config: SimConfig) -> Vec<Duration> {
    let robots = config.robot_count;
    let mut world = World::new(config).expect("valid config");
    for tick in 0..WARM_UP {
        world.step(&commands(tick, robots)).unwrap();
    }
    let before = world.substep_counts();
    let samples = (0..TIMED)
        .map(|tick| {
            let cmds = commands(tick, robots);
            let start = Instant::now();
            black_box(world.step(black_box(&cmds)).unwrap());
            start.elapsed()
        })
        .collect();
    let after = world.substep_counts();
    let (rapier, shortcut) = (
        after.rapier - before.rapier,
        after.shortcut - before.shortcut,
    );
    println!(
        "    substeps: {:.1} % by rapier, {:.1} % contact-free shortcut",
        100.0 * rapier as f64 / (rapier + shortcut) as f64,
        100.0 * shortcut as f64 / (rapier + shortcut) as f64
    );
    samples
}

/// The rapier share alone: the same scene, `substeps` steps per sample.
fn bench_bare_rapier(substeps: usize) -> Vec<Duration> {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::ZERO;
    world.integration_parameters.dt = 1.0 / 30.0;
    world.integration_parameters.contact_recycling = false; // as arena-sim sets it
    world.integration_parameters.num_solver_iterations = 1; // idem
    for (cx, cy, hx, hy) in [
        (-0.5f32, 1.25f32, 0.5f32, 2.25f32),
        (3.0, 1.25, 0.5, 2.25),
        (1.25, -0.5, 2.25, 0.5),
        (1.25, 3.0, 2.25, 0.5),
    ] {
        world.insert_collider(
            ColliderBuilder::cuboid(hx, hy).translation(Vector::new(cx, cy)),
            None,
        );
    }
    let bodies: Vec<_> = [(0.7f32, 0.8f32), (1.8, 1.6)]
        .iter()
        .map(|&(x, y)| {
            world
                .insert(
                    RigidBodyBuilder::dynamic()
                        .translation(Vector::new(x, y))
                        .can_sleep(false),
                    ColliderBuilder::ball(0.105),
                )
                .0
        })
        .collect();
    let run = |world: &mut PhysicsWorld| {
        for _ in 0..substeps {
            for &b in &bodies {
                let body = &mut world.bodies[b];
                let (c, s) = (body.rotation().cos(), body.rotation().sin());
                body.set_linvel(Vector::new(0.01 * c, 0.01 * s), true);
                body.set_angvel(0.15, true);
            }
            world.step();
        }
    };
    for _ in 0..WARM_UP {
        run(&mut world);
    }
    (0..TIMED)
        .map(|_| {
            let start = Instant::now();
            run(&mut world);
            start.elapsed()
        })
        .collect()
}

fn main() {
    let config = SimConfig {
        seed: 1,
        ..SimConfig::default()
    };
    let substeps = (config.period_secs * f64::from(config.physics_hz)).round() as usize;
    println!("arena-sim step: 2 robots, 1 s tick, lidar noise σ = 0.01 m");
    let default = report(
        &format!("World::step physics {} Hz", config.physics_hz),
        bench_world(config.clone()),
    );
    let every = report(
        "  the same, rapier every substep (no shortcut)",
        bench_world(SimConfig {
            contact_free_shortcut: false,
            ..config.clone()
        }),
    );
    let rapier = report(
        &format!("  bare rapier, {substeps} substeps"),
        bench_bare_rapier(substeps),
    );
    println!(
        "  -> shortcut / rapier every substep = {:.2}; with rapier every substep, rapier ≈ {:.0} % \
         of a step and ours (lidar, firmware, odometry, contacts) ≈ {:.1} µs",
        default / every,
        100.0 * rapier / every,
        every - rapier
    );
    report(
        "World::step physics 60 Hz",
        bench_world(SimConfig {
            physics_hz: 60,
            ..config.clone()
        }),
    );
    report(
        "World::step physics 30 Hz, no lidar noise",
        bench_world(SimConfig {
            lidar_noise_std_m: 0.0,
            ..config.clone()
        }),
    );
    // Many robots, as in scripts/bench-scale.sh (a 5 m arena: 2.5 m cannot spawn 32).
    let mut per_robot_2 = None;
    for robots in [2, 8, 32] {
        let median = report(
            &format!("World::step {robots} robots, 5 m arena"),
            bench_world(SimConfig {
                robot_count: robots,
                arena_side_m: 5.0,
                ..config.clone()
            }),
        );
        let per_robot = median / robots as f64;
        let base = *per_robot_2.get_or_insert(per_robot);
        println!(
            "  -> {per_robot:.1} µs per robot, {:.2} × 2 robots' (linear: 1.00)",
            per_robot / base
        );
    }
}
