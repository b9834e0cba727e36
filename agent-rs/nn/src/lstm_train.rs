//! Offline training of the [`LstmPredictor`].

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::adam::{Adam, AdamConfig};
use crate::error::{NnError, Result};
use crate::io::NamedTensor;
use crate::lstm::{tensors_of, LstmPredictor, Window, WINDOW};
use crate::lstm_kernels::{Packed, Step, Workspace};
use crate::norm::{Normalization, N_OUTPUTS};
use crate::simd;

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
        let mut best: Option<(f32, usize, Vec<f32>)> = None;
        let mut work = Workspace::new(self.shape, config.batch_size, WINDOW);
        let (mut bw, mut by) = (Vec::new(), Vec::new());
        let mut stopped_early = false;
        for epoch in 1..=config.epochs {
            order.shuffle(&mut rng);
            let mut loss_sum = 0f64;
            for batch in order.chunks(config.batch_size) {
                bw.clear();
                by.clear();
                bw.extend(batch.iter().map(|&i| train_w[i]));
                by.extend(batch.iter().map(|&i| train_y[i]));
                let loss = self.step(&mut work, &mut opt, &bw, &by, Dropout::Rng(&mut rng))?;
                loss_sum += loss as f64 * batch.len() as f64;
            }
            self.refresh_fast();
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
                    best = Some((vl, epoch, self.params.clone()));
                } else if best.as_ref().is_some_and(|(_, e, _)| epoch - e >= patience) {
                    stopped_early = true;
                    break;
                }
            }
        }
        let mut final_epoch = reports.last().map_or(0, |r| r.epoch);
        if let Some((_, epoch, snapshot)) = best {
            if epoch != final_epoch {
                self.params = snapshot;
                self.refresh_fast();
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
    /// decay, on the model's instruction-set path (for driving [`LstmPredictor::train_batch`]
    /// yourself).
    pub fn optimizer(&self, config: &TrainConfig) -> Result<Adam> {
        let mut opt = Adam::new(
            self.params.len(),
            AdamConfig {
                lr: config.lr,
                weight_decay: config.weight_decay,
                ..AdamConfig::default()
            },
        );
        opt.set_isa(self.isa);
        Ok(opt)
    }

    /// One gradient step on one batch of raw windows and targets with the current
    /// [`Normalization`] (not refitted): MSE of standardised targets, then `opt.step`. With
    /// `dropout_rng`, training mode: one `u64` drawn from it seeds a SplitMix64; for every layer
    /// but the last, step and unit (in that order) its next outputs, cut in four 16-bit uniforms
    /// u each, decide for the windows four by four (u < round(p·2¹⁶) drops; p = 0.3 drops with
    /// probability 19 661 / 65 536 = 0.300 003); without, no dropout. Returns the loss before the
    /// step.
    pub fn train_batch(
        &mut self,
        opt: &mut Adam,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        dropout_rng: Option<&mut ChaCha8Rng>,
    ) -> Result<f32> {
        let dropout = match dropout_rng {
            Some(rng) => Dropout::Rng(rng),
            None => Dropout::Off,
        };
        self.train_batch_with(opt, windows, targets, dropout)
    }

    /// [`LstmPredictor::train_batch`] with given dropout multipliers (0 or 1/(1 − p)), one per
    /// layer but the last, step, unit and window, in that order (`[layer][t][unit][window]`) —
    /// for comparing with another implementation on the same masks.
    pub fn train_batch_with_masks(
        &mut self,
        opt: &mut Adam,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        masks: &[f32],
    ) -> Result<f32> {
        self.train_batch_with(opt, windows, targets, Dropout::Masks(masks))
    }

    /// The loss and the gradient of every tensor (PyTorch's names, no statistics) on one batch,
    /// without a step; `masks` as for [`LstmPredictor::train_batch_with_masks`], or None for no
    /// dropout.
    pub fn gradients(
        &mut self,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        masks: Option<&[f32]>,
    ) -> Result<(f32, Vec<NamedTensor>)> {
        let mut work = Workspace::new(self.shape, windows.len(), WINDOW);
        let dropout = masks.map_or(Dropout::Off, Dropout::Masks);
        let loss = self.forward_backward(&mut work, windows, targets, dropout)?;
        Ok((loss, tensors_of(&self.shape, &work.grads, "")))
    }

    fn train_batch_with(
        &mut self,
        opt: &mut Adam,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        dropout: Dropout<'_>,
    ) -> Result<f32> {
        let mut work = match self.work.take() {
            Some(w) if w.lanes() >= windows.len() && w.lanes() < windows.len() + 32 => w,
            _ => Workspace::new(self.shape, windows.len(), WINDOW),
        };
        let loss = self.step(&mut work, opt, windows, targets, dropout);
        self.work = Some(work);
        self.refresh_fast();
        loss
    }

    /// [`LstmPredictor::train_batch`] without refreshing the inference weights.
    fn step(
        &mut self,
        work: &mut Workspace,
        opt: &mut Adam,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        dropout: Dropout<'_>,
    ) -> Result<f32> {
        if opt.len() != self.params.len() {
            return Err(NnError::InvalidArgument(format!(
                "optimiser for {} parameters, model has {}",
                opt.len(),
                self.params.len()
            )));
        }
        let loss = self.forward_backward(work, windows, targets, dropout)?;
        opt.step(&mut self.params, &work.grads);
        Ok(loss)
    }

    /// The loss of one batch and its gradients into `work.grads`.
    fn forward_backward(
        &self,
        work: &mut Workspace,
        windows: &[Window],
        targets: &[[f32; N_OUTPUTS]],
        dropout: Dropout<'_>,
    ) -> Result<f32> {
        let b = windows.len();
        if b == 0 || targets.len() != b || b > work.lanes() {
            return Err(NnError::InvalidArgument(format!(
                "batch of {b} windows and {} targets",
                targets.len()
            )));
        }
        self.fill_inputs(work, windows);
        let lanes = work.lanes();
        for (i, y) in targets.iter().enumerate() {
            for (o, v) in self.norm.standardize_target(y).into_iter().enumerate() {
                work.dy[o * lanes + i] = v;
            }
        }
        self.fill_masks(work, b, dropout)?;
        let packed = Packed::new(self.shape, &self.params);
        let loss = simd::run(
            self.isa,
            Step {
                packed: &packed,
                ws: work,
                batch: b,
                backward: true,
            },
        );
        Ok(loss as f32)
    }

    /// The standardised windows into the workspace's inputs, padding lanes zero.
    fn fill_inputs(&self, work: &mut Workspace, windows: &[Window]) {
        for (b, w) in windows.iter().enumerate() {
            for (t, row) in w.iter().enumerate() {
                for (k, x) in self.norm.standardize_input(row).into_iter().enumerate() {
                    work.set_input(t, k, b, x);
                }
            }
        }
        work.clear_lanes_from(windows.len());
    }

    /// The dropout multipliers of every layer but the last (or none).
    fn fill_masks(&self, work: &mut Workspace, batch: usize, dropout: Dropout<'_>) -> Result<()> {
        let (p, layers, h, steps) = (
            self.config.dropout,
            self.config.layers,
            self.config.hidden,
            work.steps(),
        );
        let n_masked = layers.saturating_sub(1);
        let per_layer = steps * batch * h;
        let lanes = work.lanes();
        match dropout {
            Dropout::Off => work.clear_masks(),
            Dropout::Rng(_) if p <= 0.0 || n_masked == 0 => work.clear_masks(),
            Dropout::Masks(m) => {
                if m.len() != n_masked * per_layer {
                    return Err(NnError::InvalidArgument(format!(
                        "{} dropout multipliers, expected {}",
                        m.len(),
                        n_masked * per_layer
                    )));
                }
                for l in 0..n_masked {
                    let mask = work.mask_mut(l);
                    let src = &m[l * per_layer..(l + 1) * per_layer];
                    for (row, from) in src.chunks_exact(batch).enumerate() {
                        // Row (t, j): the windows' multipliers, then zeros on the padding lanes.
                        let dst = &mut mask[row * lanes..(row + 1) * lanes];
                        dst[..batch].copy_from_slice(from);
                        dst[batch..].fill(0.0);
                    }
                }
            }
            Dropout::Rng(rng) => {
                // One u64 of the batch stream seeds a SplitMix64 whose outputs give four 16-bit
                // uniforms each: a unit drops when its uniform is below round(p·2¹⁶).
                let mut bits = SplitMix64(rng.random::<u64>());
                let threshold = (p as f64 * 65_536.0).round() as u64;
                let scale = 1.0 / (1.0 - p);
                for l in 0..n_masked {
                    let mask = work.mask_mut(l);
                    for row in mask.chunks_exact_mut(lanes) {
                        for four in row[..batch].chunks_mut(4) {
                            let word = bits.next();
                            for (q, m) in four.iter_mut().enumerate() {
                                // Branch-free: the decisions are random, a branch would mispredict.
                                let u = (word >> (16 * q)) & 0xFFFF;
                                *m = (u >= threshold) as u32 as f32 * scale;
                            }
                        }
                        row[batch..].fill(0.0);
                    }
                }
            }
        }
        Ok(())
    }

    /// The network's output (standardised) for a batch of raw windows, in eval mode, through the
    /// training kernels (used for validation; equal to [`LstmPredictor::predict`] up to rounding).
    pub(crate) fn forward_batch(&self, windows: &[Window]) -> Result<Vec<[f32; N_OUTPUTS]>> {
        let packed = Packed::new(self.shape, &self.params);
        let mut work = Workspace::new(self.shape, windows.len().min(EVAL_LANES), WINDOW);
        let mut out = Vec::with_capacity(windows.len());
        for chunk in windows.chunks(work.lanes()) {
            self.fill_inputs(&mut work, chunk);
            simd::run(
                self.isa,
                Step {
                    packed: &packed,
                    ws: &mut work,
                    batch: chunk.len(),
                    backward: false,
                },
            );
            let lanes = work.lanes();
            out.extend((0..chunk.len()).map(|b| std::array::from_fn(|o| work.out[o * lanes + b])));
        }
        Ok(out)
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
        for (z, y) in self.forward_batch(windows)?.iter().zip(targets) {
            {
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

/// SplitMix64 (Steele, Lea & Flood 2014; Vigna's reference `splitmix64.c`): the dropout masks'
/// bit generator, 16 decisions per 4 outputs, seeded per batch from the ChaCha8 stream.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Lanes of the evaluation batches.
const EVAL_LANES: usize = 64;

/// Where a training step's dropout masks come from.
enum Dropout<'a> {
    /// No dropout (eval-mode forward pass).
    Off,
    /// Drawn from the generator.
    Rng(&'a mut ChaCha8Rng),
    /// Given (layer, step, unit, window order).
    Masks(&'a [f32]),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_is_the_reference_generator() {
        // The first outputs for seed 1234567 of the reference C code (Vigna's splitmix64.c).
        let mut g = SplitMix64(1_234_567);
        assert_eq!(g.next(), 6_457_827_717_110_365_317);
        assert_eq!(g.next(), 3_203_168_211_198_807_973);
    }
}
