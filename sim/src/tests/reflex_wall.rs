//! A robot driven straight at a wall: stops in time, never penetrates, stop → turn → drive.

use super::support::{exact_config, wall_clearance_m, world_at};
use crate::{Body, Command, Pose2, ReflexState, SimConfig};

#[test]
fn drives_at_wall_stops_turns_and_never_penetrates() {
    // One lidar period per tick, so every firmware state change is visible in the truth.
    let config = SimConfig {
        period_secs: 0.2,
        ..exact_config(1)
    };
    let (threshold, v, lidar_period) = (0.225, 0.25, 0.2);
    let radius = config.robot_radius_m;
    let mut world = world_at(config, &[Pose2::new(1.25, 1.25, 0.0)]);
    let cmd = [Command::new(v, 0.0)];

    // Phase 1: drive until the trigger.
    let mut trigger_tick = None;
    for _ in 0..100 {
        let events = world.step(&cmd).unwrap();
        if let Some(t) = events.reflex_triggers.first() {
            assert_eq!((t.robot, t.cause), (0, Body::Wall));
            trigger_tick = Some(world.tick());
            break;
        }
        assert_eq!(world.truth(0).reflex, ReflexState::Drive);
    }
    let trigger_tick = trigger_tick.expect("the reflex fired before the wall");
    let truth = *world.truth(0);
    let frontal = truth.frontal_min_m;
    assert!(
        frontal < threshold && frontal >= threshold - v * lidar_period - 1e-6,
        "frontal min at trigger {frontal}"
    );
    assert!(
        (2.5 - truth.pose.x_m - frontal).abs() < 1e-5,
        "ray 0 reads the wall"
    );
    assert_eq!(
        truth.reflex,
        ReflexState::Stopped {
            remaining_secs: 5.0
        }
    );
    let stopped_at = truth.pose;

    // Phase 2: 5 s stopped (25 lidar periods), wheels at 0 whatever the agent says.
    for k in 1..25 {
        let events = world.step(&cmd).unwrap();
        assert!(events.reflex_triggers.is_empty(), "counted at onset only");
        let truth = world.truth(0);
        match truth.reflex {
            ReflexState::Stopped { remaining_secs } => {
                assert!((remaining_secs - (5.0 - 0.2 * k as f64)).abs() < 1e-9)
            }
            other => panic!("tick {k} after trigger: {other:?}"),
        }
        assert_eq!(truth.measured.linear_mps, 0.0);
        assert_eq!(truth.pose, stopped_at);
    }
    world.step(&cmd).unwrap();
    assert_eq!(world.tick(), trigger_tick + 25);
    assert_eq!(
        world.truth(0).reflex,
        ReflexState::Turning,
        "after exactly 5 s"
    );

    // Phase 3: turn on the spot at +0.5 rad/s until clear, then drive again.
    let mut turned = 0;
    while world.truth(0).reflex == ReflexState::Turning {
        world.step(&cmd).unwrap();
        let truth = world.truth(0);
        if truth.reflex == ReflexState::Turning {
            assert!((truth.measured.angular_radps - 0.5).abs() < 1e-5);
            assert!(truth.measured.linear_mps.abs() < 1e-6);
            assert!(
                truth.pose.distance_m(&stopped_at) < 1e-4,
                "turns on the spot"
            );
        }
        turned += 1;
        assert!(turned < 100, "stuck turning");
    }
    assert_eq!(world.truth(0).reflex, ReflexState::Drive);
    assert!(world.truth(0).frontal_min_m >= threshold);
    assert!(world.truth(0).pose.heading_rad > 0.5, "turned CCW");

    // Phase 4: keep driving straight for 10 simulated minutes: bounces around, never into a wall.
    let mut triggers = 1;
    for _ in 0..3000 {
        let events = world.step(&cmd).unwrap();
        triggers += events.reflex_triggers.len();
        assert!(events.contacts.is_empty(), "{:?}", events.contacts);
        assert!(wall_clearance_m(&world, 0) >= radius);
    }
    assert!(triggers > 5, "only {triggers} triggers");
}

#[test]
fn default_timing_stops_within_a_lidar_period() {
    // With the 1 s tick, the trigger happens between ticks; the robot is stopped at the tick.
    let config = exact_config(1);
    let mut world = world_at(
        config,
        &[Pose2::new(1.25, 1.25, std::f64::consts::FRAC_PI_2)],
    );
    let cmd = [Command::new(0.25, 0.0)];
    for _ in 0..20 {
        let events = world.step(&cmd).unwrap();
        if !events.reflex_triggers.is_empty() {
            let truth = world.truth(0);
            assert!(matches!(truth.reflex, ReflexState::Stopped { .. }));
            assert!(truth.frontal_min_m < 0.225 && truth.frontal_min_m >= 0.175 - 1e-6);
            assert_eq!(truth.measured.linear_mps, 0.0);
            assert!((2.5 - truth.pose.y_m - truth.frontal_min_m).abs() < 1e-5);
            return;
        }
    }
    panic!("no trigger");
}
