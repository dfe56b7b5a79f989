//! Contour lines to a GeoPackage (OGC GPKG through GDAL): one `contours` layer of LineStrings in
//! the grid's CRS with an `elevation_m` attribute. GeoPackages record a "last change" time; it is
//! pinned (GDAL's `OGR_CURRENT_DATE`) so the same contours give the same bytes.

use crate::ExportError;
use crate::contours::Contour;
use crate::raster::write_then_rename;
use gdal::DriverManager;
use gdal::spatial_ref::SpatialRef;
use gdal::vector::{
    FieldDefn, Geometry, LayerAccess, LayerOptions, OGRFieldType, OGRwkbGeometryType,
};
use std::path::Path;

/// The timestamp written into every GeoPackage (a fixed value: outputs are reproducible).
pub const GPKG_TIMESTAMP: &str = "2000-01-01T00:00:00.000Z";

/// Write `lines` to `path` (a `.gpkg`).
pub fn write_contours(path: &Path, crs_wkt: &str, lines: &[Contour]) -> Result<(), ExportError> {
    let shown = path.display().to_string();
    gdal::config::set_config_option("OGR_CURRENT_DATE", GPKG_TIMESTAMP)
        .map_err(ExportError::gdal("pinning the GeoPackage timestamp"))?;
    let driver =
        DriverManager::get_driver_by_name("GPKG").map_err(ExportError::gdal("GPKG driver"))?;
    let srs = SpatialRef::from_wkt(crs_wkt).map_err(ExportError::gdal(format!("{shown}: CRS")))?;
    write_then_rename(path, |tmp| {
        let mut ds = driver
            .create_vector_only(tmp)
            .map_err(ExportError::gdal(format!("creating {shown}")))?;
        let mut tx = ds
            .start_transaction()
            .map_err(ExportError::gdal(format!("{shown}: transaction")))?;
        let layer = tx
            .create_layer(LayerOptions {
                name: "contours",
                srs: Some(&srs),
                ty: OGRwkbGeometryType::wkbLineString,
                options: None,
            })
            .map_err(ExportError::gdal(format!("{shown}: layer")))?;
        FieldDefn::new("elevation_m", OGRFieldType::OFTReal)
            .and_then(|f| f.add_to_layer(&layer))
            .map_err(ExportError::gdal(format!("{shown}: field")))?;
        let field = layer
            .defn()
            .field_index("elevation_m")
            .map_err(ExportError::gdal(format!("{shown}: field")))?;
        for l in lines {
            let mut g = Geometry::empty(OGRwkbGeometryType::wkbLineString)
                .map_err(ExportError::gdal(format!("{shown}: geometry")))?;
            for &p in &l.points {
                g.add_point_2d(p);
            }
            let mut f = gdal::vector::Feature::new(layer.defn())
                .map_err(ExportError::gdal(format!("{shown}: feature")))?;
            f.set_geometry(g)
                .and_then(|()| f.set_field_double(field, l.level_m))
                .and_then(|()| f.create(&layer))
                .map_err(ExportError::gdal(format!("{shown}: feature")))?;
        }
        tx.commit()
            .map_err(ExportError::gdal(format!("{shown}: commit")))?;
        ds.close()
            .map_err(ExportError::gdal(format!("{shown}: closing")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reopens_with_its_lines_and_levels_and_the_same_bytes_twice() {
        let d = tempfile::tempdir().unwrap();
        let wkt = SpatialRef::from_epsg(32615).unwrap().to_wkt().unwrap();
        let lines = vec![
            Contour {
                level_m: -1300.5,
                points: vec![(452_000.0, 3_044_000.0), (452_001.0, 3_044_000.5)],
            },
            Contour {
                level_m: -1300.0,
                points: vec![
                    (452_000.0, 3_044_001.0),
                    (452_002.0, 3_044_001.0),
                    (452_000.0, 3_044_001.0),
                ],
            },
        ];
        let a = d.path().join("a.gpkg");
        write_contours(&a, &wkt, &lines).unwrap();
        let ds = gdal::Dataset::open(&a).unwrap();
        let mut layer = ds.layer_by_name("contours").unwrap();
        assert_eq!(layer.feature_count(), 2);
        let levels: Vec<f64> = layer
            .features()
            .map(|f| f.field_as_double(0).unwrap().unwrap())
            .collect();
        assert_eq!(levels, vec![-1300.5, -1300.0]);
        let wkt_back = layer.spatial_ref().unwrap().to_wkt().unwrap();
        assert!(wkt_back.contains("UTM zone 15N"));
        drop(ds);
        std::thread::sleep(std::time::Duration::from_millis(1100));
        let b = d.path().join("b.gpkg");
        write_contours(&b, &wkt, &lines).unwrap();
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "bytes differ"
        );
    }
}
