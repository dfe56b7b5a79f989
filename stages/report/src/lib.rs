//! HTML report and figures (site scope): per session, hillshaded bathymetry under each
//! navigation method on a common colour scale, self-consistency maps and histograms, the
//! trajectory with submaps and the SLAM factor graph, navigation 1-σ along the track and the
//! vertical corrections applied; tables of sessions, soundings, submaps, links, consistency
//! statistics, data-quality warnings and provenance. The page is self-contained (inline CSS,
//! relative image paths, no scripts, no network) and byte-deterministic.
//!
//! # Figures and their maths
//! * **Hillshade** ([`hillshade`]): Horn (1981) 3×3 gradients (z_x east, z_y north) of the
//!   elevation grid; Lambertian shade `max(0, n·s)` with normal `n = (−z_x, −z_y, 1)/‖·‖`
//!   and sun `s = (sin A cos E, cos A cos E, sin E)` (A azimuth clockwise from north, default
//!   315°; E elevation, default 45°). The colour of the elevation is multiplied by
//!   `0.45 + 0.55·shade/sin E` so that flat ground keeps exactly its colour-bar colour.
//! * **Colour maps** ([`colormap`]): viridis / cividis (perceptually uniform, monotone
//!   lightness) for magnitudes, ColorBrewer RdBu (diverging, white at 0) for signed values,
//!   interpolated linearly in sRGB between published anchor colours.
//! * **Common scales**: all methods of a session share the elevation range [q₀.₀₂, q₀.₉₈] of
//!   the union of their cells, and the consistency maps share [0, q₀.₉₈].
//! * **Consistency statistics** are recomputed from the GeoTIFF cells: median, RMS
//!   `sqrt(mean(v²))`, p95 (linear-interpolated quantile), max.
//! * **Print size** ([`font::pt`]): figures are sized for 16 cm width; text ≥ 10 pt there.
//! * Navigation 1-σ: horizontal `sqrt(σ_N² + σ_E²)` (solid) and vertical σ_D (dashed), log y.

mod build_report;
pub mod changes;
mod charts;
pub mod colormap;
pub(crate) mod dropouts;
pub(crate) mod epochs;
mod figures;
pub mod font;
mod gridview;
pub mod hillshade;
pub mod html;
mod inputs;
mod map;
pub(crate) mod matchability;
mod merge_section;
pub mod navigation_accuracy;
mod navigation_charts;
mod notes;
mod overview_section;
mod params;
mod provenance_section;
mod session_data;
mod session_section;
mod slam_tables;
mod stage;
mod subtle;
mod trajectory_section;
mod truth_section;
mod warnings_section;

pub use charts::{Series, XyChart, histogram_outline, palette, render_chart};
pub use colormap::Colormap;
pub use gridview::{GridView, quantile};
pub use inputs::{Corrections, CsvTable, display_cell, fmt_num};
pub use map::{MapStyle, Overlay, render_map_png, render_map_png_with};
pub use navigation_accuracy::{
    MethodAccuracy, NAVIGATION_ACCURACY_FILE, NavigationAccuracy, SessionAccuracy,
};
pub use params::ReportParams;
pub use stage::ReportStage;

use std::path::PathBuf;

/// Errors of the report crate.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File I/O.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// GDAL could not read a raster.
    #[error("{path}: GDAL: {message}")]
    Gdal {
        /// File.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Content not as the output contract says.
    #[error("{path}: {message}")]
    Data {
        /// File.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Drawing a figure failed.
    #[error("drawing {figure}: {message}")]
    Draw {
        /// Figure file.
        figure: PathBuf,
        /// What failed.
        message: String,
    },
    /// Bad `[report]` parameters.
    #[error("invalid [report] parameters: {0}")]
    Params(String),
}
