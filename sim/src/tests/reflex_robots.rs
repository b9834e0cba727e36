//! Two robots driven at each other: each reflex fires, caused by the other robot.

use super::support::{exact_config, world_at};
use crate::{Body, Command, Pose2, ReflexTrigger};

#[test]
fn head_on_robots_trigger_on_each_other() {
    let mut world = world_at(
        exact_config(2),
        &[
            Pose2::new(0.8, 1.25, 0.0),
            Pose2::new(1.7, 1.25, std::f64::consts::PI),
        ],
    );
    let cmds = [Command::new(0.25, 0.0); 2];
    let mut triggers = Vec::new();
    let mut min_distance = f64::INFINITY;
    for _ in 0..10 {
        let events = world.step(&cmds).unwrap();
        assert!(events.contacts.is_empty(), "the reflex stops them first");
        min_distance = min_distance.min(events.min_robot_distance_m);
        triggers.extend(events.reflex_triggers);
        if triggers.len() >= 2 {
            break;
        }
    }
    assert_eq!(
        triggers,
        vec![
            ReflexTrigger {
                robot: 0,
                cause: Body::Robot(1)
            },
            ReflexTrigger {
                robot: 1,
                cause: Body::Robot(0)
            },
        ]
    );
    // Stopped with a gap below the threshold, bodies apart.
    assert!(min_distance > 2.0 * 0.105, "{min_distance}");
    assert!(min_distance < 0.225 + 2.0 * 0.105, "{min_distance}");
    let d = world.truth(0).pose.distance_m(&world.truth(1).pose);
    assert!((world.truth(0).frontal_min_m - (d - 0.105)).abs() < 1e-5);
}

#[test]
fn one_robot_distance_is_infinite() {
    let mut world = world_at(exact_config(1), &[Pose2::new(1.0, 1.0, 0.0)]);
    let events = world.step(&[Command::default()]).unwrap();
    assert_eq!(events.min_robot_distance_m, f64::INFINITY);
    assert_eq!(events.tick, 0);
    assert_eq!(world.tick(), 1);
}
