//! `[export]` parameters.

use seachange_core::params::Allowed;
use seachange_core::stage::ParamDoc;
use serde::{Deserialize, Serialize};

/// Which products to write and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExportParams {
    /// Write `bathymetry_<method>.bag` beside every bathymetry GeoTIFF.
    pub bag: bool,
    /// Write `hillshade_<method>.tif`.
    pub hillshade: bool,
    /// Write `contours_<method>.gpkg`.
    pub contours: bool,
    /// Contour interval, m.
    pub contour_interval_m: f64,
    /// Write `trajectory_<method>.gpkg` per session.
    pub trajectories: bool,
    /// Write the registration links as GeoPackage lines (slam per session, merge).
    pub links: bool,
    /// Write `site.qgs`.
    pub qgis_project: bool,
    /// Hillshade light azimuth, degrees clockwise from north.
    pub hillshade_azimuth_deg: f64,
    /// Hillshade light altitude above the horizon, degrees.
    pub hillshade_altitude_deg: f64,
    /// Hillshade vertical exaggeration.
    pub hillshade_z_factor: f64,
}

impl Default for ExportParams {
    fn default() -> Self {
        ExportParams {
            bag: true,
            hillshade: true,
            contours: true,
            contour_interval_m: 0.25,
            trajectories: true,
            links: true,
            qgis_project: true,
            hillshade_azimuth_deg: 315.0,
            hillshade_altitude_deg: 45.0,
            hillshade_z_factor: 1.0,
        }
    }
}

/// Documentation and allowed range of every `[export]` key.
pub const PARAM_DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "bag",
        unit: "",
        help: "Write bathymetry_<method>.bag (BAG 1.6: elevation + uncertainty, CRS, metadata) beside every bathymetry GeoTIFF.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "hillshade",
        unit: "",
        help: "Write hillshade_<method>.tif (GDAL hillshade, byte, 0 = no data).",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "contours",
        unit: "",
        help: "Write contours_<method>.gpkg (marching squares on the cell centres, never across gaps).",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "contour_interval_m",
        unit: "m",
        help: "Contour interval; levels are its multiples.",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "trajectories",
        unit: "",
        help: "Write sessions/<s>/trajectory_<method>.gpkg, the vehicle track of every navigation method in the site CRS.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "links",
        unit: "",
        help: "Write the registration links as GeoPackage lines between submap origins (sessions/<s>/links_slam.gpkg from slam's links.csv; merge/links.gpkg and merge/submap_links.gpkg from the merge's) with their status and sigma.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "qgis_project",
        unit: "",
        help: "Write site.qgs, a QGIS project opening every product with a style (relative paths).",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "hillshade_azimuth_deg",
        unit: "deg",
        help: "Azimuth of the hillshade's light, clockwise from north.",
        allowed: Allowed::closed(0.0, 360.0),
    },
    ParamDoc {
        key: "hillshade_altitude_deg",
        unit: "deg",
        help: "Altitude of the hillshade's light above the horizon.",
        allowed: Allowed::closed(0.0, 90.0),
    },
    ParamDoc {
        key: "hillshade_z_factor",
        unit: "",
        help: "Vertical exaggeration of the hillshade.",
        allowed: Allowed::positive(1000.0),
    },
];
