//! BAG (Bathymetric Attributed Grid, ONS/IHO format 1.6) through GDAL's BAG driver: band 1
//! elevation (m, positive up), band 2 uncertainty (m, 1-σ), nodata 1 000 000 as BAG requires;
//! the CRS as WKT and the metadata (site, session, method, software, survey date, datum note)
//! through the driver's metadata template variables.
//!
//! The file is made from an in-memory copy with `CreateCopy` under a temporary name and renamed
//! into place. libhdf5 stamps object modification times into the file, so two writes of the same
//! surface have the same bands and metadata but not the same bytes.

use crate::ExportError;
use crate::raster::{mem_dataset, write_then_rename};
use gdal::DriverManager;
use gdal::raster::RasterCreationOptions;
use seachange_core::grid::GridSpec;
use std::path::Path;

/// BAG's no-data value.
pub const BAG_NODATA: f64 = 1.0e6;

/// What the BAG's metadata says about the surface.
#[derive(Debug, Clone)]
pub struct BagMetadata {
    /// Abstract: site, session or epoch, navigation method.
    pub abstract_text: String,
    /// Processing step: software and version, method.
    pub process_step: String,
    /// Survey date `YYYY-MM-DD` and date-time `YYYY-MM-DDThh:mm:ssZ` (first ping, UTC).
    pub date: (String, String),
}

/// Write elevation and uncertainty (row 0 south, NaN = no data) on `spec` in `crs_wkt`.
pub fn write_bag(
    path: &Path,
    spec: &GridSpec,
    crs_wkt: &str,
    elevation_m: &[f32],
    uncertainty_m: &[f32],
    meta: &BagMetadata,
) -> Result<(), ExportError> {
    let shown = path.display().to_string();
    let ds = mem_dataset(
        spec,
        crs_wkt,
        &[elevation_m, uncertainty_m],
        BAG_NODATA as f32,
    )
    .map_err(|e| ExportError::Input(format!("{shown}: {e}")))?;
    let opts: RasterCreationOptions = [
        format!("VAR_ABSTRACT={}", meta.abstract_text),
        format!("VAR_PROCESS_STEP_DESCRIPTION={}", meta.process_step),
        format!("VAR_DATE={}", meta.date.0),
        format!("VAR_DATETIME={}", meta.date.1),
        "VAR_INDIVIDUAL_NAME=seachange".to_string(),
        "VAR_ORGANISATION_NAME=seachange".to_string(),
        "VAR_POSITION_NAME=processing software".to_string(),
        "VAR_VERTICAL_UNCERT_CODE=productUncert".to_string(),
        "COMPRESS=DEFLATE".to_string(),
        "ZLEVEL=6".to_string(),
    ]
    .iter()
    .map(String::as_str)
    .collect();
    let bag = DriverManager::get_driver_by_name("BAG")
        .map_err(ExportError::gdal("BAG driver (GDAL built without HDF5?)"))?;
    write_then_rename(path, |tmp| {
        let mut out = ds
            .create_copy(&bag, tmp, &opts)
            .map_err(ExportError::gdal(format!("{shown}: writing the BAG")))?;
        out.flush_cache()
            .map_err(ExportError::gdal(format!("{shown}: flushing")))?;
        out.close()
            .map_err(ExportError::gdal(format!("{shown}: closing")))
    })
}

/// What a BAG holds, as bytes: both bands (f32, little-endian, file order) then the metadata
/// XML. Two BAGs of the same surface give the same content even though libhdf5's object times
/// make their files differ; reproducibility checks compare this.
pub fn bag_content(path: &Path) -> Result<Vec<u8>, ExportError> {
    use gdal::Metadata;
    let shown = path.display().to_string();
    let ds = gdal::Dataset::open(path).map_err(ExportError::gdal(format!("opening {shown}")))?;
    let (cols, rows) = ds.raster_size();
    let mut out = Vec::new();
    for i in 1..=2 {
        let band = ds
            .rasterband(i)
            .map_err(ExportError::gdal(format!("{shown}: band {i}")))?;
        let v = band
            .read_as::<f32>((0, 0), (cols, rows), (cols, rows), None)
            .map_err(ExportError::gdal(format!("{shown}: reading band {i}")))?;
        for x in v.data() {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out.extend(
        ds.metadata_domain("xml:BAG")
            .unwrap_or_default()
            .join("")
            .bytes(),
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gdal::spatial_ref::SpatialRef;

    fn utm15() -> String {
        SpatialRef::from_epsg(32615).unwrap().to_wkt().unwrap()
    }

    #[test]
    fn reopens_with_crs_bands_nodata_and_is_deterministic() {
        let d = tempfile::tempdir().unwrap();
        let spec = GridSpec {
            north0_m: 3_044_000.0,
            east0_m: 452_000.0,
            cell_m: 0.5,
            rows: 3,
            cols: 4,
        };
        let elev: Vec<f32> = (0..12).map(|i| -1300.0 + i as f32 * 0.1).collect();
        let mut unc = vec![0.05f32; 12];
        unc[5] = f32::NAN;
        let mut elev_gap = elev.clone();
        elev_gap[5] = f32::NAN;
        let meta = BagMetadata {
            abstract_text: "test site, session pre, method slam".into(),
            process_step: "seachange test".into(),
            date: ("2026-12-17".into(), "2026-12-17T10:00:00Z".into()),
        };
        let a = d.path().join("a.bag");
        write_bag(&a, &spec, &utm15(), &elev_gap, &unc, &meta).unwrap();
        let ds = gdal::Dataset::open(&a).unwrap();
        assert_eq!(ds.driver().short_name(), "BAG");
        assert_eq!(ds.raster_size(), (4, 3));
        assert!(ds.raster_count() >= 2);
        let srs = ds.spatial_ref().unwrap();
        let wkt = srs.to_wkt().unwrap();
        assert!(
            wkt.contains("UTM zone 15N") && wkt.contains("WGS 84"),
            "{wkt}"
        );
        let gt = ds.geo_transform().unwrap();
        assert!((gt[0] - 452_000.0).abs() < 1e-6 && (gt[3] - 3_044_001.5).abs() < 1e-6);
        let b1 = ds.rasterband(1).unwrap();
        assert_eq!(b1.no_data_value(), Some(BAG_NODATA));
        let v = b1.read_as::<f32>((0, 0), (4, 3), (4, 3), None).unwrap();
        // North-up: the file's first row is the grid's last (north) row.
        assert!((v.data()[0] - elev[8]).abs() < 1e-4);
        assert_eq!(v.data()[4 + 1], BAG_NODATA as f32, "row 1 col 1 is the gap");
        let b2 = ds.rasterband(2).unwrap();
        let u = b2.read_as::<f32>((0, 0), (4, 3), (4, 3), None).unwrap();
        assert!((u.data()[0] - 0.05).abs() < 1e-6);
        drop(ds);
        // Across a second boundary the bytes differ (libhdf5 stamps object times), the content
        // does not: bands and the BAG metadata XML.
        std::thread::sleep(std::time::Duration::from_millis(1100));
        let b = d.path().join("b.bag");
        write_bag(&b, &spec, &utm15(), &elev_gap, &unc, &meta).unwrap();
        assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert_eq!(bag_content(&a).unwrap(), bag_content(&b).unwrap());
        let xml = String::from_utf8_lossy(&bag_content(&a).unwrap()).into_owned();
        assert!(xml.contains("2026-12-17") && xml.contains("test site, session pre"));
    }
}
