//! The one error type of record readers and writers: it always names the file.

use std::path::PathBuf;

/// Why a record could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not the JSON of its record (serde names the missing or invalid field).
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the field's name.
        message: String,
    },
    /// The record's `schema_version` is missing or not the one this build reads.
    #[error(
        "{}: schema_version {}, this build reads schema_version {expected}",
        path.display(),
        found.map_or("missing".to_string(), |v| v.to_string())
    )]
    Version {
        /// The file.
        path: PathBuf,
        /// The version found, if any.
        found: Option<u64>,
        /// [`crate::SCHEMA_VERSION`].
        expected: u32,
    },
    /// A CSV file lacks a column of its record.
    #[error("{}: no `{column}` column in the header", path.display())]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// A CSV cell does not parse as its column's type.
    #[error("{}:{line}: column `{column}`: cannot parse {value:?}", path.display())]
    BadCell {
        /// The file.
        path: PathBuf,
        /// Line number (1-based; the header is line 1).
        line: usize,
        /// The column.
        column: &'static str,
        /// The cell's text.
        value: String,
    },
}

impl RecordError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RecordError::Io {
            path: path.into(),
            source,
        }
    }
}
