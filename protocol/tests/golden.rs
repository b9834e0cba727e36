//! Golden tests against the external reference encoder/decoder `rosbags` (ROS 2 Jazzy type
//! store): `fixtures/<name>.cdr` are its bytes, `fixtures/<name>.json` the values it encoded
//! (both written by `fixtures/make_fixtures.py`). Checked both ways.

use arena_protocol::msg::{
    Clock, LaserScan, Observation, Odometry, PoseArray, TFMessage, TransformStamped, TwistStamped,
};
use arena_protocol::CdrMessage;
use serde::de::DeserializeOwned;
use std::path::PathBuf;

fn fixture(name: &str) -> (Vec<u8>, serde_json::Value) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let cdr = std::fs::read(dir.join(format!("{name}.cdr"))).expect("read .cdr fixture");
    let json = std::fs::read_to_string(dir.join(format!("{name}.json"))).expect("read .json");
    (
        cdr,
        serde_json::from_str(&json).expect("parse .json fixture"),
    )
}

fn golden<T>(name: &str) -> T
where
    T: CdrMessage + DeserializeOwned + PartialEq + std::fmt::Debug,
{
    let (cdr, doc) = fixture(name);
    assert_eq!(doc["type"], T::TYPE_NAME, "{name}: type name");
    let value: T = serde_json::from_value(doc["value"].clone()).expect("fixture value");
    let ours = value.encode();
    if ours != cdr {
        let first = ours.iter().zip(&cdr).position(|(a, b)| a != b);
        panic!(
            "{name}: our encoding differs from rosbags' ({} vs {} bytes, first difference at {first:?})",
            ours.len(),
            cdr.len()
        );
    }
    assert_eq!(
        T::decode(&cdr).expect("decode rosbags bytes"),
        value,
        "{name}"
    );
    value
}

#[test]
fn twist_stamped() {
    let m: TwistStamped = golden("twist_stamped");
    assert_eq!(m.header.frame_id, "robot_3");
    assert_eq!(m.twist.angular.z, -0.75);
}

#[test]
fn pose_array() {
    let m: PoseArray = golden("pose_array");
    assert_eq!(m.poses.len(), 3);
    assert!((m.poses[1].orientation.yaw_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn laser_scan() {
    let m: LaserScan = golden("laser_scan");
    assert_eq!(m.ranges.len(), 360);
    assert!(m.intensities.is_empty());
}

#[test]
fn laser_scan_intensities() {
    let m: LaserScan = golden("laser_scan_intensities");
    assert_eq!(m.intensities.len(), 360);
    assert_eq!(m.intensities[6], 60.0);
}

#[test]
fn odometry() {
    let m: Odometry = golden("odometry");
    assert_eq!(m.header.stamp.nanosec, 999_999_999);
    assert!(m.pose.covariance.iter().all(|&c| c != 0.0));
}

#[test]
fn observation() {
    let m: Observation = golden("observation");
    // odd-length frame_id: 9 bytes with the NUL, so `tick` needs alignment padding
    assert_eq!(m.header.frame_id.len() + 1, 9);
    assert_eq!(m.tick, 17);
    assert_eq!((m.episode, m.truncated), (4, true));
    assert_eq!(m.scan.ranges.len(), 360);
    assert_eq!(m.poses.poses.len(), 3);
}

#[test]
fn transform_stamped() {
    let m: TransformStamped = golden("transform_stamped");
    assert_eq!(m.child_frame_id, "robot_0/base_link");
    assert!((m.transform.rotation.yaw_rad() - 2.0).abs() < 1e-12);
}

#[test]
fn tf_message() {
    let m: TFMessage = golden("tf_message");
    assert_eq!(m.transforms.len(), 2);
    assert_eq!(m.transforms[1].transform.translation.y, 2.125);
}

#[test]
fn clock() {
    let m: Clock = golden("clock");
    assert_eq!(m.clock.as_nanos(), 1_234_500_000_000);
}

/// `schemas.json`: the `ros2msg` text rosbags generates for every recorded type.
#[test]
fn ros2msg_schemas() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let json = std::fs::read_to_string(dir.join("schemas.json")).expect("read schemas.json");
    let theirs: std::collections::BTreeMap<String, String> =
        serde_json::from_str(&json).expect("parse schemas.json");
    let recorded = arena_protocol::schema::RECORDED_TYPES;
    assert_eq!(
        theirs.keys().collect::<Vec<_>>(),
        {
            let mut r: Vec<&str> = recorded.to_vec();
            r.sort();
            r
        },
        "schemas.json lists the recorded types"
    );
    for ty in recorded {
        let ours = arena_protocol::schema::ros2msg(ty).expect("defined");
        assert_eq!(ours, theirs[ty], "{ty}");
    }
}

#[test]
fn shipped_msg_definition() {
    let text = arena_protocol::OBSERVATION_MSG;
    let fields: Vec<(&str, &str)> = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| l.split_once(char::is_whitespace).expect("type name"))
        .map(|(t, n)| (t, n.trim()))
        .collect();
    assert_eq!(
        fields,
        [
            ("std_msgs/Header", "header"),
            ("uint64", "tick"),
            ("uint32", "episode"),
            ("bool", "truncated"),
            ("sensor_msgs/LaserScan", "scan"),
            ("nav_msgs/Odometry", "odom"),
            ("geometry_msgs/PoseArray", "poses"),
        ]
    );
}
