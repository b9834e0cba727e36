//! Simulation parameters ([`SimConfig`]) and the integer timing derived from them.

use crate::error::SimError;

/// The seed's text form: a TOML integer is signed 64-bit, so a seed above 2^63 − 1 (half of the
/// hashed seeds a study derives) is written as a decimal string, every other one as an integer;
/// reading takes either (a negative integer or a string that is no `u64` is an error).
pub mod seed_format {
    use serde::{de, Deserializer, Serializer};

    /// Writes `seed` as an integer when a TOML integer can hold it, else as a decimal string.
    pub fn serialize<S: Serializer>(seed: &u64, serializer: S) -> Result<S::Ok, S::Error> {
        if i64::try_from(*seed).is_ok() {
            serializer.serialize_u64(*seed)
        } else {
            serializer.serialize_str(&seed.to_string())
        }
    }

    /// Reads a seed written as a non-negative integer or as a decimal string.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<u64, D::Error> {
        struct Seed;
        impl de::Visitor<'_> for Seed {
            type Value = u64;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a seed: an integer in 0..2^64, or one as a decimal string")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
                Ok(v)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
                u64::try_from(v).map_err(|_| E::custom(format!("a seed cannot be negative: {v}")))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
                v.parse()
                    .map_err(|_| E::custom(format!("not a seed in 0..2^64: {v:?}")))
            }
        }
        deserializer.deserialize_any(Seed)
    }
}

/// Every parameter of the simulated arena, robots, lidar and firmware.
///
/// Defaults reproduce the paper's setup (docs/design.md §2): a 2.5 m walled square, two TurtleBot3
/// Burger robots, a 360-ray lidar at 5 Hz, a 0.225 m reflex with a 5 s stop, a 1 s control period.
/// Lengths are in metres, angles in radians unless the name says `deg`, rates in hertz.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Seed of the world's single RNG (spawn poses, lidar and pose noise, pose-list shuffling).
    /// Written as an integer up to 2^63 − 1 and as a decimal string above (a TOML integer is
    /// signed 64-bit: [`seed_format`]); read from either.
    #[serde(with = "seed_format")]
    pub seed: u64,
    /// Number of robots (≥ 1).
    pub robot_count: usize,
    /// Side of the walled square; the inner faces of the walls are at 0 and `arena_side_m`.
    pub arena_side_m: f64,
    /// Radius of a robot's circular body (Burger: 0.105 m).
    pub robot_radius_m: f64,
    /// Distance between the two wheels (Burger: 0.160 m).
    pub wheel_base_m: f64,
    /// Wheel radius (Burger: 0.033 m). Informational: the unicycle model works on body speeds.
    pub wheel_radius_m: f64,
    /// Largest |linear speed|; commands above are clamped here (the server rejects them first).
    pub max_linear_mps: f64,
    /// Largest |angular speed|; commands above are clamped here.
    pub max_angular_radps: f64,
    /// Simulated time between two ticks (control period). `period_secs * lidar_hz` must be an
    /// integer, so that every tick falls on a lidar instant.
    pub period_secs: f64,
    /// Physics substeps per simulated second, 30..=60, a multiple of `lidar_hz`.
    pub physics_hz: u32,
    /// Lidar scan rate, which is also the rate the firmware reflex runs at.
    pub lidar_hz: u32,
    /// Rays per scan, evenly spread over a full turn; ray 0 looks straight ahead, then CCW.
    pub lidar_rays: usize,
    /// Shortest reading; closer returns read this value.
    pub lidar_range_min_m: f64,
    /// Longest reading; farther (or absent) returns read this value.
    pub lidar_range_max_m: f64,
    /// Standard deviation of the Gaussian noise added to each return (0 = exact).
    pub lidar_noise_std_m: f64,
    /// Standard deviation of the Gaussian noise added to x and y in the shuffled pose list.
    pub pose_noise_std_m: f64,
    /// The reflex fires when the frontal minimum falls below this distance (from the lidar).
    pub reflex_threshold_m: f64,
    /// Half-width of the frontal zone: rays within ±this angle of straight ahead, inclusive.
    pub reflex_half_angle_deg: f64,
    /// How long the firmware holds the wheels at 0 after a trigger (rounded up to lidar periods).
    pub reflex_stop_secs: f64,
    /// Signed on-the-spot turn rate after the stop, until the front is clear (non-zero).
    pub reflex_turn_rate_radps: f64,
    /// Smallest distance between robot centres at spawn; robots also spawn at least half of it
    /// from every wall. At least two robot radii.
    pub spawn_clearance_m: f64,
    /// Move the bodies without a rapier step during a substep in which no two colliders can
    /// come within rapier's contact prediction distance, with rapier's own integration
    /// arithmetic (bit-identical results; see `physics::Physics::step`). `false` steps rapier
    /// every substep.
    pub contact_free_shortcut: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            robot_count: 2,
            arena_side_m: 2.5,
            robot_radius_m: 0.105,
            wheel_base_m: 0.160,
            wheel_radius_m: 0.033,
            max_linear_mps: 0.26,
            max_angular_radps: 2.84,
            period_secs: 1.0,
            physics_hz: 30,
            lidar_hz: 5,
            lidar_rays: 360,
            lidar_range_min_m: 0.12,
            lidar_range_max_m: 3.5,
            lidar_noise_std_m: 0.01,
            pose_noise_std_m: 0.0,
            reflex_threshold_m: 0.225,
            reflex_half_angle_deg: 70.0,
            reflex_stop_secs: 5.0,
            reflex_turn_rate_radps: 0.5,
            spawn_clearance_m: 0.5,
            contact_free_shortcut: true,
        }
    }
}

/// Relative tolerance when checking that a product of rates and durations is an integer.
const INTEGER_TOLERANCE: f64 = 1e-9;

/// Largest robot count accepted (the pose list and contact bookkeeping are O(N²)).
pub const MAX_ROBOT_COUNT: usize = 64;

fn invalid(field: &'static str, reason: impl Into<String>) -> SimError {
    SimError::InvalidConfig {
        field,
        reason: reason.into(),
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be finite and > 0, got {value}"),
        ))
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be finite and >= 0, got {value}"),
        ))
    }
}

/// `value` as an integer if it is one (within a relative tolerance).
fn as_integer(value: f64) -> Option<u64> {
    let rounded = value.round();
    let close = (value - rounded).abs() <= INTEGER_TOLERANCE * value.abs().max(1.0);
    (close && rounded >= 0.0 && rounded <= u32::MAX as f64).then_some(rounded as u64)
}

impl SimConfig {
    /// Checks every field and their relations; [`World::new`](crate::World::new) calls it.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.robot_count == 0 || self.robot_count > MAX_ROBOT_COUNT {
            return Err(invalid(
                "robot_count",
                format!("must be in 1..={MAX_ROBOT_COUNT}, got {}", self.robot_count),
            ));
        }
        positive("arena_side_m", self.arena_side_m)?;
        positive("robot_radius_m", self.robot_radius_m)?;
        positive("wheel_base_m", self.wheel_base_m)?;
        positive("wheel_radius_m", self.wheel_radius_m)?;
        positive("max_linear_mps", self.max_linear_mps)?;
        positive("max_angular_radps", self.max_angular_radps)?;
        positive("period_secs", self.period_secs)?;
        if !(30..=60).contains(&self.physics_hz) {
            return Err(invalid(
                "physics_hz",
                format!("must be in 30..=60, got {}", self.physics_hz),
            ));
        }
        if self.lidar_hz == 0 || !self.physics_hz.is_multiple_of(self.lidar_hz) {
            return Err(invalid(
                "lidar_hz",
                format!(
                    "must be > 0 and divide physics_hz ({}), got {}",
                    self.physics_hz, self.lidar_hz
                ),
            ));
        }
        match as_integer(self.period_secs * f64::from(self.lidar_hz)) {
            Some(n) if n >= 1 => {}
            _ => {
                return Err(invalid(
                    "period_secs",
                    format!(
                        "times lidar_hz ({}) must be a positive integer, got {}",
                        self.lidar_hz, self.period_secs
                    ),
                ))
            }
        }
        if self.lidar_rays == 0 || self.lidar_rays > 100_000 {
            return Err(invalid(
                "lidar_rays",
                format!("must be in 1..=100000, got {}", self.lidar_rays),
            ));
        }
        positive("lidar_range_min_m", self.lidar_range_min_m)?;
        positive("lidar_range_max_m", self.lidar_range_max_m)?;
        if self.lidar_range_min_m >= self.lidar_range_max_m {
            return Err(invalid(
                "lidar_range_min_m",
                format!(
                    "must be < lidar_range_max_m ({}), got {}",
                    self.lidar_range_max_m, self.lidar_range_min_m
                ),
            ));
        }
        non_negative("lidar_noise_std_m", self.lidar_noise_std_m)?;
        non_negative("pose_noise_std_m", self.pose_noise_std_m)?;
        positive("reflex_threshold_m", self.reflex_threshold_m)?;
        if self.reflex_threshold_m >= self.lidar_range_max_m {
            return Err(invalid(
                "reflex_threshold_m",
                format!(
                    "must be < lidar_range_max_m ({}), got {}",
                    self.lidar_range_max_m, self.reflex_threshold_m
                ),
            ));
        }
        if !(self.reflex_half_angle_deg.is_finite()
            && (0.0..=180.0).contains(&self.reflex_half_angle_deg))
        {
            return Err(invalid(
                "reflex_half_angle_deg",
                format!("must be in [0, 180], got {}", self.reflex_half_angle_deg),
            ));
        }
        non_negative("reflex_stop_secs", self.reflex_stop_secs)?;
        if !(self.reflex_turn_rate_radps.is_finite() && self.reflex_turn_rate_radps != 0.0) {
            return Err(invalid(
                "reflex_turn_rate_radps",
                format!(
                    "must be finite and non-zero, got {}",
                    self.reflex_turn_rate_radps
                ),
            ));
        }
        positive("spawn_clearance_m", self.spawn_clearance_m)?;
        if self.spawn_clearance_m < 2.0 * self.robot_radius_m {
            return Err(invalid(
                "spawn_clearance_m",
                format!(
                    "must be >= 2 * robot_radius_m ({}), got {}",
                    2.0 * self.robot_radius_m,
                    self.spawn_clearance_m
                ),
            ));
        }
        if self.spawn_clearance_m >= self.arena_side_m {
            return Err(invalid(
                "spawn_clearance_m",
                format!(
                    "must be < arena_side_m ({}), got {}",
                    self.arena_side_m, self.spawn_clearance_m
                ),
            ));
        }
        Ok(())
    }

    /// Integer timing of a validated config.
    pub(crate) fn timing(&self) -> Timing {
        let lidar_per_tick = as_integer(self.period_secs * f64::from(self.lidar_hz))
            .expect("validated config") as u32;
        let stop_periods =
            (self.reflex_stop_secs * f64::from(self.lidar_hz) * (1.0 - INTEGER_TOLERANCE)).ceil();
        Timing {
            substeps_per_lidar: self.physics_hz / self.lidar_hz,
            lidar_per_tick,
            substep_secs: 1.0 / f64::from(self.physics_hz),
            stop_lidar_periods: stop_periods.min(f64::from(u32::MAX)) as u32,
        }
    }
}

/// Integer clock of the simulation: a tick is `lidar_per_tick` lidar periods, each made of
/// `substeps_per_lidar` physics substeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Timing {
    pub substeps_per_lidar: u32,
    pub lidar_per_tick: u32,
    pub substep_secs: f64,
    /// Length of the reflex stop, in lidar periods.
    pub stop_lidar_periods: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_has_paper_timing() {
        let config = SimConfig::default();
        config.validate().unwrap();
        let timing = config.timing();
        assert_eq!(timing.substeps_per_lidar, 6);
        assert_eq!(timing.lidar_per_tick, 5);
        assert_eq!(timing.stop_lidar_periods, 25);
    }

    #[test]
    fn rejects_bad_rates() {
        let bad = |f: fn(&mut SimConfig)| {
            let mut c = SimConfig::default();
            f(&mut c);
            c.validate().unwrap_err()
        };
        bad(|c| c.physics_hz = 29);
        bad(|c| c.physics_hz = 61);
        bad(|c| c.physics_hz = 32); // not a multiple of 5
        bad(|c| c.period_secs = 0.3); // 1.5 lidar periods
        bad(|c| c.robot_count = 0);
        bad(|c| c.lidar_range_min_m = 4.0);
        bad(|c| c.spawn_clearance_m = 0.1);
        bad(|c| c.reflex_turn_rate_radps = 0.0);
        bad(|c| c.arena_side_m = f64::NAN);
        let ok = SimConfig {
            physics_hz: 60,
            lidar_hz: 10,
            period_secs: 0.5,
            ..SimConfig::default()
        };
        ok.validate().unwrap();
        assert_eq!(ok.timing().lidar_per_tick, 5);
        assert_eq!(ok.timing().substeps_per_lidar, 6);
        assert_eq!(ok.timing().stop_lidar_periods, 50);
    }

    #[test]
    fn serde_fills_defaults_and_rejects_unknown_fields() {
        let config: SimConfig = serde_json::from_str(r#"{"seed": 7, "robot_count": 3}"#).unwrap();
        assert_eq!(config.seed, 7);
        assert_eq!(config.robot_count, 3);
        assert_eq!(config.arena_side_m, 2.5);
        assert!(serde_json::from_str::<SimConfig>(r#"{"sede": 7}"#).is_err());
        let back: SimConfig =
            serde_json::from_str(&serde_json::to_string(&config).unwrap()).unwrap();
        assert_eq!(back, config);
    }
}
