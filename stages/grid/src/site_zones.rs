//! User zones (GeoJSON, [`seachange_core::zones`]) in the site CRS: a WGS84 file's
//! (longitude, latitude) points are transformed exactly with GDAL OSR / PROJ.

use crate::GridError;
use crate::projection::spatial_ref;
use gdal::spatial_ref::CoordTransform;
use seachange_core::zones::{Zone, ZoneCrs, read_zones};
use std::path::Path;

/// Read a zones file and return its zones in the site CRS `site_crs`.
pub fn read_site_zones(path: &Path, site_crs: &str) -> Result<Vec<Zone>, GridError> {
    let zones = read_zones(path, site_crs).map_err(|e| GridError::Input(e.to_string()))?;
    let shown = path.display().to_string();
    if zones.crs == ZoneCrs::Site {
        return Ok(zones.zones);
    }
    let target = spatial_ref(site_crs)?;
    let wgs84 = spatial_ref("EPSG:4326")?;
    let t = CoordTransform::new(&wgs84, &target).map_err(|e| GridError::Crs {
        crs: site_crs.to_string(),
        message: format!("no transform from WGS84: {e}"),
    })?;
    let to_site = |lon: f64, lat: f64| {
        let (mut x, mut y) = ([lon], [lat]);
        t.transform_coords(&mut x, &mut y, &mut []).ok()?;
        (x[0].is_finite() && y[0].is_finite()).then_some((x[0], y[0]))
    };
    zones
        .into_site(&shown, to_site)
        .map_err(|e| GridError::Input(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wgs84_zones_land_where_the_site_frame_puts_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("z.geojson");
        std::fs::write(
            &path,
            r#"{"type":"Feature","properties":{"name":"wreck"},"geometry":{"type":"Polygon","coordinates":[[[-93.4701,27.5199],[-93.4699,27.5199],[-93.4699,27.5201],[-93.4701,27.5201],[-93.4701,27.5199]]]}}"#,
        )
        .unwrap();
        let z = read_site_zones(&path, "EPSG:32615").unwrap();
        let local = seachange_core::geodesy::LocalFrame::new(27.52, -93.47);
        let frame =
            crate::ProjectedFrame::fit(&local, "EPSG:32615", [-20.0, -20.0, 20.0, 20.0]).unwrap();
        let (e, n) = frame.to_projected(0.0, 0.0);
        assert!(z[0].contains(e, n), "site origin inside");
        let (e, n) = frame.to_projected(15.0, 0.0);
        assert!(
            !z[0].contains(e, n),
            "15 m north is outside (the box is ±11 m)"
        );
        let (e, n) = frame.to_projected(10.0, 8.0);
        assert!(z[0].contains(e, n), "10 m north, 8 m east inside");
    }
}
