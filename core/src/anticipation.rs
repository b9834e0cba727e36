//! The anticipation term Cr, from predicted positions of myself and the other robot.
//!
//! The LSTM predicts `(x1, y1, x2, y2)` (me, the other) one tick ahead; Cr rewards the predicted
//! separation: −0.2 if `d < 0.225`, 0 if `d < 0.45`, +0.2 otherwise, and enters the Bellman target
//! as `R_t + k·Cr + γ·max Q(s′)`. The squared-Euclidean metric compares d² (m²) against the same
//! numbers, as the paper does: it is therefore the most lenient metric (d² < 0.225 ⇔ d < 0.474 m).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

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

/// Metric, thresholds, values and weight of Cr (the paper's by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AnticipationConfig {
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

    /// `k · Cr`, the shaping term added to R in the Bellman target.
    pub fn weighted(&self, cr: f64) -> f64 {
        self.k * cr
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
}
