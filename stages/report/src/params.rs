//! The `[report]` parameters: figure size, colour maps, hillshade, histogram bins, table
//! lengths, SVG output, each with its documented range.

use crate::ReportError;
use crate::colormap::COLORMAP_NAMES;
use seachange_core::params::{Allowed, check_typed};
use seachange_core::stage::ParamDoc;
use serde::{Deserialize, Serialize};

/// `[report]` parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportParams {
    /// Figure width, px (figures are laid out for printing at 16 cm width).
    pub figure_width_px: u32,
    /// Colour map of the bathymetry.
    pub bathymetry_colormap: String,
    /// Colour map of the consistency maps.
    pub consistency_colormap: String,
    /// Hillshade sun azimuth, degrees clockwise from north.
    pub hillshade_azimuth_deg: f64,
    /// Hillshade sun elevation, degrees.
    pub hillshade_altitude_deg: f64,
    /// Hillshade vertical exaggeration.
    pub hillshade_z_factor: f64,
    /// Bins of the consistency histograms.
    pub histogram_bins: usize,
    /// Longest submap / link / warning table shown (the rest is counted).
    pub max_table_rows: usize,
    /// Also write SVG versions of line figures.
    pub svg: bool,
}

impl Default for ReportParams {
    fn default() -> Self {
        ReportParams {
            figure_width_px: 1600,
            bathymetry_colormap: "viridis".into(),
            consistency_colormap: "cividis".into(),
            hillshade_azimuth_deg: 315.0,
            hillshade_altitude_deg: 45.0,
            hillshade_z_factor: 3.0,
            histogram_bins: 60,
            max_table_rows: 200,
            svg: true,
        }
    }
}

impl ReportParams {
    /// Check every value against its declared range (`DOCS`).
    pub fn check(&self) -> Result<(), ReportError> {
        check_typed(DOCS, self).map_err(ReportError::Params)
    }
}

pub(crate) const DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "figure_width_px",
        unit: "px",
        help: "Figure width; text is sized for printing at 16 cm (≥ 10 pt).",
        allowed: Allowed::count(400, 8000),
    },
    ParamDoc {
        key: "bathymetry_colormap",
        unit: "",
        help: "Colour map of the bathymetry maps: viridis, cividis or rdbu.",
        allowed: Allowed::OneOf(&COLORMAP_NAMES),
    },
    ParamDoc {
        key: "consistency_colormap",
        unit: "",
        help: "Colour map of the consistency maps: viridis, cividis or rdbu.",
        allowed: Allowed::OneOf(&COLORMAP_NAMES),
    },
    ParamDoc {
        key: "hillshade_azimuth_deg",
        unit: "deg",
        help: "Sun azimuth of the hillshade, clockwise from north.",
        allowed: Allowed::closed(0.0, 360.0),
    },
    ParamDoc {
        key: "hillshade_altitude_deg",
        unit: "deg",
        help: "Sun elevation of the hillshade above the horizon.",
        allowed: Allowed::positive(90.0),
    },
    ParamDoc {
        key: "hillshade_z_factor",
        unit: "",
        help: "Vertical exaggeration of the hillshade.",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "histogram_bins",
        unit: "",
        help: "Bins of the consistency histograms.",
        allowed: Allowed::count(1, 1000),
    },
    ParamDoc {
        key: "max_table_rows",
        unit: "",
        help: "Longest submap/link/warning table shown; the rest is counted.",
        allowed: Allowed::count(1, 1_000_000),
    },
    ParamDoc {
        key: "svg",
        unit: "",
        help: "Also write SVG versions of the line figures.",
        allowed: Allowed::Bool,
    },
];
