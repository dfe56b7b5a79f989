//! Hillshade of a bathymetry grid through GDAL's DEM processing (`gdaldem hillshade`: Horn's
//! 3 × 3 slope and aspect, illumination from `azimuth_deg` / `altitude_deg`), written as a
//! tiled, DEFLATE-compressed byte GeoTIFF (0 = no data, 1–255 shade) on the grid's lattice.
//!
//! Horn's gradient at a cell from its eight neighbours z₁…z₉ (row-major, z₅ the cell):
//! ∂z/∂x = ((z₃ + 2z₆ + z₉) − (z₁ + 2z₄ + z₇)) / 8Δ, ∂z/∂y likewise across rows; shade =
//! 255 · (sin(alt) cos(slope) + cos(alt) sin(slope) cos(az − aspect)), clamped at 1.

use crate::ExportError;
use crate::raster::{mem_dataset, write_then_rename};
use gdal::cpl::CslStringList;
use gdal::raster::processing::dem::{HillshadeOptions, hillshade};
use seachange_core::grid::GridSpec;
use std::path::Path;

/// No-data stand-in for the elevation handed to GDAL (NaN is not a usable no-data value for
/// its DEM code).
const ELEVATION_NODATA: f32 = -1.0e30;

/// Illumination of a hillshade.
#[derive(Debug, Clone, Copy)]
pub struct Light {
    /// Azimuth of the light, degrees clockwise from north.
    pub azimuth_deg: f64,
    /// Altitude of the light above the horizon, degrees.
    pub altitude_deg: f64,
    /// Vertical exaggeration.
    pub z_factor: f64,
}

/// Write the hillshade of `elevation_m` (row 0 south, NaN = no data) to `path`.
pub fn write_hillshade(
    path: &Path,
    spec: &GridSpec,
    crs_wkt: &str,
    elevation_m: &[f32],
    light: &Light,
) -> Result<(), ExportError> {
    let shown = path.display().to_string();
    let ds = mem_dataset(spec, crs_wkt, &[elevation_m], ELEVATION_NODATA)
        .map_err(|e| ExportError::Input(format!("{shown}: {e}")))?;
    let mut extra = CslStringList::new();
    for o in ["COMPRESS=DEFLATE", "TILED=YES", "ZLEVEL=6"] {
        extra
            .add_string("-co")
            .and_then(|()| extra.add_string(o))
            .map_err(ExportError::gdal("hillshade options"))?;
    }
    let mut opts = HillshadeOptions::new();
    opts.with_azimuth(light.azimuth_deg)
        .with_altitude(light.altitude_deg)
        .with_z_factor(light.z_factor)
        .with_compute_edges(true)
        .with_output_format("GTiff")
        .with_additional_options(extra);
    write_then_rename(path, |tmp| {
        let out =
            hillshade(&ds, tmp, &opts).map_err(ExportError::gdal(format!("{shown}: hillshade")))?;
        out.close()
            .map_err(ExportError::gdal(format!("{shown}: closing")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slope_facing_the_light_is_brighter_than_one_facing_away_and_gaps_stay_gaps() {
        let d = tempfile::tempdir().unwrap();
        let spec = GridSpec {
            north0_m: 3_044_000.0,
            east0_m: 452_000.0,
            cell_m: 1.0,
            rows: 20,
            cols: 20,
        };
        // A ridge along north–south: west flank rises eastwards, east flank falls.
        let mut z: Vec<f32> = (0..spec.len())
            .map(|i| {
                let c = (i % 20) as f32;
                -1300.0 + 5.0 - (c - 10.0).abs() * 0.5
            })
            .collect();
        z[5 * 20 + 15] = f32::NAN;
        let srs = gdal::spatial_ref::SpatialRef::from_epsg(32615).unwrap();
        let p = d.path().join("hs.tif");
        let light = Light {
            azimuth_deg: 270.0,
            altitude_deg: 45.0,
            z_factor: 1.0,
        };
        write_hillshade(&p, &spec, &srs.to_wkt().unwrap(), &z, &light).unwrap();
        let ds = gdal::Dataset::open(&p).unwrap();
        let b = ds.rasterband(1).unwrap();
        let v = b.read_as::<u8>((0, 0), (20, 20), (20, 20), None).unwrap();
        // File row 10 (north-up) is grid row 9; light from the west lights the west flank.
        let row = &v.data()[10 * 20..11 * 20];
        assert!(
            row[5] > row[15],
            "west flank {} vs east flank {}",
            row[5],
            row[15]
        );
        // Grid row 5 col 15 → file row 14.
        assert_eq!(v.data()[14 * 20 + 15], 0, "a gap is no data");
        assert_eq!(b.no_data_value(), Some(0.0));
    }
}
