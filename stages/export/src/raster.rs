//! In-memory GDAL datasets from seachange grids (row 0 south, NaN = no data), north-up, and
//! the write-to-temporary-then-rename step every product uses.

use crate::ExportError;
use gdal::raster::Buffer;
use gdal::spatial_ref::SpatialRef;
use gdal::{Dataset, DriverManager};
use seachange_core::grid::GridSpec;
use std::path::{Path, PathBuf};

/// A float32 MEM dataset of `bands` on `spec` in `crs_wkt`; NaN written as `nodata`, which is
/// set as every band's no-data value.
pub fn mem_dataset(
    spec: &GridSpec,
    crs_wkt: &str,
    bands: &[&[f32]],
    nodata: f32,
) -> Result<Dataset, ExportError> {
    if bands.iter().any(|b| b.len() != spec.len()) {
        return Err(ExportError::Input(format!(
            "a band does not have the {} × {} values of its grid",
            spec.rows, spec.cols
        )));
    }
    let mem = DriverManager::get_driver_by_name("MEM").map_err(ExportError::gdal("MEM driver"))?;
    let mut ds = mem
        .create_with_band_type::<f32, _>("", spec.cols, spec.rows, bands.len())
        .map_err(ExportError::gdal("in-memory raster"))?;
    let srs = SpatialRef::from_wkt(crs_wkt).map_err(ExportError::gdal("the grid's CRS"))?;
    ds.set_spatial_ref(&srs).map_err(ExportError::gdal("CRS"))?;
    let top = spec.north0_m + spec.rows as f64 * spec.cell_m;
    ds.set_geo_transform(&[spec.east0_m, spec.cell_m, 0.0, top, 0.0, -spec.cell_m])
        .map_err(ExportError::gdal("geotransform"))?;
    for (i, data) in bands.iter().enumerate() {
        let mut band = ds
            .rasterband(i + 1)
            .map_err(ExportError::gdal(format!("band {}", i + 1)))?;
        band.set_no_data_value(Some(f64::from(nodata)))
            .map_err(ExportError::gdal("nodata"))?;
        let mut north_up = Vec::with_capacity(spec.len());
        for r in (0..spec.rows).rev() {
            north_up.extend(
                data[r * spec.cols..(r + 1) * spec.cols]
                    .iter()
                    .map(|&v| if v.is_finite() { v } else { nodata }),
            );
        }
        let mut buf = Buffer::new((spec.cols, spec.rows), north_up);
        band.write((0, 0), (spec.cols, spec.rows), &mut buf)
            .map_err(ExportError::gdal(format!("writing band {}", i + 1)))?;
    }
    Ok(ds)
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
