//! The lidar inside a world, against the analytic expectation in known poses.

use super::support::{exact_config, world_at};
use crate::{Body, Pose2};

#[test]
fn scan_in_known_pose_walls_and_other_robot() {
    let mut world = world_at(
        exact_config(2),
        &[Pose2::new(1.0, 1.25, 0.0), Pose2::new(0.4, 2.0, 0.0)],
    );
    let scan = world.scan(0);
    assert_eq!(scan.len(), 360);
    assert!((scan[0] - 1.5).abs() < 1e-5, "ray 0 {}", scan[0]);
    assert!((scan[90] - 1.25).abs() < 1e-5, "ray 90 {}", scan[90]);
    assert!((scan[180] - 1.0).abs() < 1e-5, "ray 180 {}", scan[180]);
    assert_eq!(world.scan_bodies(0)[0], Some(Body::Wall));
    // Own collider ignored: no reading near 0.105 m anywhere.
    assert!(scan.iter().all(|&r| r > 0.3));
    // The frontal minimum (−70°..70°) is at the zone's edges, on the side walls.
    let edge_m = 1.25 / 70f64.to_radians().sin();
    assert!((world.truth(0).frontal_min_m - edge_m).abs() < 1e-5);

    // Robot 1 at 0.5 m, 45° to the left: ray 45 reads 0.5 − 0.105.
    let (s, c) = 45f64.to_radians().sin_cos();
    world.set_robot_pose(1, Pose2::new(1.0 + 0.5 * c, 1.25 + 0.5 * s, 0.0));
    assert!(
        (world.scan(0)[45] - 0.395).abs() < 1e-5,
        "{}",
        world.scan(0)[45]
    );
    assert_eq!(world.scan_bodies(0)[45], Some(Body::Robot(1)));
    assert!((world.scan(0)[0] - 1.5).abs() < 1e-5, "ray 0 unaffected");
    assert!((world.truth(0).frontal_min_m - 0.395).abs() < 1e-5);
    // And robot 1 sees robot 0 behind it, to the right, at 225°.
    assert!((world.scan(1)[225] - 0.395).abs() < 1e-5);
    assert_eq!(world.scan_bodies(1)[225], Some(Body::Robot(0)));
    // All readings are finite and within the range limits.
    for robot in 0..2 {
        assert!(world
            .scan(robot)
            .iter()
            .all(|r| r.is_finite() && (0.12..=3.5).contains(r)));
    }
}
