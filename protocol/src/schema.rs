//! The ROS 2 `.msg` definitions (`ros2msg` schemas) of the types Arena records, declared once.
//!
//! An MCAP file of the `ros2` profile (and a rosbag2 `.mcap` bag) carries, for each channel,
//! its type's definition followed by the definition of every type it uses, in the concatenated
//! format rosbag2 writes:
//!
//! ```text
//! std_msgs/Header header
//! geometry_msgs/Twist twist
//! ================================================================================
//! MSG: std_msgs/Header
//! builtin_interfaces/Time stamp
//! ...
//! ```
//!
//! [`ros2msg`] builds that text: the dependencies are read from the field lines themselves
//! (every field type with a `/`), depth first in field order, each once. The definitions are the
//! Jazzy ones without comments or default values (they carry no meaning for decoding);
//! `protocol/tests/golden.rs` checks every text against the one `rosbags` generates from its
//! Jazzy type store.

use crate::cdr::CdrMessage;
use crate::msg::{Clock, LaserScan, Odometry, PoseArray, TFMessage, TwistStamped};

/// The separator line between two definitions (80 `=`), as rosbag2 writes it.
const SEPARATOR: &str =
    "================================================================================\n";

/// Every message definition we know, by its short name (`pkg/Type`, as field types spell it).
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    (
        "geometry_msgs/Quaternion",
        "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    ),
    (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    ),
    (
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    ),
    (
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/TwistStamped",
        "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
    ),
    (
        "geometry_msgs/PoseArray",
        "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n",
    ),
    (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    ),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    ),
    (
        "tf2_msgs/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
    ),
    ("rosgraph_msgs/Clock", "builtin_interfaces/Time clock\n"),
    (
        "sensor_msgs/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
         float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
         float32[] ranges\nfloat32[] intensities\n",
    ),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
    ),
];

/// The full names (`pkg/msg/Type`) of the types Arena records in `run.mcap`.
pub const RECORDED_TYPES: [&str; 6] = [
    LaserScan::TYPE_NAME,
    Odometry::TYPE_NAME,
    PoseArray::TYPE_NAME,
    TwistStamped::TYPE_NAME,
    TFMessage::TYPE_NAME,
    Clock::TYPE_NAME,
];

/// `pkg/msg/Type` → `pkg/Type` (the spelling of field types and `MSG:` lines).
fn short_name(type_name: &str) -> String {
    match type_name.split_once("/msg/") {
        Some((pkg, ty)) => format!("{pkg}/{ty}"),
        None => type_name.to_string(),
    }
}

fn definition(short: &str) -> Option<&'static str> {
    DEFINITIONS
        .iter()
        .find(|(name, _)| *name == short)
        .map(|(_, text)| *text)
}

/// The complex field types of a definition, in field order (`pkg/Type`, arrays stripped).
fn field_types(text: &str) -> impl Iterator<Item = &str> {
    text.lines()
        .filter_map(|line| line.split_whitespace().next())
        .map(|ty| ty.split('[').next().unwrap_or(ty))
        .filter(|ty| ty.contains('/'))
}

/// The `ros2msg` schema of `type_name` (`pkg/msg/Type`, e.g. [`CdrMessage::TYPE_NAME`]): its
/// definition, then every dependency's after a separator and a `MSG: pkg/Type` line. `None` for
/// a type this crate does not define.
pub fn ros2msg(type_name: &str) -> Option<String> {
    let root = short_name(type_name);
    let mut text = definition(&root)?.to_string();
    let mut seen = vec![root.clone()];
    // Depth first, in field order: a stack of the field types still to visit.
    let mut stack: Vec<&str> = field_types(definition(&root)?).collect();
    stack.reverse();
    while let Some(dep) = stack.pop() {
        if seen.iter().any(|s| s == dep) {
            continue;
        }
        let body = definition(dep)?;
        seen.push(dep.to_string());
        text.push_str(SEPARATOR);
        text.push_str("MSG: ");
        text.push_str(dep);
        text.push('\n');
        text.push_str(body);
        let mut deps: Vec<&str> = field_types(body).collect();
        deps.reverse();
        stack.extend(deps);
    }
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_recorded_type_and_dependency_is_defined() {
        for ty in RECORDED_TYPES {
            let text = ros2msg(ty).unwrap_or_else(|| panic!("{ty}"));
            for name in text.lines().filter_map(|l| l.strip_prefix("MSG: ")) {
                assert!(definition(name).is_some(), "{name}");
            }
            assert_eq!(
                text.matches("MSG: ").count(),
                text.matches(SEPARATOR).count()
            );
        }
        assert_eq!(ros2msg("arena_msgs/msg/Observation"), None);
    }

    #[test]
    fn dependencies_once_depth_first() {
        let text = ros2msg(TFMessage::TYPE_NAME).unwrap();
        let order: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            order,
            [
                "geometry_msgs/TransformStamped",
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3",
                "geometry_msgs/Quaternion",
            ]
        );
        assert!(text.starts_with("geometry_msgs/TransformStamped[] transforms\n"));
    }
}
