//! Budget zones: the user's GeoJSON polygons ([`seachange_core::zones`]) in the site CRS
//! (WGS84 files are transformed, [`seachange_grid::site_zones`]).

use crate::error::ChangeError;
pub use seachange_core::zones::Zone;
use std::path::Path;

/// Read a zones file into the site CRS `site_crs`.
pub fn read_zones(path: &Path, site_crs: &str) -> Result<Vec<Zone>, ChangeError> {
    let shown = path.display().to_string();
    seachange_grid::site_zones::read_site_zones(path, site_crs).map_err(|e| {
        let m = e.to_string();
        ChangeError::Zones {
            message: m
                .strip_prefix(&format!("{shown}: "))
                .map_or(m.clone(), str::to_string),
            path: shown.clone(),
        }
    })
}
