//! Errors of the matchability crate.

use std::path::PathBuf;

/// What can go wrong computing or writing a matchability map.
#[derive(Debug, thiserror::Error)]
pub enum MatchabilityError {
    /// Parameters out of range or inconsistent.
    #[error("invalid matchability parameters: {0}")]
    Params(String),
    /// The input raster or table cannot be used.
    #[error("{0}")]
    Input(String),
    /// Reading or writing a GeoTIFF failed.
    #[error(transparent)]
    Grid(#[from] seachange_grid::GridError),
    /// A core helper failed.
    #[error(transparent)]
    Core(#[from] seachange_core::CoreError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}
