//! Lines to a GeoPackage (OGC GPKG through GDAL): one LineString layer in the site CRS with
//! real, integer or text attributes — the contours (`contours`, `elevation_m`), the
//! trajectories and the registration links. GeoPackages record a "last change" time; it is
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

/// One line feature: vertices `(east, north)`, then one value per field.
#[derive(Debug, Clone, PartialEq)]
pub struct LineFeature {
    /// Vertices in the layer's CRS.
    pub points: Vec<(f64, f64)>,
    /// Values, in the order of the layer's fields.
    pub values: Vec<Value>,
}

/// A field value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A real number; a non-finite one (a σ of `inf`: unconstrained) is written as null.
    Real(f64),
    /// An integer.
    Integer(i64),
    /// Text.
    Text(String),
}

/// The type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Real (double).
    Real,
    /// 64-bit integer.
    Integer,
    /// Text.
    Text,
}

/// Write `lines` to `path` (a `.gpkg`) as the contour layer.
pub fn write_contours(path: &Path, crs_wkt: &str, lines: &[Contour]) -> Result<(), ExportError> {
    let features: Vec<LineFeature> = lines
        .iter()
        .map(|l| LineFeature {
            points: l.points.clone(),
            values: vec![Value::Real(l.level_m)],
        })
        .collect();
    write_lines(
        path,
        crs_wkt,
        "contours",
        &[("elevation_m", Kind::Real)],
        &features,
    )
}

/// Write a GeoPackage with one LineString layer `layer` whose fields are `(name, kind)`, one
/// feature per entry of `features`.
pub fn write_lines(
    path: &Path,
    crs_wkt: &str,
    layer: &str,
    fields: &[(&str, Kind)],
    features: &[LineFeature],
) -> Result<(), ExportError> {
    let shown = path.display().to_string();
    gdal::config::set_config_option("OGR_CURRENT_DATE", GPKG_TIMESTAMP)
        .map_err(ExportError::gdal("pinning the GeoPackage timestamp"))?;
    let driver =
        DriverManager::get_driver_by_name("GPKG").map_err(ExportError::gdal("GPKG driver"))?;
    let srs = SpatialRef::from_wkt(crs_wkt).map_err(ExportError::gdal(format!("{shown}: CRS")))?;
    let err = |what: &str| ExportError::gdal(format!("{shown}: {what}"));
    write_then_rename(path, |tmp| {
        let mut ds = driver.create_vector_only(tmp).map_err(err("creating"))?;
        let mut tx = ds.start_transaction().map_err(err("transaction"))?;
        let lyr = tx
            .create_layer(LayerOptions {
                name: layer,
                srs: Some(&srs),
                ty: OGRwkbGeometryType::wkbLineString,
                options: None,
            })
            .map_err(err("layer"))?;
        for (name, kind) in fields {
            let ty = match kind {
                Kind::Real => OGRFieldType::OFTReal,
                Kind::Integer => OGRFieldType::OFTInteger64,
                Kind::Text => OGRFieldType::OFTString,
            };
            FieldDefn::new(name, ty)
                .and_then(|f| f.add_to_layer(&lyr))
                .map_err(err("field"))?;
        }
        for feat in features {
            let mut g =
                Geometry::empty(OGRwkbGeometryType::wkbLineString).map_err(err("geometry"))?;
            for &p in &feat.points {
                g.add_point_2d(p);
            }
            let mut f = gdal::vector::Feature::new(lyr.defn()).map_err(err("feature"))?;
            f.set_geometry(g).map_err(err("geometry"))?;
            for (i, v) in feat.values.iter().enumerate() {
                match v {
                    Value::Real(x) if x.is_finite() => f.set_field_double(i, *x),
                    Value::Real(_) => f.set_field_null(i),
                    Value::Integer(n) => f.set_field_integer64(i, *n),
                    Value::Text(t) => f.set_field_string(i, t),
                }
                .map_err(err("field value"))?;
            }
            f.create(&lyr).map_err(err("feature"))?;
        }
        tx.commit().map_err(err("commit"))?;
        ds.close().map_err(err("closing"))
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
