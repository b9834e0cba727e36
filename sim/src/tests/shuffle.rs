//! The anonymous pose list: shuffled every tick, same poses as the truth.

use super::support::exact_config;
use crate::{Command, SimConfig, World};

#[test]
fn no_fixed_order_and_same_multiset_as_truth() {
    let robots = 3;
    let mut world = World::new(SimConfig {
        seed: 11,
        ..exact_config(robots)
    })
    .unwrap();
    let mut seen_at = vec![vec![0usize; robots]; robots];
    let cmds = vec![Command::new(0.1, 0.3); robots];
    for _ in 0..300 {
        let list = world.shuffled_poses();
        assert_eq!(list.len(), robots);
        let mut used = vec![false; robots];
        for (robot, seen) in seen_at.iter_mut().enumerate() {
            let truth = world.truth(robot).pose;
            let index = (0..robots)
                .find(|&k| !used[k] && list[k] == truth)
                .expect("every truth pose is in the list, bit for bit");
            used[index] = true;
            assert_eq!(
                world.shuffled_ids()[index],
                robot,
                "the id permutation follows the list"
            );
            seen[index] += 1;
        }
        world.step(&cmds).unwrap();
    }
    for (robot, counts) in seen_at.iter().enumerate() {
        for (index, &count) in counts.iter().enumerate() {
            assert!(
                count > 30,
                "robot {robot} at index {index} only {count}× in 300"
            );
        }
    }
}

#[test]
fn pose_noise_moves_positions_only() {
    let mut world = World::new(SimConfig {
        pose_noise_std_m: 0.02,
        ..exact_config(1)
    })
    .unwrap();
    let mut sum_sq = 0.0;
    for _ in 0..200 {
        world.step(&[Command::default()]).unwrap();
        let (listed, truth) = (world.shuffled_poses()[0], world.truth(0).pose);
        assert_eq!(listed.heading_rad, truth.heading_rad);
        sum_sq += (listed.x_m - truth.x_m).powi(2) + (listed.y_m - truth.y_m).powi(2);
    }
    let std = (sum_sq / 400.0).sqrt();
    assert!((0.016..0.024).contains(&std), "noise std {std}");
}
