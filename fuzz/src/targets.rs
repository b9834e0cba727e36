//! The decoders the network reaches, each with its seeds (real messages).

use arena_protocol::cdr::CdrMessage;
use arena_protocol::control::ResetRequest;
use arena_protocol::msg::{
    Clock, LaserScan, Observation, Odometry, PoseArray, TFMessage, TransformStamped, TwistStamped,
};
use arena_protocol::telemetry::Telemetry;
use arena_protocol::truth::{Truth, TruthRobot};

/// One decoder under test.
pub struct Target {
    /// Its name on the command line (`--target`).
    pub name: &'static str,
    /// The inputs a campaign starts from.
    pub seeds: fn() -> Vec<Vec<u8>>,
    /// Decodes one input: `true` if accepted, `false` if refused with a typed error; panics on
    /// a bug (a decoder's panic, or an accepted message that does not survive a round trip).
    pub run: fn(&[u8]) -> bool,
    /// Whether the input is JSON (the campaign adds JSON-aware mutations).
    pub json: bool,
}

/// A CDR message must decode or be refused; decoded, its encoding must decode to itself.
fn cdr<T: CdrMessage + PartialEq + std::fmt::Debug>(bytes: &[u8]) -> bool {
    match T::decode(bytes) {
        Ok(message) => {
            let again = T::decode(&message.encode()).expect("a decoded message re-encodes");
            assert_eq!(again, message, "a decoded message round-trips");
            true
        }
        Err(_) => false,
    }
}

/// The target of CDR type `$type`, seeded with rosbags' golden fixtures `$file`s (real ROS 2
/// encodings) and the type's default value.
macro_rules! cdr_target {
    ($name:literal, $type:ty, $($file:literal),+) => {
        Target {
            name: $name,
            seeds: || {
                vec![
                    $(include_bytes!(concat!("../../protocol/tests/fixtures/", $file)).to_vec(),)+
                    <$type>::default().encode(),
                ]
            },
            run: cdr::<$type>,
            json: false,
        }
    };
}

fn telemetry_seeds() -> Vec<Vec<u8>> {
    let learning = Telemetry {
        tick: 41_999,
        reward: Some(-0.25),
        cr: Some(0.031),
        action: Some(3),
        q_values: vec![0.5, -1.25, 3.0, 0.0, 2.5e-7],
        k_t: Some(1.0),
        loss: Some(0.0125),
        self_index: Some(1),
        prediction: Some([1.2, 0.4, 1.3, 0.5]),
    };
    vec![
        learning.encode(),
        Telemetry::default().encode(),
        br#"{"tick":7,"reward":1.0}"#.to_vec(),
    ]
}

fn truth_seeds() -> Vec<Vec<u8>> {
    let robot = |x_m: f64, reflex: &str| TruthRobot {
        x_m,
        y_m: 1.25,
        heading_rad: -3.0,
        reflex: reflex.to_string(),
        collisions: 3,
        wall_triggers: 12,
        last_trigger_tick: Some(998),
        last_trigger: Some("wall".to_string()),
        reward_mean: Some(0.25),
        cr: Some(0.5),
    };
    let truth = Truth {
        tick: 1000,
        arena_side_m: 2.5,
        robot_radius_m: 0.105,
        robots: vec![robot(0.5, "drive"), robot(2.0, "stopped")],
        reflex_triggers: 1,
        contacts: 0,
        min_robot_distance_m: 1.5,
    };
    let alone = Truth {
        robots: vec![robot(1.0, "turning")],
        min_robot_distance_m: -1.0,
        ..truth.clone()
    };
    vec![truth.encode(), alone.encode()]
}

/// Every target, in the order a campaign runs them.
pub const TARGETS: &[Target] = &[
    cdr_target!("observation", Observation, "observation.cdr"),
    cdr_target!(
        "laser_scan",
        LaserScan,
        "laser_scan.cdr",
        "laser_scan_intensities.cdr"
    ),
    cdr_target!("odometry", Odometry, "odometry.cdr"),
    cdr_target!("pose_array", PoseArray, "pose_array.cdr"),
    cdr_target!("twist_stamped", TwistStamped, "twist_stamped.cdr"),
    cdr_target!("tf_message", TFMessage, "tf_message.cdr"),
    cdr_target!(
        "transform_stamped",
        TransformStamped,
        "transform_stamped.cdr"
    ),
    cdr_target!("clock", Clock, "clock.cdr"),
    Target {
        name: "telemetry",
        seeds: telemetry_seeds,
        run: |bytes| Telemetry::decode(bytes).is_ok(),
        json: true,
    },
    Target {
        name: "control_reset",
        seeds: || {
            vec![
                ResetRequest { seed: Some(7) }.encode(),
                ResetRequest::default().encode(),
                Vec::new(),
            ]
        },
        run: |bytes| match ResetRequest::decode(bytes) {
            Ok(request) => {
                let again = ResetRequest::decode(&request.encode()).expect("re-encodes");
                assert_eq!(again, request, "a decoded reset request round-trips");
                true
            }
            Err(_) => false,
        },
        json: true,
    },
    Target {
        name: "truth",
        seeds: truth_seeds,
        run: |bytes| Truth::decode(bytes).is_ok(),
        json: true,
    },
];
