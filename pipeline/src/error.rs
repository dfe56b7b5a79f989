//! Engine errors.

use seachange_core::CoreError;
use seachange_core::config::ConfigError;
use seachange_core::stage::{NodeId, StageError};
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
    #[error("{} stage run(s) failed:\n{}", failures.len(), failure_lines(failures))]
    StagesFailed {
        /// Each failed node with its error message, in run-report order.
        failures: Vec<(NodeId, String)>,
    },
    /// Engine I/O (cache, publishing, provenance): exit code 1.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// Another seachange process holds the output folder.
    #[error(
        "{}: another seachange run is using this output folder; wait for it to finish",
        .0.display()
    )]
    Locked(PathBuf),
    /// The output folder cannot be written (checked before any work).
    #[error(
        "output folder {} is not writable ({}: {source}); choose another [output] dir or fix its permissions",
        dir.display(),
        path.display()
    )]
    NotWritable {
        /// The output folder.
        dir: PathBuf,
        /// The file or folder that could not be created or written.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An input file of a node cannot be stat'ed for its content hash.
    #[error("{}: cannot read input file: {source}", path.display())]
    InputFile {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The worker thread pool cannot be started.
    #[error("cannot start worker threads: {0}")]
    WorkerThreads(#[source] rayon::ThreadPoolBuildError),
}

/// `  node: message`, one line per failure.
fn failure_lines(failures: &[(NodeId, String)]) -> String {
    failures
        .iter()
        .map(|(id, e)| format!("  {id}: {e}"))
        .collect::<Vec<_>>()
        .join("\n")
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
