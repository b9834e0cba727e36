//! Standardisation statistics of the LSTM predictor's inputs and targets.

use crate::error::{NnError, Result};

/// Features per time step: v, ω, self x, y, θ, other x, y, θ (docs/design.md §6.5).
pub const N_FEATURES: usize = 8;
/// Outputs: self x, y and other x, y at t + 1.
pub const N_OUTPUTS: usize = 4;

/// Per-feature mean and standard deviation of the inputs and of the targets.
///
/// The network sees `(x − input_mean) / input_std` and is trained to output
/// `(y − target_mean) / target_std`; [`crate::LstmPredictor::predict`] undoes the latter. They are
/// stored in the model file as `norm.input_mean`, `norm.input_std` (shape `[8]`),
/// `norm.target_mean`, `norm.target_std` (shape `[4]`). Identity statistics (mean 0, std 1) turn
/// standardisation off.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalization {
    /// Mean of each input feature.
    pub input_mean: [f32; N_FEATURES],
    /// Standard deviation of each input feature.
    pub input_std: [f32; N_FEATURES],
    /// Mean of each target coordinate.
    pub target_mean: [f32; N_OUTPUTS],
    /// Standard deviation of each target coordinate.
    pub target_std: [f32; N_OUTPUTS],
}

impl Default for Normalization {
    fn default() -> Self {
        Self {
            input_mean: [0.0; N_FEATURES],
            input_std: [1.0; N_FEATURES],
            target_mean: [0.0; N_OUTPUTS],
            target_std: [1.0; N_OUTPUTS],
        }
    }
}

/// Standard deviations below this are replaced by 1 (a constant feature is only centred).
pub const MIN_STD: f64 = 1e-6;

impl Normalization {
    /// Fits the statistics to training data: the input statistics over every time step of every
    /// window (overlapping windows count a point once per window that holds it), the target
    /// statistics over the targets; population standard deviation (ddof 0), accumulated in f64;
    /// a standard deviation below [`MIN_STD`] becomes 1.
    pub fn fit<const T: usize>(
        windows: &[[[f32; N_FEATURES]; T]],
        targets: &[[f32; N_OUTPUTS]],
    ) -> Result<Self> {
        if windows.is_empty() || targets.is_empty() {
            return Err(NnError::InvalidArgument(
                "cannot fit statistics to no data".into(),
            ));
        }
        let rows = windows.iter().flat_map(|w| w.iter());
        let (input_mean, input_std) = mean_std(rows);
        let (target_mean, target_std) = mean_std(targets.iter());
        Ok(Self {
            input_mean,
            input_std,
            target_mean,
            target_std,
        })
    }

    /// Standardises one input row.
    #[inline]
    pub fn standardize_input(&self, x: &[f32; N_FEATURES]) -> [f32; N_FEATURES] {
        std::array::from_fn(|j| (x[j] - self.input_mean[j]) / self.input_std[j])
    }

    /// Standardises one target.
    #[inline]
    pub fn standardize_target(&self, y: &[f32; N_OUTPUTS]) -> [f32; N_OUTPUTS] {
        std::array::from_fn(|j| (y[j] - self.target_mean[j]) / self.target_std[j])
    }

    /// Maps a network output back to positions in metres.
    #[inline]
    pub fn unstandardize_target(&self, z: &[f32; N_OUTPUTS]) -> [f32; N_OUTPUTS] {
        std::array::from_fn(|j| z[j] * self.target_std[j] + self.target_mean[j])
    }

    /// Checks that every standard deviation is finite and positive and every mean finite.
    pub(crate) fn validate(&self) -> std::result::Result<(), String> {
        let means = self.input_mean.iter().chain(&self.target_mean);
        let stds = self.input_std.iter().chain(&self.target_std);
        if means.clone().any(|m| !m.is_finite()) {
            return Err("a normalisation mean is not finite".into());
        }
        if stds.clone().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err("a normalisation std is not finite and positive".into());
        }
        Ok(())
    }
}

fn mean_std<'a, const D: usize>(
    rows: impl Iterator<Item = &'a [f32; D]> + Clone,
) -> ([f32; D], [f32; D]) {
    let mut n = 0f64;
    let mut sum = [0f64; D];
    for r in rows.clone() {
        n += 1.0;
        for j in 0..D {
            sum[j] += r[j] as f64;
        }
    }
    let mean: [f64; D] = std::array::from_fn(|j| sum[j] / n);
    let mut sq = [0f64; D];
    for r in rows {
        for j in 0..D {
            let d = r[j] as f64 - mean[j];
            sq[j] += d * d;
        }
    }
    let std = std::array::from_fn(|j| {
        let s = (sq[j] / n).sqrt();
        if s < MIN_STD {
            1.0
        } else {
            s as f32
        }
    });
    (std::array::from_fn(|j| mean[j] as f32), std)
}
