//! `arena-records` for Python: the records the agent (`agent.json`) and `train-lstm` write,
//! declared once in Rust. Python
//! hands its values over as JSON text (or as numbers for a CSV row); parsing them into the Rust
//! record type is what checks them, so a missing, unknown or mistyped field is an error naming
//! it, never a file that only looks right.

use std::path::PathBuf;

use arena_records::{
    losses_csv_path, lstm_outcome_path, parse_json, read_json_optional, AgentRecord, CsvRecord,
    EpochLoss, LstmOutcome, RecordError, ServeReady, SCHEMA_VERSION,
};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

fn record_error(e: RecordError) -> PyErr {
    match e {
        RecordError::Io { .. } => PyOSError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// Writes `<model>.json`: `json_text` must be an `arena_records::LstmOutcome`.
#[pyfunction]
fn write_lstm_outcome(path: PathBuf, json_text: &str) -> PyResult<()> {
    let outcome: LstmOutcome = parse_json(&path, json_text).map_err(record_error)?;
    arena_records::write_lstm_outcome(&path, outcome)
        .map(|_| ())
        .map_err(record_error)
}

/// Writes `robot_<k>/agent.json`: `json_text` must be an `arena_records::AgentRecord`; written
/// by the Rust agent's writer (`arena_records::write_agent_record`: secrets redacted, paths
/// relative to the file's directory).
#[pyfunction]
fn write_agent_record(path: PathBuf, json_text: &str) -> PyResult<()> {
    let record: AgentRecord = parse_json(&path, json_text).map_err(record_error)?;
    arena_records::write_agent_record(&path, record).map_err(record_error)
}

/// Reads an `arena serve --ready-file` (`arena_records::ServeReady`): its fields as a JSON
/// text (the file checked as the Rust reader checks it), or None while the file does not exist.
#[pyfunction]
fn read_serve_ready(path: PathBuf) -> PyResult<Option<String>> {
    let ready: Option<ServeReady> = read_json_optional(&path).map_err(record_error)?;
    Ok(ready.map(|r| serde_json::to_string(&r).expect("a ready record serialises")))
}

/// Where the outcome of `model` goes (`robot_0.safetensors` → `robot_0.json`).
#[pyfunction(name = "lstm_outcome_path")]
fn py_lstm_outcome_path(model: PathBuf) -> PathBuf {
    lstm_outcome_path(&model)
}

/// Where the losses of `model` go by default (`robot_0.safetensors.losses.csv`).
#[pyfunction(name = "losses_csv_path")]
fn py_losses_csv_path(model: PathBuf) -> PathBuf {
    losses_csv_path(&model)
}

/// One `<model>.losses.csv` row (`arena_records::EpochLoss`), newline included.
#[pyfunction]
#[pyo3(signature = (epoch, train_loss, val_loss, val_rmse_m))]
fn epoch_loss_row(
    epoch: u64,
    train_loss: f64,
    val_loss: Option<f64>,
    val_rmse_m: Option<f64>,
) -> PyResult<String> {
    let mut out = Vec::new();
    EpochLoss {
        epoch,
        train_loss,
        val_loss,
        val_rmse_m,
    }
    .write_csv(&mut out);
    String::from_utf8(out).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The agent's options (`arena_agent_rs::options::schema`), as JSON: what `arena_agent.cli`
/// builds its parsers from.
#[pyfunction]
fn agent_options_schema() -> String {
    arena_agent_rs::options::schema_json()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(agent_options_schema, m)?)?;
    m.add("SCHEMA_VERSION", SCHEMA_VERSION)?;
    m.add("GIT_COMMIT", env!("ARENA_GIT_COMMIT"))?;
    m.add("EPOCH_LOSS_HEADER", EpochLoss::header())?;
    m.add_function(wrap_pyfunction!(write_lstm_outcome, m)?)?;
    m.add_function(wrap_pyfunction!(write_agent_record, m)?)?;
    m.add_function(wrap_pyfunction!(read_serve_ready, m)?)?;
    m.add_function(wrap_pyfunction!(py_lstm_outcome_path, m)?)?;
    m.add_function(wrap_pyfunction!(py_losses_csv_path, m)?)?;
    m.add_function(wrap_pyfunction!(epoch_loss_row, m)?)?;
    Ok(())
}
