//! Engine errors.

use seachange_core::CoreError;
use seachange_core::config::ConfigError;

/// Errors from planning or running a pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The config (or something it names) is wrong: exit code 2.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// One or more stages failed: exit code 1.
    #[error("{failed} stage run(s) failed:\n{details}")]
    StagesFailed {
        /// Number of failed nodes.
        failed: usize,
        /// One line per failure.
        details: String,
    },
    /// Engine I/O (cache, publishing, provenance): exit code 1.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// Another seachange process holds the output folder.
    #[error("{0}: another seachange run is using this output folder; wait for it to finish")]
    Locked(String),
    /// The output folder cannot be written (checked before any work).
    #[error(
        "output folder {dir} is not writable ({detail}); choose another [output] dir or fix its permissions"
    )]
    NotWritable {
        /// The output folder.
        dir: String,
        /// The failing operation.
        detail: String,
    },
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

impl PipelineError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            PipelineError::Config(_) => 2,
            _ => 1,
        }
    }
}
