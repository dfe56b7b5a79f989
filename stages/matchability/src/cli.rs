//! `seachange matchability GRID.tif --out DIR`: the map of any bathymetry GeoTIFF.

use crate::MatchabilityError;
use crate::map::matchability_map;
use crate::metrics::Model;
use crate::output::write_map;
use crate::params::MatchabilityParams;
use crate::source::read_heights;
use crate::summary::{MapSummary, summarise_map};
use crate::window::DepthRaster;
use std::path::{Path, PathBuf};

/// What the quick look wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct QuickLook {
    /// The map written.
    pub path: PathBuf,
    /// Its key numbers.
    pub summary: MapSummary,
}

/// Score `grid` (band 1 heights) with `params` and residual σ `residual_sigma_m`, and write
/// `out_dir/matchability.tif` in the grid's CRS.
pub fn quick_look(
    grid: &Path,
    out_dir: &Path,
    params: &MatchabilityParams,
    residual_sigma_m: f64,
) -> Result<QuickLook, MatchabilityError> {
    params.check().map_err(MatchabilityError::Params)?;
    let src = read_heights(grid)?;
    let raster = DepthRaster {
        spec: src.meta.spec,
        depth_m: &src.heights_m,
    };
    let map = matchability_map(&raster, &Model::new(params, residual_sigma_m))?;
    std::fs::create_dir_all(out_dir).map_err(|source| MatchabilityError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let path = out_dir.join(seachange_core::layout::products::MATCHABILITY_TIF);
    let crs = grid.display().to_string();
    write_map(&path, &map, &crs, &src.meta.crs_wkt)?;
    Ok(QuickLook {
        path,
        summary: summarise_map(&map, residual_sigma_m),
    })
}
