//! Vehicle trajectories of every session and navigation method as GeoPackage lines in the site
//! CRS (`sessions/<s>/trajectory_<method>.gpkg`, layer `trajectory`), for checking the
//! navigation against the maps in a GIS. Local NED positions go to the site CRS through the
//! same affine fit as the grids (`ProjectedFrame::fit` over the trajectory's extent).

use crate::ExportError;
use crate::date::utc_date_time;
use crate::gpkg::{Kind, LineFeature, Value, write_lines};
use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_grid::ProjectedFrame;
use std::path::Path;

/// Positions `(east, north)` in the site CRS of a navigation table, every `step`-th sample
/// (and the last), with the CRS WKT.
pub fn projected_track(
    nav: &NavTable,
    local: &LocalFrame,
    crs: &str,
    step: usize,
) -> Result<(Vec<(f64, f64)>, String), ExportError> {
    let (mut n0, mut e0, mut n1, mut e1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    let finite: Vec<usize> = (0..nav.len())
        .filter(|&i| nav.north_m[i].is_finite() && nav.east_m[i].is_finite())
        .collect();
    for &i in &finite {
        n0 = n0.min(nav.north_m[i]);
        n1 = n1.max(nav.north_m[i]);
        e0 = e0.min(nav.east_m[i]);
        e1 = e1.max(nav.east_m[i]);
    }
    if finite.len() < 2 {
        return Err(ExportError::Input(
            "a trajectory needs two positions".into(),
        ));
    }
    let frame = ProjectedFrame::fit(local, crs, [n0 - 1.0, e0 - 1.0, n1 + 1.0, e1 + 1.0])?;
    let mut pts: Vec<(f64, f64)> = finite
        .iter()
        .step_by(step.max(1))
        .map(|&i| frame.to_projected(nav.north_m[i], nav.east_m[i]))
        .collect();
    if let Some(&last) = finite.last()
        && !(finite.len() - 1).is_multiple_of(step.max(1))
    {
        pts.push(frame.to_projected(nav.north_m[last], nav.east_m[last]));
    }
    Ok((pts, frame.crs_wkt))
}

/// Write one trajectory (decimated to `step`) with its session, method, start and end times.
pub fn write_trajectory(
    path: &Path,
    nav: &NavTable,
    local: &LocalFrame,
    crs: &str,
    session: &str,
    method: &str,
) -> Result<usize, ExportError> {
    let (pts, wkt) = projected_track(nav, local, crs, 2)?;
    let t0 = nav.time_s.iter().copied().fold(f64::INFINITY, f64::min);
    let t1 = nav.time_s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let feature = LineFeature {
        values: vec![
            Value::Text(session.to_string()),
            Value::Text(method.to_string()),
            Value::Text(utc_date_time(t0).1),
            Value::Text(utc_date_time(t1).1),
        ],
        points: pts,
    };
    let n = feature.points.len();
    write_lines(
        path,
        &wkt,
        "trajectory",
        &[
            ("session", Kind::Text),
            ("method", Kind::Text),
            ("start_utc", Kind::Text),
            ("end_utc", Kind::Text),
        ],
        &[feature],
    )?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gdal::vector::LayerAccess;

    #[test]
    fn a_track_lands_in_utm_and_reopens_with_its_attributes() {
        let mut nav = NavTable::default();
        for k in 0..101 {
            let t = 1_700_000_000.0 + k as f64;
            nav.push(t, [k as f64, 0.0, 1300.0], [0.0; 3], [0.1; 3]);
        }
        let local = LocalFrame::new(27.52, -93.47);
        let (pts, _) = projected_track(&nav, &local, "EPSG:32615", 10).unwrap();
        assert_eq!(pts.len(), 11);
        // 100 m due north in the local frame is ~100 m in UTM (scale and convergence < 0.1 %).
        let d = (pts[10].0 - pts[0].0).hypot(pts[10].1 - pts[0].1);
        assert!((d - 100.0).abs() < 0.1, "{d}");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.gpkg");
        let n = write_trajectory(&p, &nav, &local, "EPSG:32615", "pre", "slam").unwrap();
        assert_eq!(n, 51);
        let ds = gdal::Dataset::open(&p).unwrap();
        let mut layer = ds.layer_by_name("trajectory").unwrap();
        let f = layer.features().next().unwrap();
        assert_eq!(f.field_as_string(0).unwrap().as_deref(), Some("pre"));
        assert_eq!(
            f.field_as_string(2).unwrap().as_deref(),
            Some("2023-11-14T22:13:20Z")
        );
    }
}
