//! The one seed derivation of Arena: every seed that is not typed by a user comes from
//! [`derive_seed`], in Rust and (through the native module) in Python.
//!
//! Seeds form a tree. A parent seed and a [`SeedPurpose`] with an index give a child seed:
//!
//! ```text
//! experiment seed s (arena paper --seeds)
//! ├── World, draws d     → run seed of the tests with draws d (`arena paper`: tests 1–3 d = 1,
//! │                        test 4 d = 4; = the world's seed, `sim.seed`)
//! │   ├── Agent, robot k → seed of robot k's agent process (`arena run` passes it as --seed)
//! │   │   ├── DqnWeights, 0 → the DQN's initial weights
//! │   │   └── Policy, 0     → the policy's draws and the replay batches (`dqn`, `random`)
//! │   └── Episode, e     → the world seed of episode e ≥ 1 when no seed is asked for
//! │                        (`run.episode_ticks`, `control/reset` without a seed; episode 0
//! │                        is the run seed itself)
//! └── Lstm, robot k      → seed of robot k's `train-lstm` (--seed)
//!     ├── LstmWeights, 0 → the LSTM's initial weights
//!     └── LstmBatches, 0 → the batch order (and, in Rust, the dropout masks)
//! ```
//!
//! `arena run --seed S` starts at the run seed: S seeds the world itself and the agents get
//! `derive_seed(S, Agent, k)`. An agent started by hand with `--seed A` derives its streams
//! from A the same way, so the world's stream and every agent's are different generators even
//! when a user gives them the same number.
//!
//! # The function
//! SplitMix64 (Steele, Lea & Flood, 2014): `splitmix64(z) = mix(z + φ)` with φ = 2⁶⁴/golden
//! ratio and `mix` its variant-13 finaliser, a bijection of `u64` with full avalanche. Then
//!
//! ```text
//! derive_seed(parent, purpose, index) = splitmix64(splitmix64(parent) ^ (tag(purpose) << 56) ^ index)
//! ```
//!
//! For one parent, `x ↦ splitmix64(key ^ x)` is a bijection, so different `(purpose, index)`
//! pairs with `index < 2⁵⁶` always give different seeds; neighbouring parents, purposes or
//! indices give unrelated seeds (each output bit flips with probability ½).
//!
//! The tags are part of every recorded run's identity: changing one, or this function, changes
//! every run's numbers (as the switch to it from the former ad-hoc formulas did).

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

/// 2⁶⁴ / golden ratio, SplitMix64's increment.
const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// One step of SplitMix64 from state `z`: `mix(z + φ)`. A bijection of `u64`.
pub const fn splitmix64(z: u64) -> u64 {
    let mut z = z.wrapping_add(GOLDEN_GAMMA);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// What a derived seed is for; see the [module](self) for the tree. The `index` of
/// [`derive_seed`] says which one of its kind (a robot, a test; 0 when there is one).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum SeedPurpose {
    /// From an experiment seed, index = test number: the run seed of that test, which seeds
    /// the world (`sim.seed`) and from which its agents' seeds derive.
    World = 1,
    /// From a run seed, index = robot: the `--seed` of that robot's agent process.
    Agent = 2,
    /// From an experiment seed, index = robot: the `--seed` of that robot's `train-lstm`.
    Lstm = 3,
    /// From an agent's seed, index 0: the DQN's initial weights.
    DqnWeights = 4,
    /// From an agent's seed, index 0: the policy's draws and the replay sampling (one
    /// `ChaCha8Rng`, the same in both languages).
    Policy = 5,
    /// From a `train-lstm` seed, index 0: the LSTM's initial weights.
    LstmWeights = 6,
    /// From a `train-lstm` seed, index 0: the order of the training batches (and, in Rust, the
    /// dropout masks, drawn from the same generator).
    LstmBatches = 7,
    /// From a run seed, index = episode (≥ 1): the world seed of that episode when none is
    /// asked for (docs/design.md §4.9; episode 0 is the run seed itself).
    Episode = 8,
}

impl SeedPurpose {
    /// Every purpose.
    pub const ALL: [SeedPurpose; 8] = [
        SeedPurpose::World,
        SeedPurpose::Agent,
        SeedPurpose::Lstm,
        SeedPurpose::DqnWeights,
        SeedPurpose::Policy,
        SeedPurpose::LstmWeights,
        SeedPurpose::LstmBatches,
        SeedPurpose::Episode,
    ];

    /// Its fixed tag, mixed into the derivation (never reuse or renumber one).
    pub const fn tag(self) -> u8 {
        self as u8
    }

    /// Snake-case name (the Python binding's spelling).
    pub const fn as_str(self) -> &'static str {
        match self {
            SeedPurpose::World => "world",
            SeedPurpose::Agent => "agent",
            SeedPurpose::Lstm => "lstm",
            SeedPurpose::DqnWeights => "dqn_weights",
            SeedPurpose::Policy => "policy",
            SeedPurpose::LstmWeights => "lstm_weights",
            SeedPurpose::LstmBatches => "lstm_batches",
            SeedPurpose::Episode => "episode",
        }
    }
}

impl fmt::Display for SeedPurpose {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no [`SeedPurpose`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error(
    "unknown seed purpose {0:?} (expected world, agent, lstm, dqn_weights, policy, \
     lstm_weights, lstm_batches or episode)"
)]
pub struct ParseSeedPurposeError(pub String);

impl FromStr for SeedPurpose {
    type Err = ParseSeedPurposeError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SeedPurpose::ALL
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| ParseSeedPurposeError(s.to_owned()))
    }
}

/// The `--seed` of robot `robot`'s agent in a run seeded `run_seed` (what `arena run` passes
/// each agent process, and what `arena-agent --robots … --run-seed` derives for each robot).
pub const fn agent_seed(run_seed: u64, robot: usize) -> u64 {
    derive_seed(run_seed, SeedPurpose::Agent, robot as u64)
}

/// The seed for `purpose` number `index` under `parent` (a run seed, an agent's seed, …; see
/// the [module](self)). Pure and total; distinct `(purpose, index)` with `index < 2⁵⁶` give
/// distinct seeds for every parent.
pub const fn derive_seed(parent: u64, purpose: SeedPurpose, index: u64) -> u64 {
    splitmix64(splitmix64(parent) ^ ((purpose.tag() as u64) << 56) ^ index)
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;

    #[test]
    fn splitmix64_is_the_published_generator() {
        // The published first outputs of SplitMix64 (state += φ, then mix) from states 0 and
        // 1234567, as printed by the reference C implementation (Vigna's splitmix64.c).
        let outputs = |mut state: u64| {
            [(); 3].map(|()| {
                let out = splitmix64(state);
                state = state.wrapping_add(GOLDEN_GAMMA);
                out
            })
        };
        assert_eq!(
            outputs(0),
            [
                0xe220_a839_7b1d_cdaf,
                0x6e78_9e6a_a1b9_65f4,
                0x06c4_5d18_8009_454f
            ]
        );
        assert_eq!(
            outputs(1_234_567),
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423
            ]
        );
    }

    #[test]
    fn golden_values() {
        // Pinned (and recomputed by an independent Python transcription of the module's
        // formula when they were written): a change here changes every run's numbers.
        let cases = [
            (0, SeedPurpose::Agent, 0, 0xc833_12cb_7bd8_1b65),
            (0, SeedPurpose::Agent, 1, 0x1b25_59ab_c702_cd15),
            (1, SeedPurpose::Agent, 0, 0xf2f6_8ff2_fbdd_6ee6),
            (0, SeedPurpose::World, 1, 0xe8ca_1dac_18aa_ee88),
            (7, SeedPurpose::Lstm, 1, 0x7ea0_76ef_3b08_3005),
            (42, SeedPurpose::DqnWeights, 0, 0xc0c4_b16c_ffe8_f4b1),
            (42, SeedPurpose::Policy, 0, 0xfcd3_d134_45af_c5fd),
            (u64::MAX, SeedPurpose::LstmWeights, 0, 0xe4ba_83c4_36db_292d),
            (u64::MAX, SeedPurpose::LstmBatches, 0, 0x0db3_de97_d188_8b77),
            (5, SeedPurpose::Episode, 1, 0x22e2_7a18_983e_3124),
        ];
        for (parent, purpose, index, expected) in cases {
            assert_eq!(
                derive_seed(parent, purpose, index),
                expected,
                "derive_seed({parent}, {purpose}, {index}) = {:#018x}",
                derive_seed(parent, purpose, index)
            );
        }
    }

    #[test]
    fn distinct_purposes_and_indices_give_distinct_seeds_for_many_parents() {
        for parent in (0..2_000u64).chain([u64::MAX, u64::MAX - 1, 1 << 63, GOLDEN_GAMMA]) {
            let mut seen = HashSet::new();
            for purpose in SeedPurpose::ALL {
                for index in (0..64).chain([1 << 40, (1 << 56) - 1]) {
                    assert!(
                        seen.insert(derive_seed(parent, purpose, index)),
                        "collision under parent {parent} at {purpose} {index}"
                    );
                }
            }
        }
    }

    #[test]
    fn nearby_inputs_give_unrelated_seeds() {
        // Each output bit flips with probability about 1/2 when the parent or the index moves
        // by one: over many pairs the mean Hamming distance is close to 32.
        let mut flipped = 0u64;
        let mut pairs = 0u64;
        for parent in 0..1_000u64 {
            for purpose in SeedPurpose::ALL {
                let here = derive_seed(parent, purpose, 0);
                for other in [
                    derive_seed(parent + 1, purpose, 0),
                    derive_seed(parent, purpose, 1),
                ] {
                    flipped += u64::from((here ^ other).count_ones());
                    pairs += 1;
                }
            }
        }
        let mean = flipped as f64 / pairs as f64;
        assert!((mean - 32.0).abs() < 0.3, "mean flipped bits {mean}");
        // No derived seed is its parent, nor a small offset of it (the former formulas were).
        for parent in 0..1_000u64 {
            for purpose in SeedPurpose::ALL {
                let d = derive_seed(parent, purpose, 0);
                assert!(d.abs_diff(parent) > 1 << 20, "{purpose} of {parent}");
            }
        }
    }

    #[test]
    fn purposes_parse_back_and_keep_their_tags() {
        let tags: Vec<u8> = SeedPurpose::ALL.iter().map(|p| p.tag()).collect();
        assert_eq!(tags, [1, 2, 3, 4, 5, 6, 7, 8], "tags are fixed forever");
        for purpose in SeedPurpose::ALL {
            assert_eq!(purpose.as_str().parse::<SeedPurpose>(), Ok(purpose));
        }
        assert!("World".parse::<SeedPurpose>().is_err());
    }
}
