//! The error type of survey ingest. Every variant names the file and, where it applies, the
//! line (CSV, 1-based physical line), the row (Parquet, 1-based) and the column, and says what
//! to fix.

use seachange_core::CoreError;
use seachange_core::config::ConfigError;
use std::path::PathBuf;

/// Errors raised while reading, validating, writing or georeferencing survey data.
#[derive(Debug, thiserror::Error)]
pub enum SurveyError {
    /// An I/O operation failed on a named file.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A required file of the bundle is missing.
    #[error("{file}: required file is missing; {hint} (see docs/bundle-format.md)")]
    MissingFile {
        /// The missing file.
        file: PathBuf,
        /// What it should hold.
        hint: String,
    },
    /// A required column is not in the header.
    #[error(
        "{}{}: missing required column `{column}` (the header has: {found}); column names are case-sensitive, order does not matter",
        file.display(),
        line.map(|l| format!(":{l}")).unwrap_or_default()
    )]
    MissingColumn {
        /// The file.
        file: PathBuf,
        /// 1-based line of the header (CSV), `None` for Parquet.
        line: Option<u64>,
        /// The missing column.
        column: String,
        /// The columns the header does have.
        found: String,
    },
    /// A bad value in a CSV file: unparsable or impossible.
    #[error("{file}:{line}: column `{column}`: {message}")]
    Value {
        /// The file.
        file: PathBuf,
        /// 1-based physical line.
        line: u64,
        /// The column.
        column: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A bad value in a Parquet file.
    #[error("{file}: row {row}: column `{column}`: {message}")]
    RowValue {
        /// The file.
        file: PathBuf,
        /// 1-based row.
        row: u64,
        /// The column.
        column: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A problem with a file as a whole.
    #[error("{file}: {message}")]
    File {
        /// The file.
        file: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// session.toml is malformed (carries `file:line:column`).
    #[error(transparent)]
    Session(#[from] ConfigError),
    /// A core helper failed (artifact column files, JSON).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// Inputs passed to a function do not fit together (e.g. one pose per ping).
    #[error("{0}")]
    Invalid(String),
}

impl SurveyError {
    /// Shorthand for an I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        SurveyError::Io {
            path: path.into(),
            action,
            source,
        }
    }

    /// A whole-file problem.
    pub fn file(file: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        SurveyError::File {
            file: file.into(),
            message: message.into(),
        }
    }
}
