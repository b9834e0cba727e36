//! Every record Arena writes or reads, declared once.
//!
//! A run directory (`arena run`, `arena serve`, each stage of `arena paper`) holds
//! `summary.json` ([`RunSummary`]), `ticks.csv` ([`TickRow`]), `telemetry.csv`
//! ([`TelemetryRow`]), `segments.csv` ([`SegmentRow`]), `robot_<k>/agent.json`
//! ([`AgentRecord`]) and, in a run with several or fixed-length episodes, `episodes.csv`
//! ([`EpisodeRow`]); an `arena study` (or `arena paper`) directory adds `study.json`
//! ([`StudyPlan`]), `stages.json` ([`StagesFile`]) and, per LSTM, `<model>.json`
//! ([`LstmOutcome`]) beside `<model>.losses.csv` ([`EpochLoss`]); a study run through Slurm
//! adds, per stage, `slurm/seed_<s>/<stage>/job.json` ([`StageJob`]) and `state.json`
//! ([`StageState`]). Every writer (the server,
//! both agents' `train-lstm`, `arena study`) and every reader (`arena-report`, the tests) uses
//! these types.
//!
//! **Versioning.** Every JSON record carries `schema_version` ([`SCHEMA_VERSION`]); the CSV files
//! of a run directory are versioned by the `summary.json` beside them. A reader meeting another
//! version, a missing required field or a missing CSV column fails with a [`RecordError`] naming
//! the file and the field. Fields typed `Option` are optional; every other field is required.
//!
//! **The optimum segment** (docs/design.md §7) is decided by [`optimum_segment`] and nowhere else.

mod agent;
mod config;
mod csv;
mod error;
mod json;
mod lstm;
mod ready;
mod run;
mod study;

pub use agent::{redact_cfg_item, write_agent_record, AgentLanguage, AgentRecord, REDACTED};
pub use config::{
    config_toml, read_config, read_config_optional, RecordedConfig, Versions, CONFIG_FILE,
};
pub use csv::{
    read_csv, Body, CellError, Cells, CsvRecord, EpisodeEnd, EpisodeRow, Reflex, SegmentRow,
    TelemetryRow, TickRow, LOSSES_FILE_SUFFIX,
};
pub use error::RecordError;
pub use json::{
    command_line, parse_json, read_json, read_json_optional, relative_to, write_json_atomic,
    JsonRecord,
};
pub use lstm::{
    losses_csv_path, lstm_outcome_path, write_lstm_outcome, EpochLoss, LstmOutcome, LstmSettings,
};
pub use ready::ServeReady;
pub use run::{
    optimum_segment, EventTotals, Metrics, RobotCounters, RobotSegment, RunStatus, RunSummary,
    Segment, SelfIdScore, Window,
};
pub use study::{
    lstm_dir_name, Choice, StageJob, StageRecord, StageRunStatus, StageState, StageStatus,
    StagesFile, StudyPlan, VariantPlan,
};

/// Version of every record's schema. Bump it when a field is added, removed, renamed or changes
/// meaning; readers refuse records of another version.
pub const SCHEMA_VERSION: u32 = 3;
