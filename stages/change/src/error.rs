//! Errors of change detection.

/// What can go wrong while differencing two sessions.
#[derive(Debug, thiserror::Error)]
pub enum ChangeError {
    /// An upstream grid is missing, unreadable or does not fit the other.
    #[error("change {pair}, {method}: {message}")]
    Input {
        /// The pair scope `<from>__<to>`.
        pair: String,
        /// The navigation method.
        method: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// An upstream grid is missing or unreadable (the method is skipped).
    #[error("change {pair}, {method}: a grid is missing or unreadable ({message}); skipped")]
    Missing {
        /// The pair scope `<from>__<to>`.
        pair: String,
        /// The navigation method.
        method: String,
        /// What is wrong.
        message: String,
    },
    /// A zone file does not parse.
    #[error("zones file {path}: {message}")]
    Zones {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Writing an output failed.
    #[error(transparent)]
    Grid(#[from] seachange_grid::GridError),
    /// Writing an output failed.
    #[error(transparent)]
    Core(#[from] seachange_core::CoreError),
    /// The common grid's arrays would need more memory than the budget.
    #[error("change {pair}, {method}: {source}")]
    Memory {
        /// The pair scope `<from>__<to>`.
        pair: String,
        /// The navigation method.
        method: String,
        /// The budget check.
        #[source]
        source: seachange_core::memory::MemoryError,
    },
}
