//! ROS 2 Jazzy message types, as plain Rust structs with the ROS field names.
//!
//! Only the types Arena uses are here. Every type also (de)serializes with serde using the ROS
//! field names (the golden tests read their expected values from JSON this way); the wire
//! format, though, is CDR: see [`crate::cdr`].

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds (`nanosec` < 10⁹).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`, in `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds in one second.
    pub const NANOS_PER_SEC: u32 = 1_000_000_000;

    /// A time from seconds and nanoseconds (no normalization: keep `nanosec` < 10⁹).
    pub const fn new(sec: i32, nanosec: u32) -> Self {
        Self { sec, nanosec }
    }

    /// The time `t` seconds, rounded to the nearest nanosecond.
    ///
    /// Negative times floor the seconds (`-0.25` is `{sec: -1, nanosec: 750_000_000}`).
    /// Out-of-range values saturate to the `i32` range of seconds; NaN gives zero.
    pub fn from_secs_f64(t: f64) -> Self {
        if t.is_nan() {
            return Self::default();
        }
        let sec = t.floor();
        if sec >= i32::MAX as f64 {
            return Self::new(i32::MAX, 0);
        }
        if sec < i32::MIN as f64 {
            return Self::new(i32::MIN, 0);
        }
        let mut sec = sec as i32;
        let mut nanosec = ((t - t.floor()) * 1e9).round() as u32;
        if nanosec >= Self::NANOS_PER_SEC {
            nanosec -= Self::NANOS_PER_SEC;
            sec = sec.saturating_add(1);
        }
        Self::new(sec, nanosec)
    }

    /// This time in seconds.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The time `nanos` nanoseconds (exact; seconds saturate to the `i32` range).
    pub fn from_nanos(nanos: i64) -> Self {
        let per = i64::from(Self::NANOS_PER_SEC);
        let sec = nanos.div_euclid(per);
        let nanosec = nanos.rem_euclid(per) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Self::new(sec, nanosec),
            Err(_) if sec > 0 => Self::new(i32::MAX, Self::NANOS_PER_SEC - 1),
            Err(_) => Self::new(i32::MIN, 0),
        }
    }

    /// This time in nanoseconds (exact).
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * i64::from(Self::NANOS_PER_SEC) + i64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`: timestamp and coordinate frame.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data (in Arena: simulated time of the tick).
    pub stamp: Time,
    /// Frame the data is expressed in.
    pub frame_id: String,
}

impl Header {
    /// A header with the given stamp and frame.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

/// `geometry_msgs/msg/Point`: a position in space.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x coordinate (m).
    pub x: f64,
    /// y coordinate (m).
    pub y: f64,
    /// z coordinate (m).
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3`: a free vector.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`: an orientation. [`Default`] is the identity (`w = 1`), as
/// in ROS.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
    /// w (scalar) component.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quaternion {
    /// The identity rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// A rotation of `yaw_rad` radians about z (planar orientation).
    pub fn from_yaw(yaw_rad: f64) -> Self {
        let (s, c) = (yaw_rad * 0.5).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The yaw (rotation about z, radians in `[-π, π]`) of this orientation.
    pub fn yaw_rad(&self) -> f64 {
        let Self { x, y, z, w } = *self;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// `geometry_msgs/msg/Pose`: position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// A planar pose: `(x, y, 0)` with yaw `yaw_rad`.
    pub fn planar(x: f64, y: f64, yaw_rad: f64) -> Self {
        Self {
            position: Point { x, y, z: 0.0 },
            orientation: Quaternion::from_yaw(yaw_rad),
        }
    }
}

/// `geometry_msgs/msg/Twist`: linear and angular velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s); Arena robots use `x` only.
    pub linear: Vector3,
    /// Angular velocity (rad/s); Arena robots use `z` only.
    pub angular: Vector3,
}

impl Twist {
    /// The twist of a planar robot: `linear_mps` along its heading (`linear.x`) and
    /// `angular_radps` about the vertical (`angular.z`), every other component 0.
    pub fn planar(linear_mps: f64, angular_radps: f64) -> Self {
        Self {
            linear: Vector3 {
                x: linear_mps,
                ..Vector3::default()
            },
            angular: Vector3 {
                z: angular_radps,
                ..Vector3::default()
            },
        }
    }
}

/// A row-major 6×6 covariance matrix, over (x, y, z, rot x, rot y, rot z).
pub type Covariance = [f64; 36];

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance (row-major 6×6).
    #[serde(with = "serde_cov")]
    pub covariance: Covariance,
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance (row-major 6×6).
    #[serde(with = "serde_cov")]
    pub covariance: Covariance,
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/TwistStamped`: a velocity command (agent → server on `cmd_vel`).
///
/// In Arena, `header.stamp` echoes the stamp of the observation the command answers.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The velocity.
    pub twist: Twist,
}

/// `geometry_msgs/msg/PoseArray`: a list of poses in one frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseArray {
    /// Stamp and frame.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

/// `sensor_msgs/msg/LaserScan`: one planar lidar sweep.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaserScan {
    /// Stamp (time of the first beam) and lidar frame.
    pub header: Header,
    /// Angle of the first beam (rad).
    pub angle_min: f32,
    /// Angle of the last beam (rad).
    pub angle_max: f32,
    /// Angle between beams (rad).
    pub angle_increment: f32,
    /// Time between beams (s).
    pub time_increment: f32,
    /// Time between scans (s).
    pub scan_time: f32,
    /// Minimum valid range (m).
    pub range_min: f32,
    /// Maximum valid range (m).
    pub range_max: f32,
    /// Measured ranges (m), one per beam.
    pub ranges: Vec<f32>,
    /// Intensities, one per beam, or empty.
    pub intensities: Vec<f32>,
}

/// `nav_msgs/msg/Odometry`: pose and twist estimate.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and frame of `pose` (the odometry frame).
    pub header: Header,
    /// Frame of `twist` (the robot body).
    pub child_frame_id: String,
    /// Pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Twist in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/msg/Transform`: a rigid transform, translation then rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// Translation (m).
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The frame whose pose this is.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`: the transforms of one instant (the `/tf` topic).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `rosgraph_msgs/msg/Clock`: the simulated time (the `/clock` topic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    /// The current simulated time.
    pub clock: Time,
}

/// `arena_msgs/msg/Observation`: everything robot k senses at one tick (server → agent k on
/// `obs`). Its ROS definition is [`crate::OBSERVATION_MSG`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Observation {
    /// `stamp` = simulated time of the tick; `frame_id` = `"robot_<k>"`.
    pub header: Header,
    /// Tick number n (the stamp is n·period). Ticks keep increasing across episodes.
    pub tick: u64,
    /// The episode this observation belongs to: 0 from the start of the run, one more at each
    /// new episode (`control/reset`, `run.episode_ticks`; docs/design.md §4.9). An agent stores
    /// no transition between observations of different episodes.
    pub episode: u32,
    /// True on the final observation of an episode cut by the time limit
    /// (`run.episode_ticks`): the command answering it is not applied, and the next tick is the
    /// first of the next episode (Gymnasium's `truncated`). Never true in a continuing run.
    pub truncated: bool,
    /// The robot's own lidar.
    pub scan: LaserScan,
    /// Its own wheel odometry: pose integrated in its own odom frame from its spawn point
    /// (never the arena frame), measured twist.
    pub odom: Odometry,
    /// Every robot's arena pose, itself included, shuffled each tick, no ids.
    pub poses: PoseArray,
}

/// serde for `[f64; 36]` (serde's array impls stop at 32): a sequence of exactly 36 numbers.
mod serde_cov {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(c: &[f64; 36], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(c.iter())
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 36], D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        let n = v.len();
        v.try_into()
            .map_err(|_| D::Error::invalid_length(n, &"36 covariance entries"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_conversions() {
        assert_eq!(Time::from_secs_f64(1.7), Time::new(1, 700_000_000));
        assert_eq!(Time::from_secs_f64(-0.25), Time::new(-1, 750_000_000));
        assert_eq!(Time::from_secs_f64(2.9999999999), Time::new(3, 0));
        assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
        assert_eq!(Time::from_secs_f64(1e300), Time::new(i32::MAX, 0));
        assert_eq!(Time::from_secs_f64(-1e300), Time::new(i32::MIN, 0));
        assert!((Time::new(12, 500_000_000).as_secs_f64() - 12.5).abs() < 1e-12);
        for n in [0i64, 1, 999_999_999, 1_000_000_000, -1, 123_456_789_012] {
            assert_eq!(Time::from_nanos(n).as_nanos(), n);
        }
        assert_eq!(Time::from_nanos(-1), Time::new(-1, 999_999_999));
        assert_eq!(Time::from_nanos(i64::MAX), Time::new(i32::MAX, 999_999_999));
    }

    #[test]
    fn yaw_round_trip() {
        for i in -31..=31 {
            let yaw = f64::from(i) * 0.1;
            let q = Quaternion::from_yaw(yaw);
            assert!((q.yaw_rad() - yaw).abs() < 1e-12, "{yaw}");
            assert!((q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0).abs() < 1e-12);
        }
        assert_eq!(Quaternion::default().yaw_rad(), 0.0);
        assert_eq!(Quaternion::default(), Quaternion::IDENTITY);
    }

    #[test]
    fn covariance_json() {
        let mut p = PoseWithCovariance::default();
        p.covariance[35] = 0.5;
        let j = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<PoseWithCovariance>(&j).unwrap(), p);
        let bad = j.replace(",0.5]", "]");
        assert!(serde_json::from_str::<PoseWithCovariance>(&bad).is_err());
    }
}
