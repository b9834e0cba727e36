//! Turns the world's state into the wire messages of docs/design.md §4. The only place that maps
//! `sim` types to `protocol` types.

use arena_protocol::msg::{
    Header, LaserScan, Observation, Odometry, Point, Pose, PoseArray, PoseWithCovariance,
    Quaternion, Time, Twist, TwistWithCovariance,
};
use arena_sim::{Pose2, World};

/// The stamp of tick `tick`: simulated time `tick · period`.
pub fn tick_stamp(tick: u64, period_secs: f64) -> Time {
    Time::from_secs_f64(tick as f64 * period_secs)
}

fn pose(p: &Pose2) -> Pose {
    Pose {
        position: Point {
            x: p.x_m,
            y: p.y_m,
            z: 0.0,
        },
        orientation: Quaternion::from_yaw(p.heading_rad),
    }
}

/// [`observation`] written over `obs`, reusing its buffers: no allocation once `obs` holds an
/// observation of the same robot of the same world (of any tick), which only the tick's
/// fields then change in; a default (empty) `obs` is built whole.
pub fn observation_into(
    obs: &mut Observation,
    world: &World,
    robot: usize,
    episode: u32,
    truncated: bool,
) {
    if obs.header.frame_id.is_empty() {
        *obs = observation(world, robot, episode, truncated);
        return;
    }
    let tick = world.tick();
    let stamp = tick_stamp(tick, world.config().period_secs);
    obs.header.stamp = stamp;
    obs.scan.header.stamp = stamp;
    obs.odom.header.stamp = stamp;
    obs.poses.header.stamp = stamp;
    obs.tick = tick;
    obs.episode = episode;
    obs.truncated = truncated;
    obs.scan.ranges.clear();
    obs.scan.ranges.extend_from_slice(world.scan(robot));
    let odom = world.odometry(robot);
    obs.odom.pose.pose = pose(&odom.pose);
    obs.odom.twist.twist.linear.x = odom.twist.linear_mps;
    obs.odom.twist.twist.angular.z = odom.twist.angular_radps;
    obs.poses.poses.clear();
    obs.poses
        .poses
        .extend(world.shuffled_poses().iter().map(pose));
}

/// Robot `robot`'s observation of the world's current tick, which belongs to episode `episode`
/// and is that episode's final, `truncated` one if so (docs/design.md §4.9).
pub fn observation(world: &World, robot: usize, episode: u32, truncated: bool) -> Observation {
    let config = world.config();
    let tick = world.tick();
    let stamp = tick_stamp(tick, config.period_secs);
    let frame_id = format!("robot_{robot}");
    let header = |frame_id: &str| Header {
        stamp,
        frame_id: frame_id.to_string(),
    };
    let increment = std::f64::consts::TAU / config.lidar_rays as f64;
    let odom = world.odometry(robot);
    Observation {
        header: header(&frame_id),
        tick,
        episode,
        truncated,
        scan: LaserScan {
            header: header(&format!("{frame_id}/base_scan")),
            angle_min: 0.0,
            angle_max: (increment * (config.lidar_rays as f64 - 1.0)) as f32,
            angle_increment: increment as f32,
            time_increment: 0.0,
            scan_time: (1.0 / config.lidar_hz as f64) as f32,
            range_min: config.lidar_range_min_m as f32,
            range_max: config.lidar_range_max_m as f32,
            ranges: world.scan(robot).to_vec(),
            intensities: Vec::new(),
        },
        odom: Odometry {
            header: header(&format!("{frame_id}/odom")),
            child_frame_id: format!("{frame_id}/base_footprint"),
            pose: PoseWithCovariance {
                pose: pose(&odom.pose),
                covariance: [0.0; 36],
            },
            twist: TwistWithCovariance {
                twist: Twist::planar(odom.twist.linear_mps, odom.twist.angular_radps),
                covariance: [0.0; 36],
            },
        },
        poses: PoseArray {
            header: header("arena"),
            poses: world.shuffled_poses().iter().map(pose).collect(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_sim::{Command, SimConfig};

    #[test]
    fn an_observation_written_over_the_last_is_the_one_built_anew() {
        let mut world = World::new(SimConfig::default()).unwrap();
        let mut reused = vec![Observation::default(); 2];
        for tick in 0..20u64 {
            for (robot, obs) in reused.iter_mut().enumerate() {
                let (episode, truncated) = ((tick / 7) as u32, tick % 7 == 6);
                observation_into(obs, &world, robot, episode, truncated);
                assert_eq!(
                    *obs,
                    observation(&world, robot, episode, truncated),
                    "tick {tick}, robot {robot}"
                );
            }
            let command = Command {
                linear_mps: 0.2,
                angular_radps: 0.3 * (tick % 3) as f64 - 0.3,
            };
            world.step(&[command, command]).unwrap();
        }
    }
}
