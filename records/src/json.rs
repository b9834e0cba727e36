//! JSON records: versioned reading and atomic writing.

use std::fs;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::{RecordError, SCHEMA_VERSION};

/// A record stored as one JSON object with a `schema_version` field.
pub trait JsonRecord: Serialize + DeserializeOwned {}

/// Reads the record at `path`: the file must exist, carry `schema_version` =
/// [`SCHEMA_VERSION`] and have every required field.
pub fn read_json<T: JsonRecord>(path: &Path) -> Result<T, RecordError> {
    let text = fs::read_to_string(path).map_err(|e| RecordError::io(path, e))?;
    parse_json(path, &text)
}

/// As [`read_json`], but a missing file is `Ok(None)` (a run in progress, a stage not run).
pub fn read_json_optional<T: JsonRecord>(path: &Path) -> Result<Option<T>, RecordError> {
    match fs::read_to_string(path) {
        Ok(text) => parse_json(path, &text).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(RecordError::io(path, e)),
    }
}

fn parse_json<T: JsonRecord>(path: &Path, text: &str) -> Result<T, RecordError> {
    let invalid = |e: serde_json::Error| RecordError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let value: serde_json::Value = serde_json::from_str(text).map_err(invalid)?;
    let found = value.get("schema_version").map(|v| v.as_u64());
    match found {
        Some(Some(v)) if v == u64::from(SCHEMA_VERSION) => {}
        other => {
            return Err(RecordError::Version {
                path: path.to_path_buf(),
                found: other.flatten(),
                expected: SCHEMA_VERSION,
            })
        }
    }
    serde_json::from_value(value).map_err(invalid)
}

/// Writes `value` as pretty JSON to `path` through a temporary file and a rename, so a reader
/// (or a crash) never sees half a file.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), RecordError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(value).map_err(|e| RecordError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    })? + "\n";
    fs::write(&tmp, text).map_err(|e| RecordError::io(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))
}
