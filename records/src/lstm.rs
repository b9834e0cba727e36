//! What `train-lstm` (Rust and Python) writes beside a model: `<model>.json` ([`LstmOutcome`])
//! and `<model>.losses.csv` ([`EpochLoss`] rows).

use std::path::{Path, PathBuf};

use arena_core::LstmInputs;
use serde::{Deserialize, Serialize};

use crate::json::JsonRecord;
use crate::{AgentLanguage, RecordError, LOSSES_FILE_SUFFIX};

/// Where `train-lstm` writes the [`LstmOutcome`] of `model`: its extension replaced by `json`
/// (`lstm/robot_0.safetensors` → `lstm/robot_0.json`).
pub fn lstm_outcome_path(model: &Path) -> PathBuf {
    model.with_extension("json")
}

/// Where `train-lstm` writes the [`EpochLoss`] rows of `model` by default: [`LOSSES_FILE_SUFFIX`]
/// appended (`lstm/robot_0.safetensors` → `lstm/robot_0.safetensors.losses.csv`).
pub fn losses_csv_path(model: &Path) -> PathBuf {
    let mut name = model.file_name().unwrap_or_default().to_os_string();
    name.push(LOSSES_FILE_SUFFIX);
    model.with_file_name(name)
}

/// The LSTM training hyper-parameters (the paper's: 50 epochs, batch 32, Adam 5e-4, L2 1e-5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmSettings {
    /// Epochs.
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Chronological validation fraction (the last part of the history).
    pub val_fraction: f64,
    /// Early-stopping patience in epochs (`None`: never; the paper trains every epoch).
    pub early_stopping: Option<usize>,
    /// What the (v, ω) inputs mean (`--inputs`): `observed` (the paper; the default, also for
    /// records written before this field existed) or `action`
    /// ([`arena_core::action_conditioned_windows`]).
    #[serde(default)]
    pub inputs: LstmInputs,
}

impl Default for LstmSettings {
    fn default() -> Self {
        LstmSettings {
            epochs: 50,
            batch_size: 32,
            lr: 5e-4,
            weight_decay: 1e-5,
            val_fraction: 0.2,
            early_stopping: None,
            inputs: LstmInputs::Observed,
        }
    }
}

/// `<model>.json`: the outcome of one `train-lstm`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmOutcome {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Which trainer produced the model.
    pub language: AgentLanguage,
    /// The history files trained on, in order.
    pub data: Vec<String>,
    /// The hyper-parameters used.
    pub settings: LstmSettings,
    /// Seed of the weight initialisation and the batch order.
    pub seed: u64,
    /// Training windows.
    pub train_samples: u64,
    /// Held-out (validation) windows.
    pub val_samples: u64,
    /// Epochs run (fewer than `settings.epochs` after early stopping).
    pub epochs_run: u64,
    /// RMSE in metres of the predicted positions on the held-out windows after the last epoch.
    pub test_rmse_m: Option<f64>,
    /// RMSE of the constant-velocity baseline on the same windows: the bar to clear.
    pub baseline_rmse_m: Option<f64>,
    /// Wall time of the training.
    pub wall_secs: f64,
}

impl JsonRecord for LstmOutcome {}

/// Writes `<model>.json` at `path` (atomically), as both trainers do: the history files
/// relative to its directory ([`crate::relative_to`]). Returns the record as written.
pub fn write_lstm_outcome(
    path: &Path,
    mut outcome: LstmOutcome,
) -> Result<LstmOutcome, RecordError> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    for file in &mut outcome.data {
        *file = crate::relative_to(file, dir);
    }
    crate::write_json_atomic(path, &outcome)?;
    Ok(outcome)
}

/// One row of `<model>.losses.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpochLoss {
    /// Epoch (1-based).
    pub epoch: u64,
    /// Mean training loss (standardised units).
    pub train_loss: f64,
    /// Validation loss (`None` without a validation split).
    pub val_loss: Option<f64>,
    /// Validation RMSE in metres.
    pub val_rmse_m: Option<f64>,
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::{LstmInputs, LstmSettings};

    #[test]
    fn settings_without_inputs_read_as_observed() {
        let old = r#"{"epochs":5,"batch_size":32,"lr":0.0005,"weight_decay":1e-5,
                      "val_fraction":0.2,"early_stopping":null}"#;
        let s: LstmSettings = serde_json::from_str(old).unwrap();
        assert_eq!(s.inputs, LstmInputs::Observed);
        assert_eq!(
            s,
            LstmSettings {
                epochs: 5,
                ..LstmSettings::default()
            }
        );
        let action = LstmSettings {
            inputs: LstmInputs::Action,
            ..LstmSettings::default()
        };
        let text = serde_json::to_string(&action).unwrap();
        assert!(text.contains(r#""inputs":"action""#), "{text}");
        assert_eq!(serde_json::from_str::<LstmSettings>(&text).unwrap(), action);
    }

    #[test]
    fn files_beside_a_model() {
        let model = Path::new("lstm/robot_0.safetensors");
        assert_eq!(
            super::lstm_outcome_path(model),
            PathBuf::from("lstm/robot_0.json")
        );
        assert_eq!(
            super::losses_csv_path(model),
            PathBuf::from("lstm/robot_0.safetensors.losses.csv")
        );
    }
}
