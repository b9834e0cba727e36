//! The robot firmware's safety reflex, run at every lidar instant.
//!
//! `Drive` obeys the agent. When the frontal minimum falls below the threshold the firmware
//! fires (onset, reported with its cause), holds the wheels at 0 for the stop time, then turns on
//! the spot until the frontal minimum is back at or above the threshold, then drives again. The
//! stop is counted in whole lidar periods so that it never drifts with floating-point sums. When
//! the stop ends with the front already clear, the robot drives again without turning ("turn
//! until clear" with nothing to clear).

use crate::velocity::{Command, Twist2};

/// What the firmware is doing, as exposed in the ground truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReflexState {
    /// Obeying the agent's command.
    Drive,
    /// Wheels held at 0 after a trigger.
    Stopped {
        /// Time left before turning, a multiple of the lidar period.
        remaining_secs: f64,
    },
    /// Turning on the spot until the front is clear.
    Turning,
}

impl ReflexState {
    /// Lower-case name: `"drive"`, `"stopped"` or `"turning"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            ReflexState::Drive => "drive",
            ReflexState::Stopped { .. } => "stopped",
            ReflexState::Turning => "turning",
        }
    }
}

/// Firmware parameters, fixed for a world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ReflexParams {
    pub threshold_m: f64,
    pub stop_lidar_periods: u32,
    pub turn_rate_radps: f64,
    pub lidar_hz: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Drive,
    Stopped { remaining_lidar_periods: u32 },
    Turning,
}

/// One robot's firmware state machine.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Firmware {
    phase: Phase,
}

impl Firmware {
    pub fn new() -> Self {
        Self {
            phase: Phase::Drive,
        }
    }

    /// The body twist the firmware drives the wheels at, given the agent's (clamped) command.
    pub fn driven_twist(&self, command: Command, params: &ReflexParams) -> Twist2 {
        match self.phase {
            Phase::Drive => command.into(),
            Phase::Stopped { .. } => Twist2::default(),
            Phase::Turning => Twist2 {
                linear_mps: 0.0,
                angular_radps: params.turn_rate_radps,
            },
        }
    }

    /// Advances the state machine by one lidar period with the scan just taken.
    /// Returns `true` at a trigger onset (a transition out of `Drive`).
    pub fn on_scan(&mut self, frontal_min_m: f64, params: &ReflexParams) -> bool {
        let clear = frontal_min_m >= params.threshold_m;
        match self.phase {
            Phase::Drive => {
                if clear {
                    return false;
                }
                self.phase = match params.stop_lidar_periods {
                    0 => Phase::Turning,
                    n => Phase::Stopped {
                        remaining_lidar_periods: n,
                    },
                };
                true
            }
            Phase::Stopped {
                remaining_lidar_periods,
            } => {
                let left = remaining_lidar_periods.saturating_sub(1);
                self.phase = match (left, clear) {
                    (0, true) => Phase::Drive,
                    (0, false) => Phase::Turning,
                    (n, _) => Phase::Stopped {
                        remaining_lidar_periods: n,
                    },
                };
                false
            }
            Phase::Turning => {
                if clear {
                    self.phase = Phase::Drive;
                }
                false
            }
        }
    }

    /// The public view of the state.
    pub fn state(&self, params: &ReflexParams) -> ReflexState {
        match self.phase {
            Phase::Drive => ReflexState::Drive,
            Phase::Stopped {
                remaining_lidar_periods,
            } => ReflexState::Stopped {
                remaining_secs: f64::from(remaining_lidar_periods) / f64::from(params.lidar_hz),
            },
            Phase::Turning => ReflexState::Turning,
        }
    }

    /// Two words for bitwise state comparisons.
    pub fn fingerprint(&self) -> [u64; 2] {
        match self.phase {
            Phase::Drive => [0, 0],
            Phase::Stopped {
                remaining_lidar_periods,
            } => [1, u64::from(remaining_lidar_periods)],
            Phase::Turning => [2, 0],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMS: ReflexParams = ReflexParams {
        threshold_m: 0.225,
        stop_lidar_periods: 25,
        turn_rate_radps: 0.5,
        lidar_hz: 5,
    };

    #[test]
    fn drive_stop_turn_drive() {
        let mut fw = Firmware::new();
        let cmd = Command::new(0.25, 0.1);
        assert!(!fw.on_scan(0.3, &PARAMS));
        assert_eq!(fw.driven_twist(cmd, &PARAMS), cmd.into());
        assert!(fw.on_scan(0.2, &PARAMS), "onset");
        assert_eq!(
            fw.state(&PARAMS),
            ReflexState::Stopped {
                remaining_secs: 5.0
            }
        );
        assert_eq!(fw.driven_twist(cmd, &PARAMS), Twist2::default());
        for k in 1..25 {
            assert!(!fw.on_scan(0.2, &PARAMS), "no re-trigger while stopped");
            assert_eq!(fw.state(&PARAMS).as_str(), "stopped", "period {k}");
        }
        assert!(!fw.on_scan(0.2, &PARAMS));
        assert_eq!(fw.state(&PARAMS), ReflexState::Turning);
        assert_eq!(fw.driven_twist(cmd, &PARAMS).angular_radps, 0.5);
        assert_eq!(fw.driven_twist(cmd, &PARAMS).linear_mps, 0.0);
        assert!(!fw.on_scan(0.224, &PARAMS));
        assert_eq!(fw.state(&PARAMS), ReflexState::Turning);
        assert!(!fw.on_scan(0.225, &PARAMS));
        assert_eq!(fw.state(&PARAMS), ReflexState::Drive);
        assert!(fw.on_scan(0.1, &PARAMS), "a new onset after driving again");
    }

    #[test]
    fn clear_at_end_of_stop_drives_at_once() {
        let mut fw = Firmware::new();
        assert!(fw.on_scan(0.2, &PARAMS));
        for _ in 0..24 {
            fw.on_scan(0.2, &PARAMS);
        }
        fw.on_scan(1.0, &PARAMS);
        assert_eq!(fw.state(&PARAMS), ReflexState::Drive);
    }
}
