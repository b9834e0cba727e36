//! `train-lstm`: fit the LSTM predictor on recorded histories (one or more CSV files written by
//! `--record`), with the paper's defaults, a per-epoch loss CSV, and the final validation RMSE in
//! metres beside a constant-velocity baseline.
//!
//! Beside the model it writes `<model>.json` ([`arena_records::LstmOutcome`], at the end,
//! atomically) and `<model>.losses.csv` ([`arena_records::EpochLoss`] rows, one per epoch as it
//! ends), the records the Python trainer writes too.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use arena_core::{
    derive_seed, read_history_report, windows_for, LstmInputs, SeedPurpose, WINDOW_LEN,
};
use arena_nn::{EpochReport, LstmConfig, LstmPredictor, TrainConfig, TrainReport, Window};
use arena_records::{
    losses_csv_path, lstm_outcome_path, write_lstm_outcome, AgentLanguage, CsvRecord, EpochLoss,
    LstmOutcome, LstmSettings, SCHEMA_VERSION,
};

/// What to train on and how.
#[derive(Clone, Debug)]
pub struct TrainLstmOptions {
    /// History CSV files, each in tick order (their windows are concatenated in this order).
    pub data: Vec<PathBuf>,
    /// Model file to write (safetensors, PyTorch names, statistics included).
    pub out: PathBuf,
    /// Per-epoch `epoch,train_loss,val_loss,val_rmse_m` CSV; default: `<out>.losses.csv`.
    pub losses_csv: Option<PathBuf>,
    /// Training hyper-parameters (paper defaults); `train.seed` is ignored: the batch order and
    /// the dropout masks are seeded with `derive_seed(seed, LstmBatches, 0)`.
    pub train: TrainConfig,
    /// The `--seed`, recorded in the outcome: the weight initialisation is seeded with
    /// `derive_seed(seed, LstmWeights, 0)`, the batches with `derive_seed(seed, LstmBatches, 0)`.
    pub seed: u64,
    /// What the (v, ω) inputs are (`--inputs`): recorded in the model's `"inputs"` metadata
    /// and in the outcome's settings.
    pub inputs: LstmInputs,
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
    /// The record written to [`TrainLstmOutcome::outcome_json`].
    pub record: LstmOutcome,
    /// Where the record went (`<model>.json`).
    pub outcome_json: PathBuf,
}

/// An `f32` as the `f64` of its shortest decimal form, so that the records show the value the
/// trainer computed (`0.1234`) rather than its binary widening (`0.12340000271797180`).
fn widen(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

/// One loss row of an epoch.
fn epoch_loss(epoch: &EpochReport) -> EpochLoss {
    EpochLoss {
        epoch: epoch.epoch as u64,
        train_loss: widen(epoch.train_loss),
        val_loss: epoch.val_loss.map(widen),
        val_rmse_m: epoch.val_rmse.map(widen),
    }
}

/// Reads the datasets into (window, target) pairs, the windows' (v, ω) as `inputs` says
/// ([`arena_core::windows_for`]).
pub fn load_windows(paths: &[PathBuf], inputs: LstmInputs) -> Result<(Vec<Window>, Vec<[f32; 4]>)> {
    let kind = inputs;
    let (mut inputs, mut targets) = (Vec::new(), Vec::new());
    for path in paths {
        let file = read_history_report(path)
            .with_context(|| format!("cannot read history {}", path.display()))?;
        if file.torn_rows > 0 {
            tracing::warn!("{}: skipped a torn last row", path.display());
        }
        for w in windows_for(&file.rows, WINDOW_LEN, kind) {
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
    let started = Instant::now();
    let (inputs, targets) = load_windows(&opts.data, opts.inputs)?;
    let losses_csv = opts
        .losses_csv
        .clone()
        .unwrap_or_else(|| losses_csv_path(&opts.out));
    if let Some(dir) = losses_csv.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut csv = std::fs::File::create(&losses_csv)
        .with_context(|| format!("cannot create {}", losses_csv.display()))?;
    csv.write_all(EpochLoss::header().as_bytes())?;
    let mut model = LstmPredictor::new(LstmConfig {
        seed: derive_seed(opts.seed, SeedPurpose::LstmWeights, 0),
        ..LstmConfig::default()
    })?;
    let mut write_error = None;
    let train = TrainConfig {
        seed: derive_seed(opts.seed, SeedPurpose::LstmBatches, 0),
        ..opts.train
    };
    let report = model.train(&inputs, &targets, &train, |epoch| {
        let mut row = Vec::new();
        epoch_loss(epoch).write_csv(&mut row);
        if let Err(e) = csv.write_all(&row).and_then(|()| csv.flush()) {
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
    model.set_metadata("inputs", opts.inputs.as_str());
    model
        .save(&opts.out)
        .with_context(|| format!("cannot save {}", opts.out.display()))?;
    let baseline_rmse_m = baseline_rmse(&inputs, &targets, opts.train.val_fraction);
    let t = &opts.train;
    let record = LstmOutcome {
        schema_version: SCHEMA_VERSION,
        language: AgentLanguage::Rust,
        data: opts.data.iter().map(|p| p.display().to_string()).collect(),
        settings: LstmSettings {
            epochs: t.epochs,
            batch_size: t.batch_size,
            lr: t.lr,
            weight_decay: t.weight_decay,
            val_fraction: t.val_fraction,
            early_stopping: t.early_stopping_patience,
            inputs: opts.inputs,
        },
        seed: opts.seed,
        train_samples: report.n_train as u64,
        val_samples: report.n_val as u64,
        epochs_run: report.epochs.len() as u64,
        test_rmse_m: report.final_val_rmse.map(widen),
        baseline_rmse_m,
        wall_secs: started.elapsed().as_secs_f64(),
    };
    let outcome_json = lstm_outcome_path(&opts.out);
    // The record as written: its history files relative to its directory.
    let record = write_lstm_outcome(&outcome_json, record)?;
    Ok(TrainLstmOutcome {
        baseline_rmse_m,
        samples: inputs.len(),
        report,
        losses_csv,
        record,
        outcome_json,
    })
}

#[cfg(test)]
mod tests {
    use arena_core::{HistoryRow, HistoryWriter, Pose2};
    use arena_records::{read_csv, read_json};

    use super::*;

    #[test]
    fn writes_the_outcome_and_the_losses_as_records() {
        let dir = tempfile::tempdir().unwrap();
        let history = dir.path().join("history.csv");
        let mut writer = HistoryWriter::create(&history).unwrap();
        for t in 0..80u64 {
            let s = t as f64 * 0.05;
            let me = Pose2::new(0.5 + 0.01 * s, 1.0 + s.sin() * 0.2, s);
            let other = Pose2::new(2.0 - 0.01 * s, 1.5, -s);
            writer
                .write_row(&HistoryRow::new(t, 0.25, 0.15, me, other))
                .unwrap();
        }
        writer.finish().unwrap();
        let out = dir.path().join("lstm").join("robot_0.safetensors");
        let opts = TrainLstmOptions {
            data: vec![history.clone()],
            out: out.clone(),
            losses_csv: None,
            train: TrainConfig {
                epochs: 2,
                seed: 3,
                ..TrainConfig::default()
            },
            seed: 3,
            inputs: LstmInputs::Observed,
        };
        let outcome = train_lstm(&opts, |_| {}).unwrap();
        assert_eq!(outcome.outcome_json, dir.path().join("lstm/robot_0.json"));
        let record: LstmOutcome = read_json(&outcome.outcome_json).unwrap();
        // serde_json (without `float_roundtrip`) may read an f64 back one ulp off.
        let close = |a: Option<f64>, b: Option<f64>| {
            a.zip(b)
                .is_some_and(|(a, b)| (a - b).abs() <= 1e-15 * a.abs())
        };
        assert!(close(
            record.baseline_rmse_m,
            outcome.record.baseline_rmse_m
        ));
        assert!(close(record.test_rmse_m, outcome.record.test_rmse_m));
        assert_eq!(
            LstmOutcome {
                baseline_rmse_m: None,
                test_rmse_m: None,
                wall_secs: 0.0,
                ..record.clone()
            },
            LstmOutcome {
                baseline_rmse_m: None,
                test_rmse_m: None,
                wall_secs: 0.0,
                ..outcome.record.clone()
            }
        );
        assert_eq!(record.language, AgentLanguage::Rust);
        // Relative to the outcome's directory (the model's), not the machine's absolute path.
        let relative = arena_records::relative_to(
            &history.display().to_string(),
            outcome.outcome_json.parent().unwrap(),
        );
        assert_eq!(record.data, vec![relative.clone()]);
        assert!(!relative.starts_with('/'), "{relative}");
        assert_eq!((record.seed, record.epochs_run), (3, 2));
        assert_eq!(record.settings.epochs, 2);
        assert_eq!(record.settings.inputs, LstmInputs::Observed);
        let model = LstmPredictor::load(&out).unwrap();
        assert_eq!(
            model.metadata().get("inputs").map(String::as_str),
            Some("observed")
        );
        // --inputs action: the same windows, conditioned; recorded in the model and the outcome.
        let action_out = dir.path().join("lstm").join("action.safetensors");
        let action = train_lstm(
            &TrainLstmOptions {
                out: action_out.clone(),
                inputs: LstmInputs::Action,
                ..opts.clone()
            },
            |_| {},
        )
        .unwrap();
        assert_eq!(action.samples, outcome.samples);
        assert_eq!(action.record.settings.inputs, LstmInputs::Action);
        let model = LstmPredictor::load(&action_out).unwrap();
        assert_eq!(
            model.metadata().get("inputs").map(String::as_str),
            Some("action")
        );
        // 80 rows → 60 windows of 20 (+ target); 12 of them validate.
        assert_eq!((record.train_samples, record.val_samples), (48, 12));
        assert!(record.test_rmse_m.is_some_and(|r| r > 0.0));
        assert!(record.baseline_rmse_m.is_some() && record.wall_secs > 0.0);
        let losses: Vec<EpochLoss> =
            read_csv(&dir.path().join("lstm/robot_0.safetensors.losses.csv"))
                .unwrap()
                .unwrap();
        assert_eq!(losses.len(), 2);
        assert_eq!(losses[1].epoch, 2);
        assert_eq!(
            losses[1].val_rmse_m.map(|v| v as f32),
            outcome.report.epochs[1].val_rmse
        );
    }
}
