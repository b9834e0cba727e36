//! Odometry in the robot's own frame.

use nalgebra::Isometry2;

use super::support::exact_config;
use crate::{Command, Pose2, ReflexState, SimConfig, World};

#[test]
fn free_motion_odometry_is_spawn_inverse_times_pose() {
    // A seed whose spawn is far enough from the walls for a 0.2 m-radius circle.
    let world = (0..)
        .map(|seed| {
            World::new(SimConfig {
                seed,
                ..exact_config(1)
            })
            .unwrap()
        })
        .find(|w| {
            let p = w.truth(0).pose;
            (0.7..1.8).contains(&p.x_m) && (0.7..1.8).contains(&p.y_m)
        })
        .unwrap();
    let mut world = world;
    let spawn: Isometry2<f64> = world.truth(0).pose.into();
    assert_eq!(world.odometry(0).pose, Pose2::default());
    for _ in 0..20 {
        world.step(&[Command::new(0.1, 0.5)]).unwrap();
        assert_eq!(world.truth(0).reflex, ReflexState::Drive);
        let expected = Pose2::from(spawn.inverse() * Isometry2::from(world.truth(0).pose));
        let odom = world.odometry(0);
        assert!(
            odom.pose.distance_m(&expected) < 1e-4,
            "{odom:?} vs {expected:?}"
        );
        let dh = (odom.pose.heading_rad - expected.heading_rad).sin().abs();
        assert!(dh < 1e-4);
        assert!((odom.twist.linear_mps - 0.1).abs() < 1e-5);
        assert!((odom.twist.angular_radps - 0.5).abs() < 1e-5);
    }
    // 20 s at 0.5 rad/s is 10 rad: more than a full circle, so headings wrapped.
    assert!(world.odometry(0).pose.heading_rad.abs() <= std::f64::consts::PI);
}

#[test]
fn a_commanded_yaw_rate_turns_the_body_at_that_rate() {
    // Turning on the spot in the middle: 0.5 rad/s for 20 s is 10 rad. Rapier's linearised
    // rotation alone would fall ~1e-3 rad short; compensated, only f32 rounding is left.
    let config = exact_config(1);
    let centre = 0.5 * config.arena_side_m;
    let mut world = super::support::world_at(config, &[Pose2::new(centre, centre, 0.0)]);
    let mut turned_rad = 0.0;
    let mut last_rad = world.truth(0).pose.heading_rad;
    for _ in 0..20 {
        world.step(&[Command::new(0.0, 0.5)]).unwrap();
        let now_rad = world.truth(0).pose.heading_rad;
        turned_rad += (now_rad - last_rad).sin().atan2((now_rad - last_rad).cos());
        last_rad = now_rad;
        assert!((world.truth(0).measured.angular_radps - 0.5).abs() < 1e-6);
    }
    assert!((turned_rad - 10.0).abs() < 2e-5, "turned {turned_rad} rad");
}
