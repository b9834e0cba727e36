//! Physical contact onsets from rapier's narrow phase, and no tunnelling.

use super::support::{exact_config, wall_clearance_m, world_at};
use crate::{Body, Command, Contact, Pose2};

#[test]
fn reversing_into_a_wall_is_one_contact_onset_and_no_penetration() {
    // Backwards, the frontal reflex does not see the wall: only the dynamic body stops it.
    let mut world = world_at(exact_config(1), &[Pose2::new(0.5, 1.25, 0.0)]);
    let radius = world.config().robot_radius_m;
    let mut contacts = Vec::new();
    for _ in 0..10 {
        contacts.extend(world.step(&[Command::new(-0.2, 0.0)]).unwrap().contacts);
        assert!(wall_clearance_m(&world, 0) >= radius - 2e-3);
    }
    assert_eq!(
        contacts,
        vec![Contact {
            robot: 0,
            other: Body::Wall
        }]
    );
    assert!((world.truth(0).pose.x_m - radius).abs() < 2e-3);
    assert!(world.truth(0).measured.linear_mps.abs() < 1e-3, "pinned");
    // Leave and come back: a second onset.
    world.step(&[Command::new(0.2, 0.0)]).unwrap();
    let mut again = Vec::new();
    for _ in 0..3 {
        again.extend(world.step(&[Command::new(-0.2, 0.0)]).unwrap().contacts);
    }
    assert_eq!(again.len(), 1);
}

#[test]
fn robots_backing_into_each_other() {
    let mut world = world_at(
        exact_config(2),
        &[
            Pose2::new(1.0, 1.25, std::f64::consts::PI),
            Pose2::new(1.5, 1.25, 0.0),
        ],
    );
    let mut contacts = Vec::new();
    let mut min_distance = f64::INFINITY;
    for _ in 0..5 {
        let events = world.step(&[Command::new(-0.2, 0.0); 2]).unwrap();
        contacts.extend(events.contacts);
        min_distance = min_distance.min(events.min_robot_distance_m);
        assert!(events.reflex_triggers.is_empty());
    }
    assert_eq!(
        contacts,
        vec![Contact {
            robot: 0,
            other: Body::Robot(1)
        }]
    );
    assert!(min_distance >= 0.21 - 2e-3, "{min_distance}");
    assert!(min_distance < 0.21 + 2e-3, "{min_distance}");
}
