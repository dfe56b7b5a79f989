//! Errors of the simulator and the evaluation library.

use std::path::PathBuf;

/// Everything that can go wrong while loading a scenario, simulating, or reading truth.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario TOML does not parse or violates a constraint.
    #[error("{file}: {message}")]
    Scenario {
        /// Scenario file (or `builtin:<name>`).
        file: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// No built-in scenario with that name and no such file.
    #[error("unknown scenario `{name}`: not a file and not a built-in (built-ins: {available})")]
    UnknownScenario {
        /// Requested name.
        name: String,
        /// Comma-separated built-in names.
        available: String,
    },
    /// The scenario has no session of that name.
    #[error("scenario `{scenario}` has no session `{session}` (sessions: {available})")]
    UnknownSession {
        /// Scenario name.
        scenario: String,
        /// Requested session.
        session: String,
        /// Comma-separated session names.
        available: String,
    },
    /// The simulation itself failed (e.g. the sonar sees no seafloor).
    #[error("session `{session}`: {message}")]
    Simulation {
        /// Session name.
        session: String,
        /// What happened.
        message: String,
    },
    /// A truth folder is missing a file or holds an invalid one.
    #[error("{path}: {message}")]
    Truth {
        /// Offending file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Evaluation input problem (no overlap with truth, empty estimate...).
    #[error("evaluate: {0}")]
    Evaluate(String),
    /// Core I/O and column-file errors.
    #[error(transparent)]
    Core(#[from] seachange_core::CoreError),
    /// Navigation table errors.
    #[error(transparent)]
    NavTable(#[from] seachange_core::navtable::NavTableError),
    /// Bundle writing/reading errors from the survey crate.
    #[error("bundle: {0}")]
    Bundle(String),
    /// Plain I/O with a path.
    #[error("{path}: {action}: {source}")]
    Io {
        /// Path involved.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
}

impl SimError {
    pub(crate) fn sim(session: &str, message: impl Into<String>) -> Self {
        SimError::Simulation {
            session: session.to_string(),
            message: message.into(),
        }
    }

    pub(crate) fn truth(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        SimError::Truth {
            path: path.into(),
            message: message.into(),
        }
    }
}
