//! `matchability.tif`: the map's bands, written with the grid crate's GeoTIFF writer
//! (Cloud-Optimized, float32, NaN nodata, north-up).

use crate::MatchabilityError;
use crate::map::MatchabilityMap;
use crate::metrics::WindowMetrics;
use seachange_grid::{Band, ProjectedFrame, write_geotiff};
use std::path::Path;

/// Band descriptions and units, in band order.
pub const MAP_BANDS: [(&str, &str); 9] = [
    (
        "sigma_weak_m (predicted registration 1-sigma of a submap centred here, weakest horizontal direction; unconstrained_sigma_m where the terrain gives no constraint)",
        "m",
    ),
    (
        "sigma_strong_m (predicted registration 1-sigma, strongest horizontal direction)",
        "m",
    ),
    (
        "weak_direction_deg (axis of the weak direction, degrees clockwise from grid north, [0, 180); NaN when no direction is constrained)",
        "deg",
    ),
    (
        "z_variance_m2 (variance of the heights about their least-squares plane)",
        "m2",
    ),
    (
        "rugosity (surface area over the area of the least-squares plane)",
        "ratio",
    ),
    (
        "ambiguous (1: the self-registration cost has a second minimum within the search radius, e.g. periodic ripples)",
        "flag",
    ),
    (
        "normal_weak (smaller eigenvalue of the covariance of the horizontal normal components)",
        "ratio",
    ),
    (
        "normal_strong (larger eigenvalue of the covariance of the horizontal normal components)",
        "ratio",
    ),
    (
        "distinctiveness ((s2 - s1)/s2 of the expected self-registration cost; 1 = no second minimum)",
        "ratio",
    ),
];

/// The band values of one window, in band order.
fn band_values(w: &WindowMetrics) -> [f64; 9] {
    let i = &w.information;
    [
        i.sigma_weak_m,
        i.sigma_strong_m,
        i.weak_direction_deg,
        w.z_variance_m2,
        w.rugosity,
        if w.ambiguity.ambiguous { 1.0 } else { 0.0 },
        w.normals.axes.weak,
        w.normals.axes.strong,
        w.ambiguity.distinctiveness,
    ]
}

impl MatchabilityMap {
    /// The bands (row-major, row 0 south, NaN where no window was scored).
    pub fn bands(&self) -> Vec<Vec<f32>> {
        let mut out = vec![vec![f32::NAN; self.windows.len()]; MAP_BANDS.len()];
        for (k, w) in self.windows.iter().enumerate() {
            if let Some(w) = w {
                for (b, v) in band_values(w).into_iter().enumerate() {
                    out[b][k] = v as f32;
                }
            }
        }
        out
    }

    /// Windows scored.
    pub fn scored(&self) -> usize {
        self.windows.iter().flatten().count()
    }
}

/// Write `map` to `path` in the CRS `crs_wkt` (`crs` names it in messages).
pub fn write_map(
    path: &Path,
    map: &MatchabilityMap,
    crs: &str,
    crs_wkt: &str,
) -> Result<(), MatchabilityError> {
    if crs_wkt.is_empty() {
        return Err(MatchabilityError::Input(format!(
            "{}: the source grid has no CRS to write the map in",
            path.display()
        )));
    }
    let frame = ProjectedFrame::from_affine(crs, crs_wkt, [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
    let data = map.bands();
    let bands: Vec<Band<'_>> = MAP_BANDS
        .iter()
        .zip(&data)
        .map(|(&(description, unit), d)| Band {
            description,
            unit,
            data: d,
        })
        .collect();
    write_geotiff(path, &map.spec, &frame, &bands)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::tests::map_with_threads;
    use crate::synthetic::TerrainKind;

    #[test]
    fn the_geotiff_has_the_bands_and_the_same_bytes_for_any_thread_count() {
        let frame = crate::synthetic::example_frame().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.tif"), dir.path().join("b.tif"));
        let one = map_with_threads(1, TerrainKind::Textured);
        write_map(&a, &one, &frame.crs, &frame.crs_wkt).unwrap();
        write_map(
            &b,
            &map_with_threads(2, TerrainKind::Textured),
            &frame.crs,
            &frame.crs_wkt,
        )
        .unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let back = seachange_grid::read_geotiff(&a).unwrap();
        assert_eq!(back.spec, one.spec);
        assert_eq!(back.descriptions.len(), MAP_BANDS.len());
        assert!(back.descriptions[0].starts_with("sigma_weak_m"));
        assert!(back.descriptions[5].starts_with("ambiguous"));
        let bands = one.bands();
        for (file, mem) in back.bands.iter().zip(&bands) {
            assert!(
                file.iter()
                    .zip(mem)
                    .all(|(p, q)| p.to_bits() == q.to_bits() || p.is_nan() && q.is_nan())
            );
        }
        let none = write_map(&dir.path().join("c.tif"), &one, "", "");
        assert!(matches!(none, Err(MatchabilityError::Input(_))));
    }
}
