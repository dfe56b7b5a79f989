//! A bathymetry GeoTIFF as the map's input: band 1 (elevation or depth: every metric is blind
//! to the sign of z) on its own lattice, with its CRS.

use crate::MatchabilityError;
use seachange_grid::{RasterBands, read_geotiff};
use std::path::Path;

/// The heights of a GeoTIFF's band 1 and what georeferences them.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightRaster {
    /// The file's lattice, CRS and band descriptions (bands emptied).
    pub meta: RasterBands,
    /// Band 1, row 0 south, NaN = no data, m.
    pub heights_m: Vec<f32>,
}

/// Read band 1 of the GeoTIFF at `path`.
pub fn read_heights(path: &Path) -> Result<HeightRaster, MatchabilityError> {
    let mut meta = read_geotiff(path)?;
    if meta.bands.is_empty() {
        return Err(MatchabilityError::Input(format!(
            "{}: the GeoTIFF has no band",
            path.display()
        )));
    }
    let heights_m = meta.bands.swap_remove(0);
    meta.bands.clear();
    Ok(HeightRaster { meta, heights_m })
}
