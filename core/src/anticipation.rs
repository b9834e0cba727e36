//! The anticipation term Cr, from predicted positions of myself and the other robot.
//!
//! The LSTM predicts `(x1, y1, x2, y2)` (me, the other) one tick ahead; Cr rewards the predicted
//! separation: −0.2 if `d < 0.225`, 0 if `d < 0.45`, +0.2 otherwise, and enters the Bellman target
//! as `R_t + k·Cr + γ·max Q(s′)`. The squared-Euclidean metric compares d² (m²) against the same
//! numbers, as the paper does: it is therefore the most lenient metric (d² < 0.225 ⇔ d < 0.474 m).
//!
//! # Variants: where Cr comes from and which transition it is credited to
//! Two orthogonal settings of [`AnticipationConfig`], each the paper's (as implemented) by
//! default. At observation t, with s_t the state, R_t the reward of a_{t−1} from this scan:
//!
//! | `source` / `credit` | `previous_action` (default) | `chosen_action` |
//! |---|---|---|
//! | `lstm` (default) | 1. predict positions at t+1 from the window ending at t → Cr_t; store (s_{t−1}, a_{t−1}, R_t, Cr_t, s_t) | 3. after a_t is chosen, predict t+1 from the window conditioned on a_t ([`crate::condition_on_action`]) → Cr_t^a, pending; at t+1 store (s_t, a_t, R_{t+1}, Cr_t^a, s_{t+1}) (Cr 0 if there was no full window at t) |
//! | `hindsight` | 2. the transition formed at t is held back and stored at t+1 with Cr from the positions observed at t+1 (what 1 predicted at t); one transition is always pending and dropped at the end of a run | 4. store (s_{t−1}, a_{t−1}, R_t, Cr, s_t) with Cr from the positions observed at t |
//!
//! Hindsight positions are those of the tick's [`crate::HistoryRow`] (self, nearest other,
//! f32) and need no model. A tick gap does not drop what is pending (2, 3): the learner keeps
//! its previous (state, action) across a gap today, so the pending transition or Cr simply goes
//! to the next transition formed, with the positions of the next observation. [`CrLedger`] holds
//! this logic once for both agents.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dataset::HistoryRow;

/// How the predicted separation is measured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// `√(Δx² + Δy²)`, metres.
    #[default]
    Euclidean,
    /// `|Δx| + |Δy|`, metres.
    Manhattan,
    /// `Δx² + Δy²`, square metres (compared against the thresholds' numbers as they are).
    SquaredEuclidean,
}

impl Metric {
    /// Every metric.
    pub const ALL: [Metric; 3] = [
        Metric::Euclidean,
        Metric::Manhattan,
        Metric::SquaredEuclidean,
    ];

    /// The configuration spelling: `"euclidean"`, `"manhattan"` or `"squared_euclidean"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Metric::Euclidean => "euclidean",
            Metric::Manhattan => "manhattan",
            Metric::SquaredEuclidean => "squared_euclidean",
        }
    }

    /// The separation of `p1` and `p2` (m, or m² for [`Metric::SquaredEuclidean`]).
    pub fn distance(self, p1: [f64; 2], p2: [f64; 2]) -> f64 {
        let (dx, dy) = (p1[0] - p2[0], p1[1] - p2[1]);
        match self {
            Metric::Euclidean => dx.hypot(dy),
            Metric::Manhattan => dx.abs() + dy.abs(),
            Metric::SquaredEuclidean => dx * dx + dy * dy,
        }
    }
}

impl fmt::Display for Metric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no [`Metric`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("unknown metric {0:?} (expected \"euclidean\", \"manhattan\" or \"squared_euclidean\")")]
pub struct ParseMetricError(pub String);

impl FromStr for Metric {
    type Err = ParseMetricError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Metric::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| ParseMetricError(s.to_owned()))
    }
}

/// Where Cr's positions come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrSource {
    /// The LSTM's prediction of the next tick's positions (the paper).
    #[default]
    Lstm,
    /// A control: the positions actually observed at the tick the LSTM would predict (self
    /// pose and nearest other of that tick's history row); needs no model.
    Hindsight,
    /// A control without prediction: the positions of the present tick (this tick's history
    /// row), credited like the LSTM's Cr to a_{t−1}'s transition — distance shaping alone. The
    /// same Cr stream as `hindsight` + `chosen_action` (tested), named for what it is.
    Present,
    /// A naive predictor: each position extrapolated one tick at constant velocity from the
    /// last two rows (`2·p_t − p_{t−1}`, self and the nearest other of each row), credited like
    /// the LSTM's Cr; no Cr on a tick without a previous consecutive row.
    ConstantVelocity,
}

impl CrSource {
    /// Every source.
    pub const ALL: [CrSource; 4] = [
        CrSource::Lstm,
        CrSource::Hindsight,
        CrSource::Present,
        CrSource::ConstantVelocity,
    ];

    /// The configuration spelling: `"lstm"`, `"hindsight"`, `"present"` or
    /// `"constant_velocity"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            CrSource::Lstm => "lstm",
            CrSource::Hindsight => "hindsight",
            CrSource::Present => "present",
            CrSource::ConstantVelocity => "constant_velocity",
        }
    }

    /// Whether the source needs a trained LSTM (only `lstm`).
    pub const fn needs_model(self) -> bool {
        matches!(self, CrSource::Lstm)
    }

    /// The `--anticipation` values of both agents: `none`, then every source's spelling.
    pub const CLI_CHOICES: [&'static str; 5] =
        ["none", "lstm", "hindsight", "present", "constant_velocity"];
}

/// Which transition a Cr is credited to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrCredit {
    /// The paper as implemented: the Cr of a prediction made at t, before a_t is chosen, goes
    /// to a_{t−1}'s transition (s_{t−1}, a_{t−1}, R_t, Cr, s_t).
    #[default]
    PreviousAction,
    /// Action-aware: the Cr is about the action about to be applied and goes to that action's
    /// transition.
    ChosenAction,
}

impl CrCredit {
    /// Every credit rule.
    pub const ALL: [CrCredit; 2] = [CrCredit::PreviousAction, CrCredit::ChosenAction];

    /// The configuration spelling: `"previous_action"` or `"chosen_action"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            CrCredit::PreviousAction => "previous_action",
            CrCredit::ChosenAction => "chosen_action",
        }
    }
}

impl fmt::Display for CrSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Display for CrCredit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no [`CrSource`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error(
    "unknown Cr source {0:?} (expected \"lstm\", \"hindsight\", \"present\" or \"constant_velocity\")"
)]
pub struct ParseCrSourceError(pub String);

/// A string that names no [`CrCredit`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("unknown Cr credit {0:?} (expected \"previous_action\" or \"chosen_action\")")]
pub struct ParseCrCreditError(pub String);

impl FromStr for CrSource {
    type Err = ParseCrSourceError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        CrSource::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| ParseCrSourceError(s.to_owned()))
    }
}

impl FromStr for CrCredit {
    type Err = ParseCrCreditError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        CrCredit::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| ParseCrCreditError(s.to_owned()))
    }
}

/// An [`AnticipationConfig`] that cannot be used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AnticipationConfigError {
    /// A threshold, a Cr value or k is NaN or infinite.
    #[error("{name} must be finite, got {value}")]
    NotFinite {
        /// The field (its CLI spelling without dashes: `danger_threshold`, …).
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// A model-free source whose Cr has no action to be conditioned on, with `chosen_action`.
    #[error("--anticipation {cr_source} takes only --cr-credit previous_action")]
    CreditNotApplicable {
        /// The source.
        cr_source: CrSource,
    },
    /// `danger_threshold > caution_threshold`.
    #[error("danger_threshold ({danger}) must not exceed caution_threshold ({caution})")]
    ThresholdOrder {
        /// `danger_threshold`.
        danger: f64,
        /// `caution_threshold`.
        caution: f64,
    },
}

/// Metric, thresholds, values and weight of Cr, its source and its credit (the paper's by
/// default). Every field has a default, so older JSON without `source`/`credit` still reads.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AnticipationConfig {
    /// Where the positions come from (the LSTM by default).
    pub source: CrSource,
    /// Which transition the Cr goes to (a_{t−1}'s by default).
    pub credit: CrCredit,
    /// How the predicted separation is measured.
    pub metric: Metric,
    /// Below this predicted separation: `danger_cr` (same number for every metric).
    pub danger_threshold: f64,
    /// Below this (and not below `danger_threshold`): `caution_cr`.
    pub caution_threshold: f64,
    /// Cr when the robots are predicted to collide.
    pub danger_cr: f64,
    /// Cr when they are predicted close.
    pub caution_cr: f64,
    /// Cr when they are predicted apart.
    pub clear_cr: f64,
    /// Weight k of Cr in the Bellman target.
    pub k: f64,
}

impl Default for AnticipationConfig {
    fn default() -> Self {
        Self {
            source: CrSource::Lstm,
            credit: CrCredit::PreviousAction,
            metric: Metric::Euclidean,
            danger_threshold: 0.225,
            caution_threshold: 0.45,
            danger_cr: -0.2,
            caution_cr: 0.0,
            clear_cr: 0.2,
            k: 1.0,
        }
    }
}

impl AnticipationConfig {
    /// Checks that the thresholds, values and k are finite and `danger ≤ caution`.
    pub fn validate(&self) -> Result<(), AnticipationConfigError> {
        for (name, value) in [
            ("danger_threshold", self.danger_threshold),
            ("caution_threshold", self.caution_threshold),
            ("danger_cr", self.danger_cr),
            ("caution_cr", self.caution_cr),
            ("clear_cr", self.clear_cr),
            ("k", self.k),
        ] {
            if !value.is_finite() {
                return Err(AnticipationConfigError::NotFinite { name, value });
            }
        }
        if matches!(self.source, CrSource::Present | CrSource::ConstantVelocity)
            && self.credit == CrCredit::ChosenAction
        {
            return Err(AnticipationConfigError::CreditNotApplicable {
                cr_source: self.source,
            });
        }
        if self.danger_threshold > self.caution_threshold {
            return Err(AnticipationConfigError::ThresholdOrder {
                danger: self.danger_threshold,
                caution: self.caution_threshold,
            });
        }
        Ok(())
    }

    /// Cr for the predicted positions `p1` (me) and `p2` (the other); strict comparisons, a NaN
    /// separation reads as apart.
    pub fn cr(&self, p1: [f64; 2], p2: [f64; 2]) -> f64 {
        let d = self.metric.distance(p1, p2);
        if d < self.danger_threshold {
            self.danger_cr
        } else if d < self.caution_threshold {
            self.caution_cr
        } else {
            self.clear_cr
        }
    }

    /// Cr for an LSTM output `(x1, y1, x2, y2)`.
    pub fn cr_from_prediction(&self, prediction: [f32; 4]) -> f64 {
        let p = prediction.map(f64::from);
        self.cr([p[0], p[1]], [p[2], p[3]])
    }

    /// This tick's Cr before the action from a source that needs no model: `hindsight` and
    /// `present` from `row` (this tick's positions), `constant_velocity` from `row` and
    /// `previous` (the row of the tick before, `None` after a gap or at an episode's start:
    /// then no Cr). `None` for `lstm`.
    pub fn cr_model_free(&self, row: &HistoryRow, previous: Option<&HistoryRow>) -> Option<f64> {
        match self.source {
            CrSource::Lstm => None,
            CrSource::Hindsight | CrSource::Present => Some(self.cr_from_prediction(row.target())),
            CrSource::ConstantVelocity => {
                let previous = previous.filter(|p| p.tick.checked_add(1) == Some(row.tick))?;
                Some(self.cr_from_prediction(constant_velocity(previous.target(), row.target())))
            }
        }
    }

    /// `k · Cr`, the shaping term added to R in the Bellman target.
    pub fn weighted(&self, cr: f64) -> f64 {
        self.k * cr
    }
}

/// Positions one tick ahead at constant velocity: `2·now − before`, per coordinate (in f32, as
/// the rows and the LSTM's outputs are).
pub fn constant_velocity(before: [f32; 4], now: [f32; 4]) -> [f32; 4] {
    std::array::from_fn(|i| 2.0 * now[i] - before[i])
}

/// Routes each tick's Cr to its transition under a [`CrSource`] × [`CrCredit`] combination
/// (the table of the module docs), for both agents: a transition `T` (without its Cr) formed at
/// tick t goes in, a transition with the Cr it is credited with comes out, now or a tick later.
///
/// Per tick a learner calls, in this order: [`CrLedger::settle`] once (with the Cr computed
/// before the action, if any, and the transition (s_{t−1}, a_{t−1}, R_t, ·, s_t) if there was a
/// previous action), stores what it returns and trains if it stored; then, after choosing a_t,
/// [`CrLedger::after_action`] once (with the action-conditioned Cr for `lstm` +
/// `chosen_action`, else `None`).
#[derive(Clone, Debug)]
pub struct CrLedger<T> {
    source: CrSource,
    credit: CrCredit,
    /// `hindsight` + `previous_action`: the transition formed last tick, awaiting its Cr.
    held: Option<T>,
    /// `lstm` + `chosen_action`: the Cr predicted for the action chosen last tick.
    pending_cr: Option<f64>,
}

impl<T> CrLedger<T> {
    /// An empty ledger for `source` × `credit`.
    pub fn new(source: CrSource, credit: CrCredit) -> Self {
        Self {
            source,
            credit,
            held: None,
            pending_cr: None,
        }
    }

    /// The source.
    pub fn source(&self) -> CrSource {
        self.source
    }

    /// The credit rule.
    pub fn credit(&self) -> CrCredit {
        self.credit
    }

    /// Whether this tick's Cr is computed before the action (all but `lstm` + `chosen_action`):
    /// from the LSTM (`lstm` + `previous_action`) or from this tick's observed positions
    /// (`hindsight`).
    pub fn cr_before_action(&self) -> bool {
        !self.cr_after_action()
    }

    /// Whether this tick's Cr is predicted after the action, conditioned on it (`lstm` +
    /// `chosen_action`).
    pub fn cr_after_action(&self) -> bool {
        self.source == CrSource::Lstm && self.credit == CrCredit::ChosenAction
    }

    /// Whether a transition is held back awaiting next tick's Cr (`hindsight` +
    /// `previous_action`, after the first transition).
    pub fn holds(&self) -> bool {
        self.held.is_some()
    }

    /// At tick t, before the action: `cr_now` is the Cr computed now before the action (`None`
    /// if none was: no model or no full window, or `lstm` + `chosen_action`), `formed` the
    /// transition formed now. Returns the transition to store now with its Cr (0 where none
    /// was computed), if any.
    pub fn settle(&mut self, cr_now: Option<f64>, formed: Option<T>) -> Option<(T, f64)> {
        match (self.source, self.credit) {
            (CrSource::Hindsight, CrCredit::PreviousAction) => {
                let out = self.held.take().map(|t| (t, cr_now.unwrap_or(0.0)));
                if formed.is_some() {
                    self.held = formed;
                }
                out
            }
            (CrSource::Lstm, CrCredit::ChosenAction) => {
                let cr = self.pending_cr.take().unwrap_or(0.0);
                formed.map(|t| (t, cr))
            }
            _ => formed.map(|t| (t, cr_now.unwrap_or(0.0))),
        }
    }

    /// At an episode boundary (docs/design.md §4.9): drops what is held or pending, as at the
    /// end of a run — its Cr would come from the next episode's respawned positions.
    pub fn end_episode(&mut self) {
        self.held = None;
        self.pending_cr = None;
    }

    /// At tick t, after choosing a_t: the Cr predicted for a_t (`lstm` + `chosen_action`; `None`
    /// without a full window, then that transition gets 0). Ignored for the other combinations.
    pub fn after_action(&mut self, cr: Option<f64>) {
        if self.cr_after_action() {
            self.pending_cr = cr;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cr(metric: Metric, p2: [f64; 2]) -> f64 {
        let c = AnticipationConfig {
            metric,
            ..AnticipationConfig::default()
        };
        c.cr([1.0, 1.0], [1.0 + p2[0], 1.0 + p2[1]])
    }

    #[test]
    fn euclidean_thresholds() {
        let m = Metric::Euclidean;
        assert_eq!(cr(m, [0.0, 0.0]), -0.2);
        assert_eq!(cr(m, [0.2249, 0.0]), -0.2);
        assert_eq!(cr(m, [0.2251, 0.0]), 0.0);
        assert_eq!(cr(m, [0.0, 0.4499]), 0.0);
        assert_eq!(cr(m, [0.0, 0.4501]), 0.2);
        // Diagonal: 0.3·√2 = 0.424 < 0.45, whereas Manhattan says 0.6.
        assert_eq!(cr(m, [0.3, 0.3]), 0.0);
        let exact = AnticipationConfig::default();
        assert_eq!(exact.cr([0.0, 0.0], [0.225, 0.0]), 0.0);
        assert_eq!(exact.cr([0.0, 0.0], [0.0, 0.45]), 0.2);
    }

    #[test]
    fn manhattan_thresholds() {
        let m = Metric::Manhattan;
        assert_eq!(cr(m, [0.1, 0.12]), -0.2); // 0.22
        assert_eq!(cr(m, [0.1, 0.13]), 0.0); // 0.23
        assert_eq!(cr(m, [0.2, -0.24]), 0.0); // 0.44
        assert_eq!(cr(m, [-0.2, 0.26]), 0.2); // 0.46
        assert_eq!(cr(m, [0.3, 0.3]), 0.2);
        let c = AnticipationConfig {
            metric: m,
            ..AnticipationConfig::default()
        };
        assert_eq!(c.cr([0.0, 0.0], [0.225, 0.0]), 0.0); // exactly 0.225
        assert_eq!(c.cr([0.0, 0.0], [0.0, -0.45]), 0.2); // exactly 0.45
        assert_eq!(c.cr([0.0, 0.0], [0.125, 0.0625]), -0.2); // 0.1875, exact in binary
        assert_eq!(c.cr([0.0, 0.0], [0.25, 0.125]), 0.0); // 0.375, exact in binary
    }

    #[test]
    fn squared_thresholds_in_square_metres() {
        let m = Metric::SquaredEuclidean;
        // d² < 0.225 ⇔ d < 0.4743; d² < 0.45 ⇔ d < 0.6708.
        assert_eq!(cr(m, [0.3, 0.0]), -0.2);
        assert_eq!(cr(m, [0.474, 0.0]), -0.2);
        assert_eq!(cr(m, [0.475, 0.0]), 0.0);
        assert_eq!(cr(m, [0.0, 0.670]), 0.0);
        assert_eq!(cr(m, [0.0, 0.671]), 0.2);
        assert_eq!(cr(m, [0.5, 0.5]), 0.2); // 0.5 m²
        let c = AnticipationConfig {
            metric: m,
            ..AnticipationConfig::default()
        };
        assert_eq!(c.cr([0.0, 0.0], [0.0, 0.5]), 0.0); // exactly 0.25 m²
    }

    #[test]
    fn prediction_and_weight() {
        let c = AnticipationConfig {
            k: 0.5,
            ..AnticipationConfig::default()
        };
        assert_eq!(c.cr_from_prediction([1.0, 1.0, 1.1, 1.0]), -0.2);
        assert_eq!(c.cr_from_prediction([1.0, 1.0, 2.0, 2.0]), 0.2);
        assert_eq!(c.weighted(-0.2), -0.1);
        assert_eq!(c.cr([f64::NAN, 0.0], [0.0, 0.0]), 0.2);
    }

    #[test]
    fn metric_strings() {
        for m in Metric::ALL {
            assert_eq!(m.as_str().parse::<Metric>(), Ok(m));
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{m}\""));
            assert_eq!(
                serde_json::from_str::<Metric>(&format!("\"{m}\"")).unwrap(),
                m
            );
        }
        assert_eq!(
            "Euclidean".parse::<Metric>(),
            Err(ParseMetricError("Euclidean".into()))
        );
    }

    #[test]
    fn source_and_credit_strings_and_serde() {
        for s in CrSource::ALL {
            assert_eq!(s.as_str().parse::<CrSource>(), Ok(s));
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
        for c in CrCredit::ALL {
            assert_eq!(c.as_str().parse::<CrCredit>(), Ok(c));
            assert_eq!(serde_json::to_string(&c).unwrap(), format!("\"{c}\""));
        }
        assert_eq!(
            "Lstm".parse::<CrSource>(),
            Err(ParseCrSourceError("Lstm".into()))
        );
        assert!("previous"
            .parse::<CrCredit>()
            .unwrap_err()
            .to_string()
            .contains("previous_action"));
        // Old JSON (no source, no credit) reads with the defaults; new JSON round-trips.
        let old: AnticipationConfig =
            serde_json::from_str(r#"{"metric":"manhattan","k":0.5}"#).unwrap();
        assert_eq!(old.source, CrSource::Lstm);
        assert_eq!(old.credit, CrCredit::PreviousAction);
        assert_eq!((old.metric, old.k), (Metric::Manhattan, 0.5));
        let new = AnticipationConfig {
            source: CrSource::Hindsight,
            credit: CrCredit::ChosenAction,
            ..AnticipationConfig::default()
        };
        let text = serde_json::to_string(&new).unwrap();
        assert!(
            text.contains(r#""source":"hindsight""#)
                && text.contains(r#""credit":"chosen_action""#)
        );
        assert_eq!(
            serde_json::from_str::<AnticipationConfig>(&text).unwrap(),
            new
        );
        assert!(serde_json::from_str::<AnticipationConfig>(r#"{"source":"oracle"}"#).is_err());
    }

    #[test]
    fn validation() {
        assert_eq!(AnticipationConfig::default().validate(), Ok(()));
        let equal = AnticipationConfig {
            danger_threshold: 0.3,
            caution_threshold: 0.3,
            ..AnticipationConfig::default()
        };
        assert_eq!(equal.validate(), Ok(()));
        let swapped = AnticipationConfig {
            danger_threshold: 0.5,
            ..AnticipationConfig::default()
        };
        assert!(matches!(
            swapped.validate(),
            Err(AnticipationConfigError::ThresholdOrder { .. })
        ));
        let nan = AnticipationConfig {
            clear_cr: f64::NAN,
            ..AnticipationConfig::default()
        };
        assert!(nan.validate().unwrap_err().to_string().contains("clear_cr"));
        let inf = AnticipationConfig {
            k: f64::INFINITY,
            ..AnticipationConfig::default()
        };
        assert!(inf.validate().is_err());
    }

    /// Drives a ledger over ticks 0..5 as a learner does: at tick t the transition formed is
    /// `t − 1` (a_{t−1}'s, none at t = 0), the Cr before the action is `before[t]`, after it
    /// `after[t]`; returns (tick, transition, Cr) of every transition stored.
    fn drive(
        source: CrSource,
        credit: CrCredit,
        before: [Option<f64>; 5],
        after: [Option<f64>; 5],
    ) -> Vec<(u64, u64, f64)> {
        let mut ledger = CrLedger::new(source, credit);
        let mut out = Vec::new();
        for t in 0..5u64 {
            let formed = t.checked_sub(1);
            let cr_now = if ledger.cr_before_action() {
                before[t as usize]
            } else {
                None
            };
            if let Some((transition, cr)) = ledger.settle(cr_now, formed) {
                out.push((t, transition, cr));
            }
            ledger.after_action(after[t as usize]);
        }
        out
    }

    #[test]
    fn ledger_credits_each_combination() {
        let before = [Some(0.1), Some(0.2), Some(0.3), Some(0.4), Some(0.5)];
        let after = [Some(-1.0), None, Some(-3.0), Some(-4.0), Some(-5.0)];
        // 1. lstm + previous_action: a_{t−1}'s transition at t with the Cr of t (0 without one).
        let mut partial = before;
        partial[2] = None;
        assert_eq!(
            drive(CrSource::Lstm, CrCredit::PreviousAction, partial, after),
            vec![(1, 0, 0.2), (2, 1, 0.0), (3, 2, 0.4), (4, 3, 0.5)]
        );
        // 2. hindsight + previous_action: a_{t−1}'s transition formed at t, stored at t + 1
        // with the Cr of t + 1; the last one (a_3's) stays held.
        assert_eq!(
            drive(CrSource::Hindsight, CrCredit::PreviousAction, before, after),
            vec![(2, 0, 0.3), (3, 1, 0.4), (4, 2, 0.5)]
        );
        // 3. lstm + chosen_action: a_{t−1}'s transition at t with the Cr predicted after
        // choosing a_{t−1} (0 where there was none: tick 1's).
        assert_eq!(
            drive(CrSource::Lstm, CrCredit::ChosenAction, before, after),
            vec![(1, 0, -1.0), (2, 1, 0.0), (3, 2, -3.0), (4, 3, -4.0)]
        );
        // 4. hindsight + chosen_action: a_{t−1}'s transition at t with the Cr of t.
        assert_eq!(
            drive(CrSource::Hindsight, CrCredit::ChosenAction, before, after),
            vec![(1, 0, 0.2), (2, 1, 0.3), (3, 2, 0.4), (4, 3, 0.5)]
        );
        let mut held = CrLedger::new(CrSource::Hindsight, CrCredit::PreviousAction);
        assert!(held.settle(Some(0.2), None::<u8>).is_none() && !held.holds());
        assert!(held.settle(Some(0.2), Some(1)).is_none() && held.holds());
        assert!(held.cr_before_action() && !held.cr_after_action());
    }

    #[test]
    fn present_is_hindsight_credited_to_the_action_that_led_there() {
        // Same inputs through both ledgers: the same transitions with the same Cr.
        let mut present = CrLedger::new(CrSource::Present, CrCredit::PreviousAction);
        let mut hindsight = CrLedger::new(CrSource::Hindsight, CrCredit::ChosenAction);
        for t in 0..20u32 {
            let cr = Some(f64::from(t % 3) * 0.1);
            let formed = (t > 0).then_some(t);
            assert_eq!(
                present.settle(cr, formed),
                hindsight.settle(cr, formed),
                "tick {t}"
            );
            present.after_action(None);
            hindsight.after_action(None);
        }
    }

    #[test]
    fn model_free_sources() {
        let row = |tick, me: [f64; 2], other: [f64; 2]| {
            HistoryRow::new(tick, 0.0, 0.0, arena_sim_pose(me), arena_sim_pose(other))
        };
        let config = |source| AnticipationConfig {
            source,
            ..AnticipationConfig::default()
        };
        // Apart now (0.5 m), closing at 0.2 m per tick on each side: 0.1 m apart next tick.
        let before = row(4, [0.8, 1.0], [1.7, 1.0]);
        let now = row(5, [1.0, 1.0], [1.5, 1.0]);
        assert_eq!(
            config(CrSource::Present).cr_model_free(&now, Some(&before)),
            Some(0.2)
        );
        assert_eq!(
            config(CrSource::Hindsight).cr_model_free(&now, None),
            Some(0.2)
        );
        let cv = config(CrSource::ConstantVelocity);
        assert_eq!(cv.cr_model_free(&now, Some(&before)), Some(-0.2));
        // No previous consecutive row: no Cr.
        assert_eq!(cv.cr_model_free(&now, None), None);
        let gap = row(3, [0.8, 1.0], [1.7, 1.0]);
        assert_eq!(cv.cr_model_free(&now, Some(&gap)), None);
        assert_eq!(
            config(CrSource::Lstm).cr_model_free(&now, Some(&before)),
            None
        );
        let p = constant_velocity([1.0, 2.0, 3.0, 4.0], [1.5, 2.0, 2.5, 4.25]);
        assert_eq!(p, [2.0, 2.0, 2.0, 4.5]);
    }

    #[test]
    fn model_free_sources_take_only_the_previous_action_credit() {
        for source in [CrSource::Present, CrSource::ConstantVelocity] {
            let c = AnticipationConfig {
                source,
                credit: CrCredit::ChosenAction,
                ..AnticipationConfig::default()
            };
            assert!(matches!(
                c.validate(),
                Err(AnticipationConfigError::CreditNotApplicable { .. })
            ));
        }
        for spelling in CrSource::CLI_CHOICES.into_iter().skip(1) {
            assert_eq!(spelling.parse::<CrSource>().unwrap().as_str(), spelling);
        }
    }

    fn arena_sim_pose(p: [f64; 2]) -> crate::Pose2 {
        crate::Pose2 {
            x_m: p[0],
            y_m: p[1],
            heading_rad: 0.0,
        }
    }
}
