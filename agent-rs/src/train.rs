//! `train-lstm`: fit the LSTM predictor on recorded histories (one or more CSV files written by
//! `--record`), with the paper's defaults, a per-epoch loss CSV, and the final validation RMSE in
//! metres beside a constant-velocity baseline.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use arena_core::{read_history_report, windows, WINDOW_LEN};
use arena_nn::{EpochReport, LstmConfig, LstmPredictor, TrainConfig, TrainReport, Window};

/// What to train on and how.
#[derive(Clone, Debug)]
pub struct TrainLstmOptions {
    /// History CSV files, each in tick order (their windows are concatenated in this order).
    pub data: Vec<PathBuf>,
    /// Model file to write (safetensors, PyTorch names, statistics included).
    pub out: PathBuf,
    /// Per-epoch `epoch,train_loss,val_loss,val_rmse_m` CSV; default: `<out>.losses.csv`.
    pub losses_csv: Option<PathBuf>,
    /// Training hyper-parameters (paper defaults); `train.seed` drives the batch order and the
    /// dropout masks (`train-lstm` derives it from its `--seed`: `SeedPurpose::LstmBatches`).
    pub train: TrainConfig,
    /// Seed of the weight initialisation (`train-lstm` derives it from its `--seed`:
    /// `SeedPurpose::LstmWeights`).
    pub seed: u64,
}

/// The result, for printing.
#[derive(Clone, Debug)]
pub struct TrainLstmOutcome {
    /// The trainer's report.
    pub report: TrainReport,
    /// Validation RMSE (m) of predicting each position by constant velocity from the window's
    /// last two rows: the bar the LSTM has to clear.
    pub baseline_rmse_m: Option<f64>,
    /// Windows read.
    pub samples: usize,
    /// Where the loss CSV went.
    pub losses_csv: PathBuf,
}

/// Reads the datasets into (window, target) pairs.
pub fn load_windows(paths: &[PathBuf]) -> Result<(Vec<Window>, Vec<[f32; 4]>)> {
    let (mut inputs, mut targets) = (Vec::new(), Vec::new());
    for path in paths {
        let file = read_history_report(path)
            .with_context(|| format!("cannot read history {}", path.display()))?;
        if file.torn_rows > 0 {
            tracing::warn!("{}: skipped a torn last row", path.display());
        }
        for w in windows(&file.rows, WINDOW_LEN) {
            let input: Window = w
                .input
                .try_into()
                .map_err(|_| anyhow::anyhow!("window of the wrong length"))?;
            inputs.push(input);
            targets.push(w.target);
        }
    }
    if inputs.is_empty() {
        bail!("no complete {WINDOW_LEN}-tick window in {paths:?}");
    }
    Ok((inputs, targets))
}

/// Constant-velocity RMSE over the last `fraction` of the samples (the validation split).
fn baseline_rmse(inputs: &[Window], targets: &[[f32; 4]], val_fraction: f64) -> Option<f64> {
    let n_val = (inputs.len() as f64 * val_fraction).round() as usize;
    let start = inputs.len().checked_sub(n_val)?;
    let (mut sum_sq, mut count) = (0.0f64, 0usize);
    for (w, t) in inputs[start..].iter().zip(&targets[start..]) {
        let (a, b) = (w[WINDOW_LEN - 2], w[WINDOW_LEN - 1]);
        // Features: v, ω, self x, y, θ, other x, y, θ → positions at 2, 3, 5, 6.
        let predicted = [
            2.0 * b[2] - a[2],
            2.0 * b[3] - a[3],
            2.0 * b[5] - a[5],
            2.0 * b[6] - a[6],
        ];
        for (p, y) in predicted.iter().zip(t) {
            sum_sq += f64::from(p - y).powi(2);
            count += 1;
        }
    }
    (count > 0).then(|| (sum_sq / count as f64).sqrt())
}

/// Trains and saves the model; `on_epoch` sees each epoch (for a progress bar).
pub fn train_lstm(
    opts: &TrainLstmOptions,
    mut on_epoch: impl FnMut(&EpochReport),
) -> Result<TrainLstmOutcome> {
    let (inputs, targets) = load_windows(&opts.data)?;
    let losses_csv = opts
        .losses_csv
        .clone()
        .unwrap_or_else(|| with_suffix(&opts.out, ".losses.csv"));
    if let Some(dir) = losses_csv.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut csv = std::fs::File::create(&losses_csv)
        .with_context(|| format!("cannot create {}", losses_csv.display()))?;
    writeln!(csv, "epoch,train_loss,val_loss,val_rmse_m")?;
    let mut model = LstmPredictor::new(LstmConfig {
        seed: opts.seed,
        ..LstmConfig::default()
    })?;
    let mut write_error = None;
    let report = model.train(&inputs, &targets, &opts.train, |epoch| {
        let opt = |v: Option<f32>| v.map(|x| x.to_string()).unwrap_or_default();
        if let Err(e) = writeln!(
            csv,
            "{},{},{},{}",
            epoch.epoch,
            epoch.train_loss,
            opt(epoch.val_loss),
            opt(epoch.val_rmse)
        )
        .and_then(|()| csv.flush())
        {
            write_error.get_or_insert(e);
        }
        on_epoch(epoch);
    })?;
    if let Some(e) = write_error {
        return Err(e).context("cannot write the loss CSV");
    }
    if let Some(dir) = opts.out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    model
        .save(&opts.out)
        .with_context(|| format!("cannot save {}", opts.out.display()))?;
    Ok(TrainLstmOutcome {
        baseline_rmse_m: baseline_rmse(&inputs, &targets, opts.train.val_fraction),
        samples: inputs.len(),
        report,
        losses_csv,
    })
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    path.with_file_name(name)
}
