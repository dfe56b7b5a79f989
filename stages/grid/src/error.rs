//! Errors of the gridding crate.

use std::path::PathBuf;

/// Everything that can go wrong while gridding or exporting.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The site CRS could not be parsed or transformed to.
    #[error(
        "site CRS `{crs}`: {message} (set [site] crs to a projected CRS such as \"EPSG:32615\")"
    )]
    Crs {
        /// The CRS definition given.
        crs: String,
        /// What failed.
        message: String,
    },
    /// The affine NED → projected map does not reproduce the exact transform well enough.
    #[error(
        "the affine map from the site NED frame to `{crs}` misfits by {residual_m:.6} m (limit {limit_m} m) over the extent {extent_m:?} (north/east min/max, m): the site is too large for one affine map; split it or use a CRS centred on the site"
    )]
    FitResidual {
        /// The CRS definition.
        crs: String,
        /// Largest misfit found, m.
        residual_m: f64,
        /// The limit, m.
        limit_m: f64,
        /// [min_n, min_e, max_n, max_e], m.
        extent_m: [f64; 4],
    },
    /// A GDAL call failed.
    #[error("GDAL {context}: {source}")]
    Gdal {
        /// What we were doing (includes the file).
        context: String,
        /// The GDAL error.
        #[source]
        source: gdal::errors::GdalError,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Writing a LAS/LAZ point cloud failed.
    #[error("{path}: LAS: {source}")]
    Las {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: Box<las::Error>,
    },
    /// The input does not fit (lengths, sizes, parameters).
    #[error("{0}")]
    Input(String),
    /// The grid would need more memory than the budget.
    #[error(transparent)]
    Memory(#[from] seachange_core::memory::MemoryError),
}

impl GridError {
    pub(crate) fn gdal(context: impl Into<String>) -> impl FnOnce(gdal::errors::GdalError) -> Self {
        let context = context.into();
        move |source| GridError::Gdal { context, source }
    }
}
