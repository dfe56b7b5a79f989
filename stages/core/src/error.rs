//! Error type for the core crate.

use std::path::PathBuf;

/// Errors raised by core helpers. Each variant says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// An I/O operation failed on a named file.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// What was being done ("reading", "renaming into place", ...).
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A columnar artifact is malformed.
    #[error("{path}: not a valid seachange column file: {reason}")]
    Columns {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// JSON (de)serialisation failed.
    #[error("{path}: JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// An allocation sized by parameters or data would exceed the memory budget.
    #[error(transparent)]
    Memory(#[from] crate::memory::MemoryError),
}

impl CoreError {
    /// Shorthand for an I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        CoreError::Io {
            path: path.into(),
            action,
            source,
        }
    }
}
