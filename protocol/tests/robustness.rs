//! The decoders never panic: random bytes, every truncation of valid encodings, mutations.

use arena_protocol::cdr::DecodeError;
use arena_protocol::msg::{
    Clock, Header, LaserScan, Observation, Odometry, Pose, PoseArray, Quaternion, TFMessage, Time,
    Transform, TransformStamped, Twist, TwistStamped, Vector3,
};
use arena_protocol::CdrMessage;
use proptest::prelude::*;

fn decode_all(bytes: &[u8]) -> [bool; 8] {
    [
        TwistStamped::decode(bytes).is_ok(),
        PoseArray::decode(bytes).is_ok(),
        LaserScan::decode(bytes).is_ok(),
        Odometry::decode(bytes).is_ok(),
        Observation::decode(bytes).is_ok(),
        TransformStamped::decode(bytes).is_ok(),
        TFMessage::decode(bytes).is_ok(),
        Clock::decode(bytes).is_ok(),
    ]
}

fn samples() -> Vec<Vec<u8>> {
    let header = |f: &str| Header::new(Time::new(5, 123), f);
    let scan = LaserScan {
        header: header("robot_2"),
        angle_min: -1.0,
        angle_max: 1.0,
        angle_increment: 0.5,
        range_max: 3.5,
        ranges: vec![1.0, 2.0, 3.0, 0.5, 0.25],
        intensities: vec![9.0; 5],
        ..Default::default()
    };
    let odom = Odometry {
        header: header("robot_2/odom"),
        child_frame_id: "robot_2".into(),
        ..Default::default()
    };
    let poses = PoseArray {
        header: header("arena"),
        poses: vec![Pose::planar(1.0, 2.0, 0.5), Pose::planar(-1.0, 0.0, 3.0)],
    };
    let cmd = TwistStamped {
        header: header("r"),
        twist: Twist {
            linear: Vector3 {
                x: 0.2,
                ..Default::default()
            },
            ..Default::default()
        },
    };
    let obs = Observation {
        header: header("robot_2"),
        tick: 5,
        episode: 2,
        truncated: true,
        scan: scan.clone(),
        odom: odom.clone(),
        poses: poses.clone(),
    };
    let tf = TransformStamped {
        header: header("arena"),
        child_frame_id: "robot_2/base_link".into(),
        transform: Transform {
            translation: Vector3 {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
            rotation: Quaternion::from_yaw(0.5),
        },
    };
    let tf_message = TFMessage {
        transforms: vec![tf.clone(), tf.clone()],
    };
    vec![
        cmd.encode(),
        poses.encode(),
        scan.encode(),
        odom.encode(),
        obs.encode(),
        tf.encode(),
        tf_message.encode(),
        Clock {
            clock: Time::new(5, 123),
        }
        .encode(),
    ]
}

#[test]
fn every_truncation_is_an_error() {
    for (i, full) in samples().into_iter().enumerate() {
        assert!(decode_all(&full)[i], "sample {i} decodes");
        for len in 0..full.len() {
            // other types may well decode a prefix; its own type must not
            let ok = decode_all(&full[..len]);
            assert!(!ok[i], "sample {i} truncated to {len} still decodes");
        }
    }
    // every prefix of every rosbags fixture is `Truncated` for its own type
    fn check<T: CdrMessage + std::fmt::Debug>(name: &str) {
        let path = format!("{}/tests/fixtures/{name}.cdr", env!("CARGO_MANIFEST_DIR"));
        let cdr = std::fs::read(path).expect("fixture");
        assert!(T::decode(&cdr).is_ok(), "{name}");
        for len in 0..cdr.len() {
            let r = T::decode(&cdr[..len]);
            assert!(
                matches!(r, Err(DecodeError::Truncated { .. })),
                "{name} truncated to {len}: {r:?}"
            );
        }
    }
    check::<TwistStamped>("twist_stamped");
    check::<PoseArray>("pose_array");
    check::<LaserScan>("laser_scan");
    check::<LaserScan>("laser_scan_intensities");
    check::<Odometry>("odometry");
    check::<Observation>("observation");
    check::<TransformStamped>("transform_stamped");
    check::<TFMessage>("tf_message");
    check::<Clock>("clock");
}

#[test]
fn every_single_byte_flip_is_handled() {
    for full in samples() {
        for i in 0..full.len() {
            for x in [0x01, 0x80, 0xFF] {
                let mut b = full.clone();
                b[i] ^= x;
                let _ = decode_all(&b);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2_000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode_all(&bytes);
    }

    #[test]
    fn random_body_after_valid_header_never_panics(
        body in proptest::collection::vec(any::<u8>(), 0..1024)
    ) {
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend(body);
        let _ = decode_all(&bytes);
    }

    #[test]
    fn random_overwrite_of_valid_encodings_never_panics(
        which in 0usize..8,
        pos in any::<prop::sample::Index>(),
        patch in proptest::collection::vec(any::<u8>(), 1..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let mut b = samples().swap_remove(which);
        let at = pos.index(b.len());
        for (i, p) in patch.iter().enumerate() {
            if let Some(x) = b.get_mut(at + i) {
                *x = *p;
            }
        }
        let _ = decode_all(&b);
        let len = cut.index(b.len());
        let _ = decode_all(&b[..len]);
        let full = samples().swap_remove(which);
        prop_assert!(!decode_all(&full[..cut.index(full.len())])[which]);
    }

    #[test]
    fn twist_stamped_round_trips(
        sec in any::<i32>(),
        nanosec in 0u32..1_000_000_000,
        frame in "[a-z0-9_/]{0,40}",
        v in proptest::array::uniform6(-1e6f64..1e6),
    ) {
        let m = TwistStamped {
            header: Header::new(Time::new(sec, nanosec), frame),
            twist: Twist {
                linear: Vector3 { x: v[0], y: v[1], z: v[2] },
                angular: Vector3 { x: v[3], y: v[4], z: v[5] },
            },
        };
        prop_assert_eq!(TwistStamped::decode(&m.encode()), Ok(m));
    }

    #[test]
    fn laser_scan_round_trips(
        frame in "\\PC{0,20}",
        ranges in proptest::collection::vec(0f32..100.0, 0..400),
        with_intensities in any::<bool>(),
    ) {
        let intensities = if with_intensities { ranges.iter().map(|r| r * 2.0).collect() } else { vec![] };
        let m = LaserScan { header: Header::new(Time::new(1, 2), frame), ranges, intensities, ..Default::default() };
        prop_assert_eq!(LaserScan::decode(&m.encode()), Ok(m));
    }
}
