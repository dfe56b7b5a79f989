//! Engine errors.

use seachange_core::CoreError;
use seachange_core::config::ConfigError;
use seachange_core::stage::StageError;
use std::path::PathBuf;

/// Why one node failed. The run goes on with the nodes that do not depend on it; the message is
/// printed, recorded in provenance.json and returned in [`PipelineError::StagesFailed`].
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The stage returned an error.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// The stage panicked (a bug: please report it with the message).
    #[error("panicked: {0}")]
    Panicked(String),
    /// The stage asked to publish a file it did not write (a bug in the stage).
    #[error("asked to publish `{0}`, which it did not write")]
    NotWritten(String),
    /// Listing, hashing or writing the artifact's files.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// Creating or moving the artifact folder.
    #[error("{}: {what}: {source}", path.display())]
    Io {
        /// The folder.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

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
