//! In-memory GDAL datasets of seachange grids in a CRS given as WKT, and the
//! write-to-temporary-then-rename step every product uses.

use crate::ExportError;
use gdal::Dataset;
use gdal::spatial_ref::SpatialRef;
use seachange_core::grid::GridSpec;
use std::path::{Path, PathBuf};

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

/// A temporary sibling of `path` that keeps its extension (drivers pick formats by it).
pub fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "product".into());
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Run `write` on a temporary sibling of `path`, then rename it into place; on failure the
/// temporary is removed and nothing appears under `path`.
pub fn write_then_rename(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), ExportError>,
) -> Result<(), ExportError> {
    let tmp = temp_sibling(path);
    let _ = std::fs::remove_file(&tmp);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        ExportError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}
