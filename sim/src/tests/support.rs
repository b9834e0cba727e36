//! Shared helpers for the scenario tests.

use crate::{Pose2, SimConfig, World};

/// A config without any noise, so expectations can be exact.
pub fn exact_config(robot_count: usize) -> SimConfig {
    SimConfig {
        robot_count,
        lidar_noise_std_m: 0.0,
        pose_noise_std_m: 0.0,
        ..SimConfig::default()
    }
}

/// A world with its robots teleported to `poses`.
pub fn world_at(config: SimConfig, poses: &[Pose2]) -> World {
    assert_eq!(config.robot_count, poses.len());
    let mut world = World::new(config).unwrap();
    for (robot, &pose) in poses.iter().enumerate() {
        world.set_robot_pose(robot, pose);
    }
    world
}

/// Distance from a robot centre to the nearest wall.
pub fn wall_clearance_m(world: &World, robot: usize) -> f64 {
    let p = world.truth(robot).pose;
    let side = world.config().arena_side_m;
    p.x_m.min(p.y_m).min(side - p.x_m).min(side - p.y_m)
}
