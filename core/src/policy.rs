//! The Boltzmann (softmax) policy over the paper's three actions, and its k_t schedule.
//!
//! `π(a|s) = exp(k_t·Q(s,a)) / Σ_a′ exp(k_t·Q(s,a′))` with `k_t = 1 + ⌊t / period⌋`: the
//! effective temperature `1/k_t` falls every `period` decisions (10 000 in the paper).

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Angular speeds of the three actions, in action-index order.
pub const ACTIONS_RADPS: [f64; 3] = [-0.15, 0.0, 0.15];

/// Number of actions.
pub const N_ACTIONS: usize = ACTIONS_RADPS.len();

/// Linear speed commanded with every action (the paper's 0.25 m/s).
pub const LINEAR_MPS: f64 = 0.25;

/// The paper's k_t period: k_t grows by one every 10 000 decisions.
pub const DEFAULT_KT_PERIOD_STEPS: u64 = 10_000;

/// The paper's turn rate: the magnitude of the two turning actions, in rad/s.
pub const TURN_RADPS: f64 = 0.15;

/// Angular speed of action `index` of the paper's set, `None` if there is no such action.
pub fn action_angular_radps(index: usize) -> Option<f64> {
    ACTIONS_RADPS.get(index).copied()
}

/// Angular speed of action `index` when the turning actions are `±turn_radps` (the set
/// `[−turn, 0, +turn]`; `turn_radps = TURN_RADPS` is the paper's), `None` if there is no such
/// action.
///
/// At the paper's 0.25 m/s and 0.15 rad/s the turning radius is 1.67 m, more than half the
/// 2.5 m arena, so no policy can stay clear of the walls; a larger turn rate is the knob that
/// tests whether that, and not learning, limits the reward.
pub fn action_angular_radps_with(index: usize, turn_radps: f64) -> Option<f64> {
    ACTIONS_RADPS
        .get(index)
        .map(|&paper| paper / TURN_RADPS * turn_radps)
}

/// `k_t = 1 + ⌊step / period⌋`, `step` counting decisions from 0. A `period` of 0 disables the
/// schedule: k_t is then constantly 1.
pub fn k_t(step: u64, period: u64) -> f64 {
    step.checked_div(period).map_or(1.0, |n| 1.0 + n as f64)
}

/// Softmax of `k_t · q`, computed stably (the maximum is subtracted before exponentiating).
///
/// Degenerate inputs never yield NaN: a NaN Q-value gets probability 0; if some `k_t · q` are
/// `+∞` they share the mass equally; if none is finite or `+∞` (all NaN or `−∞`) the result is
/// uniform. An empty `q` gives an empty vector.
pub fn boltzmann_probabilities(q: &[f32], k_t: f64) -> Vec<f64> {
    let logits: Vec<f64> = q
        .iter()
        .map(|&v| {
            let x = k_t * f64::from(v);
            if x.is_nan() {
                f64::NEG_INFINITY
            } else {
                x
            }
        })
        .collect();
    let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return vec![1.0 / q.len() as f64; q.len()];
    }
    let weights: Vec<f64> = if max == f64::INFINITY {
        logits
            .iter()
            .map(|&x| if x == f64::INFINITY { 1.0 } else { 0.0 })
            .collect()
    } else {
        logits.iter().map(|&x| (x - max).exp()).collect()
    };
    // The maximum contributes exp(0) = 1, so the sum is ≥ 1.
    let sum: f64 = weights.iter().sum();
    weights.into_iter().map(|w| w / sum).collect()
}

/// Draws an index from `probs` with one uniform draw and a cumulative search; deterministic for a
/// seeded `rng`. `probs` need not be normalised; negative or NaN entries count as 0.
///
/// # Panics
/// If `probs` is empty.
pub fn sample_action(probs: &[f64], rng: &mut impl Rng) -> usize {
    sample_action_with_draw(probs, rng).0
}

/// [`sample_action`], also returning the draw `u` it compared with the cumulative sums (uniform
/// in `[0, Σ probs)`): the action is the first whose cumulative sum exceeds `u`.
///
/// # Panics
/// If `probs` is empty.
pub fn sample_action_with_draw(probs: &[f64], rng: &mut impl Rng) -> (usize, f64) {
    assert!(!probs.is_empty(), "sample_action needs at least one action");
    let weight = |p: f64| if p > 0.0 { p } else { 0.0 };
    let total: f64 = probs.iter().copied().map(weight).sum();
    let u = rng.random::<f64>() * total;
    let mut cumulative = 0.0;
    let mut last_positive = 0;
    for (i, &p) in probs.iter().enumerate() {
        let p = weight(p);
        if p > 0.0 {
            cumulative += p;
            last_positive = i;
            if u < cumulative {
                return (i, u);
            }
        }
    }
    // Rounding left u ≥ the sum (or every weight was 0): the last action with any mass.
    (last_positive, u)
}

/// One decision of a [`BoltzmannPolicy`].
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// The action index drawn.
    pub action: usize,
    /// π(·|s) it was drawn from.
    pub probabilities: Vec<f64>,
    /// The uniform draw that picked the action (see [`sample_action_with_draw`]).
    pub draw: f64,
    /// The k_t used.
    pub k_t: f64,
}

/// The paper's exploration policy: Boltzmann over Q with the k_t schedule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct BoltzmannPolicy {
    /// k_t grows by one every `period_steps` decisions (0: k_t = 1 forever).
    pub period_steps: u64,
}

impl Default for BoltzmannPolicy {
    fn default() -> Self {
        Self {
            period_steps: DEFAULT_KT_PERIOD_STEPS,
        }
    }
}

impl BoltzmannPolicy {
    /// k_t at decision `step`.
    pub fn k_t(&self, step: u64) -> f64 {
        k_t(step, self.period_steps)
    }

    /// Draws the action for Q-values `q` at decision `step`.
    ///
    /// # Panics
    /// If `q` is empty.
    pub fn choose(&self, q: &[f32], step: u64, rng: &mut impl Rng) -> Choice {
        let k_t = self.k_t(step);
        let probabilities = boltzmann_probabilities(q, k_t);
        let (action, draw) = sample_action_with_draw(&probabilities, rng);
        Choice {
            action,
            probabilities,
            draw,
            k_t,
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn close(a: &[f64], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-12, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn schedule() {
        assert_eq!(k_t(0, 10_000), 1.0);
        assert_eq!(k_t(9_999, 10_000), 1.0);
        assert_eq!(k_t(10_000, 10_000), 2.0);
        assert_eq!(k_t(25_000, 10_000), 3.0);
        assert_eq!(k_t(99_999, 10_000), 10.0);
        assert_eq!(k_t(123_456, 0), 1.0);
        assert_eq!(BoltzmannPolicy::default().k_t(20_000), 3.0);
    }

    #[test]
    fn hand_computed_probabilities() {
        // k = 1: e^0, e^1, e^2 over 1 + e + e².
        let e = std::f64::consts::E;
        let z = 1.0 + e + e * e;
        close(
            &boltzmann_probabilities(&[0.0, 1.0, 2.0], 1.0),
            &[1.0 / z, e / z, e * e / z],
        );
        // k = 3: e^0, e^3, e^6.
        let z3 = 1.0 + e.powi(3) + e.powi(6);
        close(
            &boltzmann_probabilities(&[0.0, 1.0, 2.0], 3.0),
            &[1.0 / z3, e.powi(3) / z3, e.powi(6) / z3],
        );
        // Approximate values for readers: [0.0900, 0.2447, 0.6652] and [0.0024, 0.0473, 0.9503].
        let p = boltzmann_probabilities(&[0.0, 1.0, 2.0], 1.0);
        assert!((p[2] - 0.6652).abs() < 1e-4);
        close(&boltzmann_probabilities(&[5.0, 5.0], 7.0), &[0.5, 0.5]);
    }

    #[test]
    fn stable_and_degenerate() {
        // Huge Q-values would overflow a naive exp.
        let p = boltzmann_probabilities(&[1000.0, 999.0, -1000.0], 10.0);
        assert!(p.iter().all(|x| x.is_finite()));
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(p[0] > 0.99);
        close(&boltzmann_probabilities(&[f32::NAN, 0.0], 1.0), &[0.0, 1.0]);
        close(
            &boltzmann_probabilities(&[f32::INFINITY, 0.0, f32::INFINITY], 1.0),
            &[0.5, 0.0, 0.5],
        );
        close(
            &boltzmann_probabilities(&[f32::NAN, f32::NEG_INFINITY], 1.0),
            &[0.5, 0.5],
        );
        assert!(boltzmann_probabilities(&[], 1.0).is_empty());
    }

    #[test]
    fn sampling_frequencies_match() {
        let probs = boltzmann_probabilities(&[0.0, 1.0, 2.0], 1.0);
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let n = 200_000;
        let mut counts = [0usize; 3];
        for _ in 0..n {
            counts[sample_action(&probs, &mut rng)] += 1;
        }
        for (c, p) in counts.iter().zip(&probs) {
            let f = *c as f64 / n as f64;
            // 5 standard deviations of a binomial proportion.
            let tol = 5.0 * (p * (1.0 - p) / n as f64).sqrt();
            assert!((f - p).abs() < tol, "{f} vs {p}");
        }
    }

    #[test]
    fn sampling_is_deterministic_and_respects_zeros() {
        let probs = [0.2, 0.0, 0.8];
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..1000)
                .map(|_| sample_action(&probs, &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
        assert!(draw(3).iter().all(|&a| a != 1));
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert_eq!(sample_action(&[0.0, 0.0, 1.0, 0.0], &mut rng), 2);
        // The draw picked the first action whose cumulative sum exceeds it.
        let probs = [0.2, 0.5, 0.3];
        for _ in 0..100 {
            let (a, u) = sample_action_with_draw(&probs, &mut rng);
            let below: f64 = probs[..a].iter().sum();
            assert!(below <= u && u < below + probs[a], "{a} {u}");
        }
        assert_eq!(sample_action(&[0.0, 0.0], &mut rng), 0);
    }

    #[test]
    fn choose_and_actions() {
        let policy = BoltzmannPolicy::default();
        let mut a = ChaCha8Rng::seed_from_u64(9);
        let mut b = ChaCha8Rng::seed_from_u64(9);
        let c1 = policy.choose(&[0.1, 0.5, -0.2], 10_000, &mut a);
        let c2 = policy.choose(&[0.1, 0.5, -0.2], 10_000, &mut b);
        assert_eq!(c1, c2);
        assert_eq!(c1.k_t, 2.0);
        assert_eq!(action_angular_radps(0), Some(-0.15));
        assert_eq!(action_angular_radps(2), Some(0.15));
        assert_eq!(action_angular_radps(3), None);
        for i in 0..N_ACTIONS {
            assert_eq!(
                action_angular_radps_with(i, TURN_RADPS),
                action_angular_radps(i)
            );
        }
        assert_eq!(action_angular_radps_with(0, 0.5), Some(-0.5));
        assert_eq!(action_angular_radps_with(1, 0.5), Some(0.0));
        assert_eq!(action_angular_radps_with(2, 0.5), Some(0.5));
        assert_eq!(action_angular_radps_with(3, 0.5), None);
        assert_eq!(N_ACTIONS, 3);
    }
}
