//! In-memory GDAL datasets of seachange grids in a CRS given as WKT, and the
//! write-to-temporary-then-rename step every product uses.

use crate::ExportError;
use gdal::Dataset;
use gdal::spatial_ref::SpatialRef;
use seachange_core::grid::GridSpec;
use std::path::Path;

/// A float32 in-memory dataset of `bands` (row 0 south) on `spec` in `crs_wkt`, NaN written as
/// `nodata` ([`seachange_grid::mem_dataset`], which the GeoTIFF writer uses too).
pub fn mem_dataset(
    spec: &GridSpec,
    crs_wkt: &str,
    bands: &[&[f32]],
    nodata: f32,
) -> Result<Dataset, ExportError> {
    let srs = SpatialRef::from_wkt(crs_wkt).map_err(ExportError::gdal("the grid's CRS"))?;
    Ok(seachange_grid::mem_dataset(spec, &srs, bands, nodata)?)
}

/// Run `write` on a temporary sibling of `path`, then rename it into place; on failure the
/// temporary is removed and nothing appears under `path` (core's `write_via_temp`).
pub fn write_then_rename(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), ExportError>,
) -> Result<(), ExportError> {
    seachange_core::atomic::write_via_temp(path, write, |source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    })
}
