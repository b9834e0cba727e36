//! The observation-history dataset: one CSV row of the 8 LSTM features per tick.
//!
//! ```text
//! tick,v_mps,omega_radps,self_x_m,self_y_m,self_heading_rad,other_x_m,other_y_m,other_heading_rad
//! 0,0.25,0,0.5,0.5,0.7853982,2,2,-2.3561945
//! ```
//! Pose 1 is always the recording agent itself, pose 2 the other robot (the nearest one if there
//! are several), positions in the arena frame, headings wrapped to (−π, π]. Floats are `f32` in
//! Rust's shortest round-trip form, so reading gives back the exact values written. Ticks are
//! strictly increasing but may have gaps (ticks an agent missed); [`windows`] never spans a gap.
//!
//! A crash can leave the final row cut short: the writer ends every row with `\n`, so a final
//! line without one is a torn row, skipped and counted by [`read_history_report`]. Anything else
//! malformed is an error naming the line.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::pose::{wrap_angle_rad, Pose2};

/// Number of features per row (v, ω, self x, y, θ, other x, y, θ).
pub const FEATURE_LEN: usize = 8;

/// Number of regression targets (self x, y, other x, y at t+1).
pub const TARGET_LEN: usize = 4;

/// The paper's LSTM window: 20 ticks.
pub const WINDOW_LEN: usize = 20;

/// The header line of a history file (without the newline).
pub const HISTORY_HEADER: &str =
    "tick,v_mps,omega_radps,self_x_m,self_y_m,self_heading_rad,other_x_m,other_y_m,other_heading_rad";

/// Column names, tick first.
const COLUMNS: [&str; FEATURE_LEN + 1] = [
    "tick",
    "v_mps",
    "omega_radps",
    "self_x_m",
    "self_y_m",
    "self_heading_rad",
    "other_x_m",
    "other_y_m",
    "other_heading_rad",
];

/// Feature indices of the targets (self x, y, other x, y).
const TARGET_FEATURES: [usize; TARGET_LEN] = [2, 3, 5, 6];

/// Default number of rows between flushes of a [`HistoryWriter`].
pub const DEFAULT_FLUSH_EVERY_ROWS: usize = 100;

/// One tick of history.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HistoryRow {
    /// Server tick.
    pub tick: u64,
    /// v, ω, self x, y, θ, other x, y, θ.
    pub features: [f32; FEATURE_LEN],
}

impl HistoryRow {
    /// The row of `tick` from the measured twist and the two arena poses (headings wrapped).
    pub fn new(tick: u64, v_mps: f64, omega_radps: f64, me: Pose2, other: Pose2) -> Self {
        Self {
            tick,
            features: [
                v_mps,
                omega_radps,
                me.x_m,
                me.y_m,
                wrap_angle_rad(me.heading_rad),
                other.x_m,
                other.y_m,
                wrap_angle_rad(other.heading_rad),
            ]
            .map(|v| v as f32),
        }
    }

    /// The regression target of this row: (self x, y, other x, y).
    pub fn target(&self) -> [f32; TARGET_LEN] {
        TARGET_FEATURES.map(|i| self.features[i])
    }
}

/// Errors of the dataset writer and reader.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// The file could not be created, written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is empty or its first line is not [`HISTORY_HEADER`].
    #[error("{path}: line 1: expected the header {HISTORY_HEADER:?}, found {found:?}")]
    Header {
        /// The file.
        path: PathBuf,
        /// The first line (empty if none).
        found: String,
    },
    /// A row is malformed.
    #[error("{path}: line {line}: {message}")]
    Row {
        /// The file.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A row given to the writer has a NaN or infinite feature.
    #[error("{path}: tick {tick}: feature {column} is not finite ({value})")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The row's tick.
        tick: u64,
        /// Column name.
        column: &'static str,
        /// The value.
        value: f32,
    },
    /// A row given to the writer does not come after the previous one.
    #[error("{path}: tick {tick} written after tick {previous} (ticks must increase)")]
    TickOrder {
        /// The file.
        path: PathBuf,
        /// The previous tick.
        previous: u64,
        /// The offending tick.
        tick: u64,
    },
}

/// Writes a history file row by row, flushing every N rows and on [`HistoryWriter::finish`]
/// (dropping the writer flushes too, ignoring errors, as `BufWriter` does).
#[derive(Debug)]
pub struct HistoryWriter {
    path: PathBuf,
    out: BufWriter<File>,
    flush_every_rows: usize,
    unflushed_rows: usize,
    rows_written: u64,
    last_tick: Option<u64>,
    line: String,
}

impl HistoryWriter {
    /// Creates (truncates) `path` and writes the header, flushing every
    /// [`DEFAULT_FLUSH_EVERY_ROWS`] rows.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        Self::create_with(path, DEFAULT_FLUSH_EVERY_ROWS)
    }

    /// As [`HistoryWriter::create`], flushing every `flush_every_rows` rows (0 or 1: every row).
    pub fn create_with(
        path: impl AsRef<Path>,
        flush_every_rows: usize,
    ) -> Result<Self, DatasetError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| DatasetError::Io {
            path: path.clone(),
            source,
        };
        let file = File::create(&path).map_err(io)?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{HISTORY_HEADER}").map_err(io)?;
        out.flush().map_err(io)?;
        Ok(Self {
            path,
            out,
            flush_every_rows: flush_every_rows.max(1),
            unflushed_rows: 0,
            rows_written: 0,
            last_tick: None,
            line: String::with_capacity(128),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rows written so far.
    pub fn rows_written(&self) -> u64 {
        self.rows_written
    }

    /// Appends `row`. Rejects non-finite features and a tick not greater than the previous one
    /// (the file is then unchanged).
    pub fn write_row(&mut self, row: &HistoryRow) -> Result<(), DatasetError> {
        if let Some((i, &value)) = row
            .features
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(DatasetError::NonFinite {
                path: self.path.clone(),
                tick: row.tick,
                column: COLUMNS[i + 1],
                value,
            });
        }
        if let Some(previous) = self.last_tick.filter(|&p| row.tick <= p) {
            return Err(DatasetError::TickOrder {
                path: self.path.clone(),
                previous,
                tick: row.tick,
            });
        }
        use std::fmt::Write as _;
        self.line.clear();
        // Writing to a String cannot fail.
        let _ = write!(self.line, "{}", row.tick);
        for v in row.features {
            let _ = write!(self.line, ",{v}");
        }
        self.line.push('\n');
        self.out
            .write_all(self.line.as_bytes())
            .map_err(|source| DatasetError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.last_tick = Some(row.tick);
        self.rows_written += 1;
        self.unflushed_rows += 1;
        if self.unflushed_rows >= self.flush_every_rows {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes buffered rows to the file.
    pub fn flush(&mut self) -> Result<(), DatasetError> {
        self.unflushed_rows = 0;
        self.out.flush().map_err(|source| DatasetError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Flushes and closes the file; returns the number of rows written.
    pub fn finish(mut self) -> Result<u64, DatasetError> {
        self.flush()?;
        Ok(self.rows_written)
    }
}

/// The content of a history file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HistoryFile {
    /// Every complete row, in file order.
    pub rows: Vec<HistoryRow>,
    /// Torn final rows skipped (0 or 1).
    pub torn_rows: usize,
}

/// Reads a history file, skipping a torn final row; see [`read_history_report`] to know whether
/// one was skipped.
pub fn read_history(path: impl AsRef<Path>) -> Result<Vec<HistoryRow>, DatasetError> {
    read_history_report(path).map(|file| file.rows)
}

/// Reads a history file: strict (header, 9 fields per row, finite numbers, strictly increasing
/// ticks), except that a final line without its `\n` is a torn row, skipped and counted.
pub fn read_history_report(path: impl AsRef<Path>) -> Result<HistoryFile, DatasetError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_history(path, &text)
}

fn parse_history(path: &Path, text: &str) -> Result<HistoryFile, DatasetError> {
    let mut lines: Vec<&str> = text.split('\n').collect();
    // After the last '\n' comes either nothing or a torn row.
    let tail = lines.pop().unwrap_or("");
    let header = lines.first().map(|l| l.trim_end_matches('\r'));
    if header != Some(HISTORY_HEADER) {
        return Err(DatasetError::Header {
            path: path.to_path_buf(),
            found: header.unwrap_or(tail).to_owned(),
        });
    }
    let mut rows = Vec::with_capacity(lines.len() - 1);
    for (index, line) in lines.iter().enumerate().skip(1) {
        let row = parse_row(line.trim_end_matches('\r')).map_err(|message| DatasetError::Row {
            path: path.to_path_buf(),
            line: index + 1,
            message,
        })?;
        if let Some(previous) = rows.last().map(|r: &HistoryRow| r.tick) {
            if row.tick <= previous {
                return Err(DatasetError::Row {
                    path: path.to_path_buf(),
                    line: index + 1,
                    message: format!(
                        "tick {} after tick {previous} (ticks must increase)",
                        row.tick
                    ),
                });
            }
        }
        rows.push(row);
    }
    Ok(HistoryFile {
        rows,
        torn_rows: usize::from(!tail.is_empty()),
    })
}

fn parse_row(line: &str) -> Result<HistoryRow, String> {
    let fields: Vec<&str> = line.split(',').collect();
    if fields.len() != COLUMNS.len() {
        return Err(format!(
            "expected {} fields, found {}",
            COLUMNS.len(),
            fields.len()
        ));
    }
    let tick = fields[0]
        .parse::<u64>()
        .map_err(|e| format!("column tick: {:?}: {e}", fields[0]))?;
    let mut features = [0f32; FEATURE_LEN];
    for (i, (slot, field)) in features.iter_mut().zip(&fields[1..]).enumerate() {
        let column = COLUMNS[i + 1];
        let value = field
            .parse::<f32>()
            .map_err(|e| format!("column {column}: {field:?}: {e}"))?;
        if !value.is_finite() {
            return Err(format!("column {column}: {field:?} is not finite"));
        }
        *slot = value;
    }
    Ok(HistoryRow { tick, features })
}

/// One LSTM training example.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Tick of the window's first row.
    pub start_tick: u64,
    /// `len` consecutive rows of features, oldest first.
    pub input: Vec<[f32; FEATURE_LEN]>,
    /// (self x, y, other x, y) of the tick after the window.
    pub target: [f32; TARGET_LEN],
}

/// Start indices `i` such that `rows[i..i + len]` plus the target row `rows[i + len]` are
/// `len + 1` consecutive ticks, ascending. Empty if `len` is 0.
pub fn window_starts(rows: &[HistoryRow], len: usize) -> Vec<usize> {
    let mut starts = Vec::new();
    if len == 0 {
        return starts;
    }
    // `run_start` = first index of the current run of consecutive ticks.
    let mut run_start = 0;
    for end in 0..rows.len() {
        if end > 0 && rows[end].tick != rows[end - 1].tick.wrapping_add(1) {
            run_start = end;
        }
        // rows[end] can be the target of the window starting at end − len.
        if end >= run_start + len {
            starts.push(end - len);
        }
    }
    starts
}

/// Every window of `len` consecutive ticks with the next tick's positions as target
/// (stride 1, never across a tick gap). See [`window_starts`] to avoid the copies.
pub fn windows(rows: &[HistoryRow], len: usize) -> Vec<Window> {
    window_starts(rows, len)
        .into_iter()
        .map(|i| Window {
            start_tick: rows[i].tick,
            input: rows[i..i + len].iter().map(|r| r.features).collect(),
            target: rows[i + len].target(),
        })
        .collect()
}

/// What the LSTM's (v, ω) inputs mean: the velocity observed at each row's tick (the paper) or
/// the velocity that follows each row's action (for action-aware Cr, [`crate::CrCredit`]).
/// Recorded in a model's safetensors metadata (`"inputs"`, absent = observed) and in its
/// `train-lstm` record.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LstmInputs {
    /// Row j's own measured (v, ω) ([`windows`]).
    #[default]
    Observed,
    /// Row j's (v, ω) replaced by row j+1's: the velocity after the action chosen at j
    /// ([`action_conditioned_windows`], [`condition_on_action`]).
    Action,
}

impl LstmInputs {
    /// Every kind.
    pub const ALL: [LstmInputs; 2] = [LstmInputs::Observed, LstmInputs::Action];

    /// The spelling of `--inputs` and of the model metadata: `"observed"` or `"action"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            LstmInputs::Observed => "observed",
            LstmInputs::Action => "action",
        }
    }

    /// The kind of a model file's `"inputs"` metadata (`None`, a file written before the
    /// variants existed: observed).
    pub fn from_metadata(value: Option<&str>) -> Result<Self, ParseLstmInputsError> {
        value.map_or(Ok(LstmInputs::Observed), str::parse)
    }
}

impl std::fmt::Display for LstmInputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no [`LstmInputs`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("unknown LSTM inputs {0:?} (expected \"observed\" or \"action\")")]
pub struct ParseLstmInputsError(pub String);

impl std::str::FromStr for LstmInputs {
    type Err = ParseLstmInputsError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LstmInputs::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| ParseLstmInputsError(s.to_owned()))
    }
}

/// Conditions an online window (rows t−len+1..t, oldest first) on the action a_t about to be
/// applied: every row but the last takes the next row's (v, ω) (the velocity measured after
/// that row's action), the last row takes the commanded `(v_mps, omega_radps)` of a_t (as
/// `f32`). The input of an [`LstmInputs::Action`] model.
///
/// In training ([`action_conditioned_windows`]) the last row gets the target row's *measured*
/// velocity, which the reflex layer may have overridden; online it is the *commanded* one, the
/// only one known before the action is applied.
pub fn condition_on_action(window: &mut [[f32; FEATURE_LEN]], v_mps: f64, omega_radps: f64) {
    let n = window.len();
    if n == 0 {
        return;
    }
    for j in 0..n - 1 {
        let (v, w) = (window[j + 1][0], window[j + 1][1]);
        window[j][0] = v;
        window[j][1] = w;
    }
    window[n - 1][0] = v_mps as f32;
    window[n - 1][1] = omega_radps as f32;
}

/// [`windows`] for an [`LstmInputs::Action`] model: the same windows and targets, with row j's
/// (v, ω) replaced by row j+1's (for the last row: the target row's, the measured velocity after
/// the window's last action; see [`condition_on_action`] for how that differs online).
pub fn action_conditioned_windows(rows: &[HistoryRow], len: usize) -> Vec<Window> {
    window_starts(rows, len)
        .into_iter()
        .map(|i| {
            let mut input: Vec<[f32; FEATURE_LEN]> =
                rows[i..i + len].iter().map(|r| r.features).collect();
            let next = &rows[i + len].features;
            condition_on_action(&mut input, f64::from(next[0]), f64::from(next[1]));
            Window {
                start_tick: rows[i].tick,
                input,
                target: rows[i + len].target(),
            }
        })
        .collect()
}

/// [`windows`] or [`action_conditioned_windows`], as `inputs` says.
pub fn windows_for(rows: &[HistoryRow], len: usize, inputs: LstmInputs) -> Vec<Window> {
    match inputs {
        LstmInputs::Observed => windows(rows, len),
        LstmInputs::Action => action_conditioned_windows(rows, len),
    }
}

#[cfg(test)]
mod tests;
