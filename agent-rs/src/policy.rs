//! Policies: a decision per observation. The DQN of the paper plugs in as one more
//! implementation of [`Policy`].

use std::collections::BTreeMap;

use arena_core::{derive_seed, OrcaConfig, OrcaInput, OrcaPolicy, Pose2, SeedPurpose};
use arena_protocol::msg::{Observation, Pose};
use arena_protocol::telemetry::Telemetry;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's linear speed while no obstacle is near, in m/s (above a real Burger's 0.22).
pub const PAPER_LINEAR_MPS: f64 = 0.25;
/// The paper's action set: angular speeds in rad/s.
pub const PAPER_ANGULAR_ACTIONS_RADPS: [f64; 3] = arena_core::ACTIONS_RADPS;

/// A velocity command in the robot's frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Action {
    /// Forward speed in m/s.
    pub linear_mps: f64,
    /// Turn rate in rad/s, counter-clockwise positive.
    pub angular_radps: f64,
}

/// What a policy decided for one observation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Decision {
    /// The command to send.
    pub action: Action,
    /// What to report on the telemetry key before the command (None: report nothing).
    pub telemetry: Option<Telemetry>,
}

/// What a learning policy's last decision was computed from, beyond its telemetry.
#[derive(Clone, Debug, PartialEq)]
pub struct DecisionInputs {
    /// The DQN's state s_t.
    pub state: Vec<f32>,
    /// π(·|s_t), the Boltzmann probabilities the action was drawn from.
    pub probabilities: Vec<f64>,
    /// The uniform draw that picked the action from them.
    pub draw: f64,
}

/// Chooses one action per observation. Called once per tick, in tick order.
pub trait Policy {
    /// The decision for this observation. An error ends the agent (with its records kept).
    fn decide(&mut self, obs: &Observation) -> anyhow::Result<Decision>;

    /// Called once when the run ends: flush records, save models.
    fn finish(&mut self) -> anyhow::Result<()> {
        Ok(())
    }

    /// Every learner setting the policy uses, by name, with its value (`agent.json`'s
    /// `hyperparameters`); empty for scripted policies.
    fn hyperparameters(&self) -> BTreeMap<String, serde_json::Value> {
        BTreeMap::new()
    }

    /// What the last decision was computed from (for `arena-agent twin`, which compares the
    /// languages' agents tick by tick); `None` for scripted policies.
    fn last_inputs(&self) -> Option<DecisionInputs> {
        None
    }
}

/// Always straight ahead at a fixed speed.
#[derive(Clone, Debug)]
pub struct Straight {
    /// Forward speed in m/s.
    pub linear_mps: f64,
}

impl Policy for Straight {
    fn decide(&mut self, _obs: &Observation) -> anyhow::Result<Decision> {
        Ok(Decision {
            action: Action {
                linear_mps: self.linear_mps,
                angular_radps: 0.0,
            },
            telemetry: None,
        })
    }
}

/// A uniformly random action of the set `[−turn, 0, +turn]` each tick, drawn from a
/// `ChaCha8Rng` seeded with `derive_seed(seed, SeedPurpose::Policy, 0)` (as the Python
/// `RandomTurns`).
#[derive(Clone, Debug)]
pub struct RandomTurns {
    linear_mps: f64,
    turn_radps: f64,
    rng: ChaCha8Rng,
}

impl RandomTurns {
    /// A random policy driving at `linear_mps` with the paper's turn rate, reproducible from
    /// `seed`.
    pub fn new(linear_mps: f64, seed: u64) -> Self {
        Self::with_turn(linear_mps, arena_core::TURN_RADPS, seed)
    }

    /// The same with turning actions of `±turn_radps`.
    pub fn with_turn(linear_mps: f64, turn_radps: f64, seed: u64) -> Self {
        RandomTurns {
            linear_mps,
            turn_radps,
            rng: ChaCha8Rng::seed_from_u64(derive_seed(seed, SeedPurpose::Policy, 0)),
        }
    }
}

impl Policy for RandomTurns {
    fn decide(&mut self, _obs: &Observation) -> anyhow::Result<Decision> {
        let index = self.rng.random_range(0..PAPER_ANGULAR_ACTIONS_RADPS.len());
        Ok(Decision {
            action: Action {
                linear_mps: self.linear_mps,
                angular_radps: arena_core::action_angular_radps_with(index, self.turn_radps)
                    .ok_or_else(|| anyhow::anyhow!("action {index} out of range"))?,
            },
            telemetry: None,
        })
    }
}

/// A reactive baseline without learning: turns, at its turn rate, towards whichever
/// side zone (right or left third of the frontal −70°..+70°, as in the DQN's state) has more
/// room, and goes straight only when everything ahead is farther than `clear_m`.
///
/// It bounds from below what a policy over the same actions can reach in the arena, so a DQN
/// doing worse than it has not learnt what the state allows.
#[derive(Clone, Debug)]
pub struct Avoid {
    /// Forward speed in m/s.
    pub linear_mps: f64,
    /// Turn rate in rad/s.
    pub turn_radps: f64,
    /// Go straight when every frontal zone is at least this far.
    pub clear_m: f64,
}

impl Default for Avoid {
    fn default() -> Self {
        Self {
            linear_mps: PAPER_LINEAR_MPS,
            turn_radps: arena_core::TURN_RADPS,
            clear_m: 1.5,
        }
    }
}

impl Avoid {
    /// The angular speed for zone minima `[right, centre, left]` in metres.
    pub fn turn_radps(&self, zones_m: [f64; 3]) -> f64 {
        let [right, centre, left] = zones_m;
        let turn = self.turn_radps;
        if right.min(centre).min(left) >= self.clear_m {
            0.0
        } else if left >= right {
            turn
        } else {
            -turn
        }
    }
}

impl Policy for Avoid {
    fn decide(&mut self, obs: &Observation) -> anyhow::Result<Decision> {
        let zones_m = arena_core::zones::zone_minima(&obs.scan.ranges);
        Ok(Decision {
            action: Action {
                linear_mps: self.linear_mps,
                angular_radps: self.turn_radps(zones_m),
            },
            telemetry: None,
        })
    }
}

/// The ORCA baseline ([`arena_core::orca`], the same code as the Python agent's `Orca`): each
/// tick it identifies itself in the anonymous pose list, estimates every robot's velocity from
/// the previous tick's list, solves ORCA against the walls and the other robots for a preferred
/// velocity straight ahead, and takes the action of `[−turn, 0, +turn]` whose heading after the
/// tick is nearest the ORCA velocity's direction. It reports its action and self-identification
/// as telemetry.
#[derive(Clone, Debug)]
pub struct Orca {
    core: OrcaPolicy,
}

impl Orca {
    /// An ORCA policy with `config` (checked).
    pub fn new(config: OrcaConfig) -> anyhow::Result<Self> {
        Ok(Orca {
            core: OrcaPolicy::new(config)?,
        })
    }

    /// The default settings driving at `linear_mps` with turns of `±turn_radps`.
    pub fn with_speeds(linear_mps: f64, turn_radps: f64) -> anyhow::Result<Self> {
        Self::new(OrcaConfig {
            linear_mps,
            turn_radps,
            ..OrcaConfig::default()
        })
    }

    /// The settings.
    pub fn config(&self) -> &OrcaConfig {
        self.core.config()
    }
}

fn pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.position.x, p.position.y, p.orientation.yaw_rad())
}

impl Policy for Orca {
    fn decide(&mut self, obs: &Observation) -> anyhow::Result<Decision> {
        let poses: Vec<Pose2> = obs.poses.poses.iter().map(pose2).collect();
        let d = self.core.decide(&OrcaInput {
            tick: obs.tick,
            episode: obs.episode,
            stamp_s: obs.header.stamp.as_secs_f64(),
            odom: pose2(&obs.odom.pose.pose),
            scan: &obs.scan.ranges,
            poses: &poses,
        })?;
        Ok(Decision {
            action: Action {
                linear_mps: d.linear_mps,
                angular_radps: d.angular_radps,
            },
            telemetry: Some(Telemetry {
                tick: obs.tick,
                action: Some(d.action),
                self_index: Some(d.self_index),
                ..Telemetry::default()
            }),
        })
    }

    /// `{"orca": the OrcaConfig}`.
    fn hyperparameters(&self) -> BTreeMap<String, serde_json::Value> {
        BTreeMap::from([(
            "orca".to_string(),
            serde_json::to_value(self.core.config()).unwrap_or_default(),
        )])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn avoid_turns_towards_the_open_side() {
        let p = Avoid::default();
        assert_eq!(p.turn_radps([0.3, 1.0, 2.0]), 0.15);
        assert_eq!(p.turn_radps([2.0, 1.0, 0.3]), -0.15);
        assert_eq!(p.turn_radps([2.0, 3.0, 1.6]), 0.0);
    }

    #[test]
    fn random_turns_are_seeded_and_cover_the_action_set() {
        let obs = Observation::default();
        let mut a = RandomTurns::new(PAPER_LINEAR_MPS, 3);
        let mut b = RandomTurns::new(PAPER_LINEAR_MPS, 3);
        let mut c = RandomTurns::new(PAPER_LINEAR_MPS, 4);
        let run = |p: &mut RandomTurns| {
            (0..300)
                .map(|_| p.decide(&obs).unwrap().action.angular_radps)
                .collect::<Vec<_>>()
        };
        let (ra, rb, rc) = (run(&mut a), run(&mut b), run(&mut c));
        assert_eq!(ra, rb);
        assert_ne!(ra, rc);
        for action in PAPER_ANGULAR_ACTIONS_RADPS {
            assert!(ra.contains(&action));
        }
    }

    #[test]
    fn orca_decides_from_an_observation_and_reports_itself() {
        use arena_protocol::msg::{Point, Quaternion};
        let pose = |x: f64, y: f64, yaw: f64| Pose {
            position: Point { x, y, z: 0.0 },
            orientation: Quaternion::from_yaw(yaw),
        };
        let mut p = Orca::with_speeds(0.25, 0.5).unwrap();
        assert!(Orca::with_speeds(0.25, f64::NAN).is_err());
        let mut obs = Observation::default();
        // Me at (2.1, 1.25) heading into the right wall at 0.3 rad, another robot far away: the
        // wall cuts ORCA's velocity towards it to (0.4 − 0.225) / 2 m/s and keeps the rest, a
        // direction 0.70 rad up, nearer the heading after a left turn (0.8) than straight (0.3).
        obs.poses.poses = vec![pose(0.5, 0.5, 0.0), pose(2.1, 1.25, 0.3)];
        obs.odom.pose.pose = pose(0.0, 0.0, 0.0);
        let model = arena_core::ScanModel::default();
        obs.scan.ranges = model
            .expected_scan(
                Pose2::new(2.1, 1.25, 0.3),
                &[Pose2::new(0.5, 0.5, 0.0)],
                360,
            )
            .iter()
            .map(|&r| r as f32)
            .collect();
        let d = p.decide(&obs).unwrap();
        assert_eq!(
            d.action,
            Action {
                linear_mps: 0.25,
                angular_radps: 0.5
            }
        );
        let t = d.telemetry.unwrap();
        assert_eq!((t.action, t.self_index), (Some(2), Some(1)));
        assert_eq!(p.hyperparameters()["orca"]["turn_radps"], 0.5);
    }

    #[test]
    fn straight_goes_straight() {
        let mut p = Straight { linear_mps: 0.2 };
        assert_eq!(
            p.decide(&Observation::default()).unwrap().action,
            Action {
                linear_mps: 0.2,
                angular_radps: 0.0
            }
        );
    }
}
