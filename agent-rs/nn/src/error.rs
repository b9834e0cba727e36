//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in `arena-nn`.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A model file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A model file lacks a tensor or has one of the wrong shape.
    #[error("{path}: {message}")]
    BadModelFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Arguments that cannot work together (empty data, mismatched lengths, bad config).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// `Result` with [`NnError`].
pub type Result<T> = std::result::Result<T, NnError>;
