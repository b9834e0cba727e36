//! Offline training of the [`LstmPredictor`].

use candle_core::{Device, Tensor};
use candle_nn::Optimizer;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::adam::{Adam, AdamConfig};
use crate::error::{NnError, Result};
use crate::lstm::{LstmPredictor, Window, WINDOW};
use crate::norm::{Normalization, N_FEATURES, N_OUTPUTS};

/// Training hyper-parameters; the defaults are the paper's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Passes over the training split.
    pub epochs: usize,
    /// Minibatch size (the last batch of an epoch may be smaller).
    pub batch_size: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Adam L2 weight decay (PyTorch semantics).
    pub weight_decay: f64,
    /// Fraction of the samples, taken from the end (chronological split), held out for validation.
    pub val_fraction: f64,
    /// Stop after this many epochs without a lower validation loss, and restore the best epoch's
    /// weights; `None` trains all epochs and keeps the last weights.
    pub early_stopping_patience: Option<usize>,
    /// Seed of the batch shuffling and the dropout masks.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 50,
            batch_size: 32,
            lr: 5e-4,
            weight_decay: 1e-5,
            val_fraction: 0.2,
            early_stopping_patience: None,
            seed: 0,
        }
    }
}

/// What one epoch achieved.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochReport {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches (MSE of standardised targets, with dropout),
    /// weighted by batch size.
    pub train_loss: f32,
    /// MSE of standardised targets on the validation split after the epoch (eval mode), if any.
    pub val_loss: Option<f32>,
    /// RMSE on the validation split in metres, over all four coordinates, if any.
    pub val_rmse: Option<f32>,
}

/// The outcome of [`LstmPredictor::train`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainReport {
    /// One report per epoch run.
    pub epochs: Vec<EpochReport>,
    /// Number of training samples (the first ones).
    pub n_train: usize,
    /// Number of validation samples (the last ones).
    pub n_val: usize,
    /// Whether early stopping ended the training.
    pub stopped_early: bool,
    /// Epoch whose weights the model holds at the end (the best one under early stopping, else the
    /// last one).
    pub final_epoch: usize,
    /// Validation RMSE in metres of the final weights, over all four coordinates (None without a
    /// validation split).
    pub final_val_rmse: Option<f32>,
}

impl LstmPredictor {
    /// Trains on `windows[i]` → `targets[i]` (raw values; `targets[i]` is the (x1, y1, x2, y2)
    /// following window `i`). The first `1 − val_fraction` of the samples train, the rest
    /// validate (chronological split: keep the data in time order). The [`Normalization`] is
    /// refitted on the training split first. Each epoch shuffles the training samples with a
    /// `ChaCha8Rng` seeded from `config.seed` (which also draws the dropout masks), runs Adam (L2
    /// weight decay) on the MSE of standardised targets, then evaluates the validation split and
    /// calls `on_epoch`. Deterministic: the same model, data and config give the same weights.
    pub fn train(
        &mut self,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        config: &TrainConfig,
        mut on_epoch: impl FnMut(&EpochReport),
    ) -> Result<TrainReport> {
        if windows.len() != targets.len() {
            return Err(NnError::InvalidArgument(format!(
                "{} windows but {} targets",
                windows.len(),
                targets.len()
            )));
        }
        if config.batch_size == 0 || !(0.0..1.0).contains(&config.val_fraction) {
            return Err(NnError::InvalidArgument(
                "batch_size must be > 0 and val_fraction in [0, 1)".into(),
            ));
        }
        let n = windows.len();
        let n_val = (n as f64 * config.val_fraction).round() as usize;
        let n_train = n - n_val;
        if n_train == 0 {
            return Err(NnError::InvalidArgument("no training samples".into()));
        }
        let (train_w, val_w) = windows.split_at(n_train);
        let (train_y, val_y) = targets.split_at(n_train);
        self.norm = Normalization::fit(train_w, train_y)?;

        let mut opt = self.optimizer(config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut order: Vec<usize> = (0..n_train).collect();
        let mut reports = Vec::with_capacity(config.epochs);
        let mut best: Option<(f32, usize, Vec<Tensor>)> = None;
        let mut stopped_early = false;
        for epoch in 1..=config.epochs {
            order.shuffle(&mut rng);
            let mut loss_sum = 0f64;
            for batch in order.chunks(config.batch_size) {
                let bw: Vec<Window> = batch.iter().map(|&i| train_w[i]).collect();
                let by: Vec<[f32; N_OUTPUTS]> = batch.iter().map(|&i| train_y[i]).collect();
                let loss = self.step(&mut opt, &bw, &by, Some(&mut rng))?;
                loss_sum += loss as f64 * batch.len() as f64;
            }
            self.refresh_fast()?;
            let (val_loss, val_rmse) = match self.evaluate(val_w, val_y)? {
                Some((l, r)) => (Some(l), Some(r)),
                None => (None, None),
            };
            let report = EpochReport {
                epoch,
                train_loss: (loss_sum / n_train as f64) as f32,
                val_loss,
                val_rmse,
            };
            on_epoch(&report);
            reports.push(report);
            if let (Some(patience), Some(vl)) = (config.early_stopping_patience, val_loss) {
                let improved = best.as_ref().is_none_or(|(b, _, _)| vl < *b);
                if improved {
                    let snapshot = self
                        .vars()
                        .iter()
                        .map(|v| v.as_tensor().copy())
                        .collect::<candle_core::Result<_>>()?;
                    best = Some((vl, epoch, snapshot));
                } else if best.as_ref().is_some_and(|(_, e, _)| epoch - e >= patience) {
                    stopped_early = true;
                    break;
                }
            }
        }
        let mut final_epoch = reports.last().map_or(0, |r| r.epoch);
        if let Some((_, epoch, snapshot)) = best {
            if epoch != final_epoch {
                for (v, t) in self.vars().iter().zip(&snapshot) {
                    v.set(t)?;
                }
                self.refresh_fast()?;
                final_epoch = epoch;
            }
        }
        let final_val_rmse = self.evaluate(val_w, val_y)?.map(|(_, r)| r);
        Ok(TrainReport {
            epochs: reports,
            n_train,
            n_val,
            stopped_early,
            final_epoch,
            final_val_rmse,
        })
    }

    /// An Adam optimiser over this model's parameters with `config`'s learning rate and weight
    /// decay (for driving [`LstmPredictor::train_batch`] yourself).
    pub fn optimizer(&self, config: &TrainConfig) -> Result<Adam> {
        Ok(Adam::new(
            self.vars(),
            AdamConfig {
                lr: config.lr,
                weight_decay: config.weight_decay,
                ..AdamConfig::default()
            },
        )?)
    }

    /// One gradient step on one batch of raw windows and targets with the current
    /// [`Normalization`] (not refitted): MSE of standardised targets, then `opt.step`. With
    /// `dropout_rng`, training mode (dropout masks drawn from it); without, no dropout. Returns
    /// the loss before the step.
    pub fn train_batch(
        &mut self,
        opt: &mut Adam,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        dropout_rng: Option<&mut ChaCha8Rng>,
    ) -> Result<f32> {
        let loss = self.step(opt, windows, targets, dropout_rng)?;
        self.refresh_fast()?;
        Ok(loss)
    }

    /// [`LstmPredictor::train_batch`] without refreshing the inference weights.
    fn step(
        &mut self,
        opt: &mut Adam,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        dropout_rng: Option<&mut ChaCha8Rng>,
    ) -> Result<f32> {
        let b = windows.len();
        if b == 0 || targets.len() != b {
            return Err(NnError::InvalidArgument(format!(
                "batch of {b} windows and {} targets",
                targets.len()
            )));
        }
        let mut bx = Vec::with_capacity(b * WINDOW * N_FEATURES);
        for w in windows {
            for r in w {
                bx.extend_from_slice(&self.norm.standardize_input(r));
            }
        }
        let by: Vec<f32> = targets
            .iter()
            .flat_map(|y| self.norm.standardize_target(y))
            .collect();
        let x = Tensor::from_vec(bx, (b, WINDOW, N_FEATURES), &Device::Cpu)?;
        let y = Tensor::from_vec(by, (b, N_OUTPUTS), &Device::Cpu)?;
        let out = self.forward_t(&x, dropout_rng)?;
        let loss = (out - y)?.sqr()?.mean_all()?;
        let value = loss.to_scalar::<f32>()?;
        opt.backward_step(&loss)?;
        Ok(value)
    }

    /// `(standardised MSE, RMSE in metres)` on a data set in eval mode, None if it is empty.
    pub fn evaluate(
        &self,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
    ) -> Result<Option<(f32, f32)>> {
        if windows.is_empty() {
            return Ok(None);
        }
        if windows.len() != targets.len() {
            return Err(NnError::InvalidArgument(format!(
                "{} windows but {} targets",
                windows.len(),
                targets.len()
            )));
        }
        let (mut se_std, mut se_m) = (0f64, 0f64);
        for (w, y) in windows.chunks(512).zip(targets.chunks(512)) {
            for (z, y) in self.forward_batch(w)?.iter().zip(y) {
                let ys = self.norm.standardize_target(y);
                let p = self.norm.unstandardize_target(z);
                for j in 0..N_OUTPUTS {
                    se_std += ((z[j] - ys[j]) as f64).powi(2);
                    se_m += ((p[j] - y[j]) as f64).powi(2);
                }
            }
        }
        let count = (windows.len() * N_OUTPUTS) as f64;
        Ok(Some((
            (se_std / count) as f32,
            (se_m / count).sqrt() as f32,
        )))
    }
}
