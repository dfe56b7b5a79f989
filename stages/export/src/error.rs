//! Export errors.

use std::path::PathBuf;

/// What went wrong writing a product.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A GDAL call failed.
    #[error("{context}: {source}")]
    Gdal {
        /// What was being done, with the file.
        context: String,
        /// GDAL's error.
        source: gdal::errors::GdalError,
    },
    /// Reading an input grid failed.
    #[error(transparent)]
    Grid(#[from] seachange_grid::GridError),
    /// File system.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The input cannot be exported as asked.
    #[error("{0}")]
    Input(String),
}

impl ExportError {
    /// A closure mapping a GDAL error to [`ExportError::Gdal`] with context.
    pub fn gdal(context: impl Into<String>) -> impl FnOnce(gdal::errors::GdalError) -> ExportError {
        let context = context.into();
        move |source| ExportError::Gdal { context, source }
    }
}
