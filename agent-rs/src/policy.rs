//! Policies: a decision per observation. The DQN of the paper plugs in as one more
//! implementation of [`Policy`].

use std::collections::BTreeMap;

use arena_core::{derive_seed, SeedPurpose};
use arena_protocol::msg::Observation;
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
