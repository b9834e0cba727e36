//! Seeded, non-overlapping spawn poses.
//!
//! Each robot is placed in turn by rejection sampling: a uniform position at least
//! `spawn_clearance_m / 2` from every wall, a uniform heading in [−π, π), accepted when its centre
//! is at least `spawn_clearance_m` from every robot already placed. With the defaults (0.5 m) a
//! fresh robot sees no wall nearer than 0.25 m and no robot nearer than 0.395 m, both above the
//! 0.225 m reflex threshold, so nothing fires at tick 0.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::SimConfig;
use crate::error::SimError;
use crate::pose::Pose2;

/// Attempts per robot before giving up.
pub(crate) const SPAWN_ATTEMPTS_PER_ROBOT: usize = 10_000;

/// Distance between a spawned centre and the walls.
pub(crate) fn wall_margin_m(config: &SimConfig) -> f64 {
    0.5 * config.spawn_clearance_m
}

/// Draws `config.robot_count` spawn poses from `rng`.
pub(crate) fn spawn_poses(
    config: &SimConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Pose2>, SimError> {
    let margin_m = wall_margin_m(config);
    let (low_m, high_m) = (margin_m, config.arena_side_m - margin_m);
    let mut poses: Vec<Pose2> = Vec::with_capacity(config.robot_count);
    for robot in 0..config.robot_count {
        let mut placed = false;
        for _ in 0..SPAWN_ATTEMPTS_PER_ROBOT {
            let candidate = Pose2::new(
                rng.random_range(low_m..high_m),
                rng.random_range(low_m..high_m),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            if poses
                .iter()
                .all(|p| p.distance_m(&candidate) >= config.spawn_clearance_m)
            {
                poses.push(candidate);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(SimError::SpawnFailed {
                robot,
                robot_count: config.robot_count,
                attempts: SPAWN_ATTEMPTS_PER_ROBOT,
            });
        }
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn non_overlapping_inside_and_seeded() {
        let config = SimConfig {
            robot_count: 5,
            ..SimConfig::default()
        };
        let margin = wall_margin_m(&config);
        let mut previous: Option<Vec<Pose2>> = None;
        for seed in 0..300 {
            let poses = spawn_poses(&config, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            assert_eq!(poses.len(), 5);
            for (i, p) in poses.iter().enumerate() {
                assert!(p.x_m >= margin && p.x_m <= config.arena_side_m - margin);
                assert!(p.y_m >= margin && p.y_m <= config.arena_side_m - margin);
                assert!(p.x_m - config.robot_radius_m > 0.0);
                assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&p.heading_rad));
                for q in &poses[i + 1..] {
                    assert!(p.distance_m(q) >= config.spawn_clearance_m);
                    assert!(p.distance_m(q) > 2.0 * config.robot_radius_m);
                }
            }
            let again = spawn_poses(&config, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            assert_eq!(poses, again, "same seed, same poses");
            if let Some(previous) = previous {
                assert_ne!(poses, previous, "different seeds, different poses");
            }
            previous = Some(poses);
        }
    }

    #[test]
    fn impossible_crowd_is_an_error() {
        let config = SimConfig {
            robot_count: 40,
            ..SimConfig::default()
        };
        let err = spawn_poses(&config, &mut ChaCha8Rng::seed_from_u64(0)).unwrap_err();
        assert!(matches!(err, SimError::SpawnFailed { .. }), "{err}");
    }
}
