//! The site NED frame → the site's projected CRS, as an affine map fitted to exact transforms.
//!
//! Soundings live in the local NED tangent frame at the site origin (exact WGS84). Exported grids
//! live in the site's projected CRS (e.g. UTM, EPSG:32615), whose grid north differs from true
//! north by the meridian convergence γ and whose scale differs from 1 by the point scale factor
//! k. Over a site of a few hundred metres both are constant to well below a millimetre, so the
//! map is an affine transform
//!
//! ```text
//! x_easting  = a0 + a1·n + a2·e
//! y_northing = b0 + b1·n + b2·e
//! ```
//!
//! fitted by least squares to a 5 × 5 lattice of control points spanning the extent, each
//! transformed exactly: NED → (φ, λ) by [`LocalFrame::to_geodetic`] (through ECEF), then
//! (λ, φ) → (x, y) by GDAL OSR / PROJ with the traditional GIS axis order (longitude, latitude
//! in; easting, northing out). The fit is then checked against exact transforms on a 9 × 9
//! lattice (the control points and the midpoints between them); the largest misfit is the
//! reported residual and must stay below [`MAX_RESIDUAL_M`] = 1 mm.

use crate::GridError;
use gdal::spatial_ref::{AxisMappingStrategy, CoordTransform, SpatialRef};
use nalgebra::{Matrix3, Vector3};
use seachange_core::config::Site;
use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;

/// Largest allowed misfit of the affine map, m.
pub const MAX_RESIDUAL_M: f64 = 1e-3;

/// The site's projected CRS and the affine map into it.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectedFrame {
    /// The CRS definition as configured (e.g. `EPSG:32615`).
    pub crs: String,
    /// The CRS as WKT (from OSR), written into GeoTIFFs.
    pub crs_wkt: String,
    /// `[a0, a1, a2, b0, b1, b2]`: easting = a0 + a1·n + a2·e, northing = b0 + b1·n + b2·e.
    pub affine: [f64; 6],
    /// Largest misfit of the affine map against the exact transform over the extent, m.
    pub residual_m: f64,
    /// The NED extent the map was fitted over `[min_n, min_e, max_n, max_e]`, m.
    pub extent_m: [f64; 4],
}

/// Control points: NED (n, e) and their exact projected (x, y).
type Lattice = (Vec<[f64; 2]>, Vec<[f64; 2]>);

/// Parse a CRS definition into an OSR spatial reference with easting/northing order.
pub(crate) fn spatial_ref(crs: &str) -> Result<SpatialRef, GridError> {
    let mut srs = SpatialRef::from_definition(crs).map_err(|e| GridError::Crs {
        crs: crs.to_string(),
        message: format!("cannot parse: {e}"),
    })?;
    srs.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
    Ok(srs)
}

impl ProjectedFrame {
    /// Fit the map for `site` over the NED extent of every finite position of `tracks`, padded
    /// by `pad_m` on each side; `None` when no position is finite.
    pub fn over_tracks(
        site: &Site,
        tracks: &[&NavTable],
        pad_m: f64,
    ) -> Result<Option<Self>, GridError> {
        let mut ext = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for nav in tracks {
            for (&n, &e) in nav.north_m.iter().zip(&nav.east_m) {
                if n.is_finite() && e.is_finite() {
                    ext = [ext[0].min(n), ext[1].min(e), ext[2].max(n), ext[3].max(e)];
                }
            }
        }
        if !ext.iter().all(|v| v.is_finite()) {
            return Ok(None);
        }
        let ext = [
            ext[0] - pad_m,
            ext[1] - pad_m,
            ext[2] + pad_m,
            ext[3] + pad_m,
        ];
        let local = LocalFrame::new(site.origin_lat_deg, site.origin_lon_deg);
        Self::fit(&local, &site.crs, ext).map(Some)
    }

    /// Fit the map from `local` NED coordinates to `crs` over `extent_m` =
    /// `[min_n, min_e, max_n, max_e]` (padded to at least 1 m on each axis).
    pub fn fit(local: &LocalFrame, crs: &str, extent_m: [f64; 4]) -> Result<Self, GridError> {
        let (target, crs_wkt) = metric_projected_target(crs)?;
        let wgs84 = spatial_ref("EPSG:4326")?;
        let transform = CoordTransform::new(&wgs84, &target).map_err(|e| GridError::Crs {
            crs: crs.to_string(),
            message: format!("no transform from WGS84: {e}"),
        })?;
        let ext = padded_extent(extent_m)?;
        let (ned, xy) = exact_lattice(local, &transform, crs, ext, 5)?;
        let affine = fit_affine(&ned, &xy, ext)?;
        let mut frame = ProjectedFrame {
            crs: crs.to_string(),
            crs_wkt,
            affine,
            residual_m: 0.0,
            extent_m: ext,
        };
        let (ned9, xy9) = exact_lattice(local, &transform, crs, ext, 9)?;
        let worst = frame.worst_misfit_m(&ned9, &xy9);
        frame.residual_m = worst;
        if worst.is_nan() || worst >= MAX_RESIDUAL_M {
            return Err(GridError::FitResidual {
                crs: crs.to_string(),
                residual_m: worst,
                limit_m: MAX_RESIDUAL_M,
                extent_m: ext,
            });
        }
        Ok(frame)
    }

    /// The largest horizontal distance between the map of each NED point `ned[i]` and its exact
    /// projected position `xy[i]`, m (NaN propagates as the maximum of none: 0 for no points).
    fn worst_misfit_m(&self, ned: &[[f64; 2]], xy: &[[f64; 2]]) -> f64 {
        let mut worst = 0.0_f64;
        for (p, q) in ned.iter().zip(xy) {
            let (x, y) = self.to_projected(p[0], p[1]);
            worst = worst.max(((x - q[0]).powi(2) + (y - q[1]).powi(2)).sqrt());
        }
        worst
    }

    /// A frame with a given affine map and WKT (no fit; residual 0). For tests and for grids
    /// kept in the NED frame itself (`affine = [0, 0, 1, 0, 1, 0]`).
    pub fn from_affine(crs: &str, crs_wkt: &str, affine: [f64; 6]) -> Self {
        ProjectedFrame {
            crs: crs.to_string(),
            crs_wkt: crs_wkt.to_string(),
            affine,
            residual_m: 0.0,
            extent_m: [0.0; 4],
        }
    }

    /// NED (north, east) → projected (easting, northing), m.
    #[inline]
    pub fn to_projected(&self, north_m: f64, east_m: f64) -> (f64, f64) {
        let a = &self.affine;
        (
            a[0] + a[1] * north_m + a[2] * east_m,
            a[3] + a[4] * north_m + a[5] * east_m,
        )
    }

    /// Projected (easting, northing) → NED (north, east), m; `None` if the map is singular.
    pub fn to_ned(&self, easting_m: f64, northing_m: f64) -> Option<(f64, f64)> {
        let a = &self.affine;
        let det = a[1] * a[5] - a[2] * a[4];
        if det.abs() < 1e-300 || !det.is_finite() {
            return None;
        }
        let (dx, dy) = (easting_m - a[0], northing_m - a[3]);
        Some((
            (a[5] * dx - a[2] * dy) / det,
            (-a[4] * dx + a[1] * dy) / det,
        ))
    }

    /// Azimuth of true north in the projected grid, degrees clockwise from grid north
    /// (= −γ with γ the meridian convergence in the usual "grid north east of true north" sign).
    pub fn true_north_azimuth_deg(&self) -> f64 {
        self.affine[1].atan2(self.affine[4]).to_degrees()
    }

    /// Mean point scale factor of the map (√det).
    pub fn scale_factor(&self) -> f64 {
        let a = &self.affine;
        (a[1] * a[5] - a[2] * a[4]).abs().sqrt()
    }
}

/// The spatial reference of `crs` and its WKT, checked to be a projected CRS in metres.
fn metric_projected_target(crs: &str) -> Result<(SpatialRef, String), GridError> {
    let target = spatial_ref(crs)?;
    if !target.is_projected() {
        return Err(GridError::Crs {
            crs: crs.to_string(),
            message: "is not a projected CRS (grids need metric easting/northing)".into(),
        });
    }
    let unit = target.linear_units();
    if (unit - 1.0).abs() > 1e-12 {
        return Err(GridError::Crs {
            crs: crs.to_string(),
            message: format!("linear unit is {unit} m, not metres"),
        });
    }
    let crs_wkt = target.to_wkt().map_err(|e| GridError::Crs {
        crs: crs.to_string(),
        message: format!("cannot export WKT: {e}"),
    })?;
    Ok((target, crs_wkt))
}

/// `extent_m` = `[min_n, min_e, max_n, max_e]` with each axis shorter than 1 m widened to 1 m
/// about its middle; an error when any bound is not finite.
fn padded_extent(extent_m: [f64; 4]) -> Result<[f64; 4], GridError> {
    if extent_m.iter().any(|v| !v.is_finite()) {
        return Err(GridError::Input(format!(
            "projection extent {extent_m:?} is not finite"
        )));
    }
    let mut ext = extent_m;
    for (lo, hi) in [(0, 2), (1, 3)] {
        if ext[hi] - ext[lo] < 1.0 {
            let mid = 0.5 * (ext[hi] + ext[lo]);
            ext[lo] = mid - 0.5;
            ext[hi] = mid + 0.5;
        }
    }
    Ok(ext)
}

/// The `k × k` lattice of NED (n, e) points spanning `ext` corner to corner, row by row in n
/// (`k` ≥ 2).
fn lattice_ned(ext: [f64; 4], k: usize) -> Vec<[f64; 2]> {
    let mut ned = Vec::with_capacity(k * k);
    for i in 0..k {
        for j in 0..k {
            let s = i as f64 / (k - 1) as f64;
            let t = j as f64 / (k - 1) as f64;
            ned.push([
                ext[0] + s * (ext[2] - ext[0]),
                ext[1] + t * (ext[3] - ext[1]),
            ]);
        }
    }
    ned
}

/// The `k × k` lattice over `ext` ([`lattice_ned`]) and the exact projected (x, y) of each
/// point: NED → geodetic by `local`, then (λ, φ) → (x, y) by `transform` (into `crs`).
fn exact_lattice(
    local: &LocalFrame,
    transform: &CoordTransform,
    crs: &str,
    ext: [f64; 4],
    k: usize,
) -> Result<Lattice, GridError> {
    let ned = lattice_ned(ext, k);
    let mut xs = Vec::with_capacity(ned.len());
    let mut ys = Vec::with_capacity(ned.len());
    for p in &ned {
        let g = local.to_geodetic([p[0], p[1], 0.0]);
        xs.push(g[1]);
        ys.push(g[0]);
    }
    transform
        .transform_coords(&mut xs, &mut ys, &mut [])
        .map_err(|e| GridError::Crs {
            crs: crs.to_string(),
            message: format!("transform of the site extent failed: {e}"),
        })?;
    let xy = xs.iter().zip(&ys).map(|(&x, &y)| [x, y]).collect();
    Ok((ned, xy))
}

/// Least-squares affine map `[a0, a1, a2, b0, b1, b2]` taking the NED points `ned` to their
/// projected `xy`, solved in coordinates centred on the middle of `ext` (and relative to the
/// first projected point) for conditioning, then un-centred.
fn fit_affine(ned: &[[f64; 2]], xy: &[[f64; 2]], ext: [f64; 4]) -> Result<[f64; 6], GridError> {
    let (cn, ce) = (0.5 * (ext[0] + ext[2]), 0.5 * (ext[1] + ext[3]));
    let mut ata = Matrix3::<f64>::zeros();
    let mut atx = Vector3::<f64>::zeros();
    let mut aty = Vector3::<f64>::zeros();
    let Some(&[x0, y0]) = xy.first() else {
        return Err(GridError::Input("affine fit without control points".into()));
    };
    for (p, q) in ned.iter().zip(xy) {
        let row = Vector3::new(1.0, p[0] - cn, p[1] - ce);
        ata += row * row.transpose();
        atx += row * (q[0] - x0);
        aty += row * (q[1] - y0);
    }
    let lu = ata.lu();
    let (Some(sx), Some(sy)) = (lu.solve(&atx), lu.solve(&aty)) else {
        return Err(GridError::Input(
            "singular affine fit (degenerate extent)".into(),
        ));
    };
    // Un-centre: x = x0 + sx0 + sx1 (n − cn) + sx2 (e − ce).
    Ok([
        x0 + sx[0] - sx[1] * cn - sx[2] * ce,
        sx[1],
        sx[2],
        y0 + sy[0] - sy[1] * cn - sy[2] * ce,
        sy[1],
        sy[2],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utm15_fit_is_sub_millimetre_and_has_the_convergence() {
        let lat0: f64 = 27.52;
        let lon0: f64 = -93.47;
        let local = LocalFrame::new(lat0, lon0);
        let f = ProjectedFrame::fit(&local, "EPSG:32615", [-150.0, -120.0, 150.0, 180.0]).unwrap();
        assert!(f.residual_m < 1e-3, "{}", f.residual_m);
        assert!(f.crs_wkt.contains("UTM zone 15N"), "{}", f.crs_wkt);
        // Meridian convergence (spherical formula, good to ~1e-4 relative here):
        // γ = atan(tan(λ − λ0) sin φ), λ0 = −93°; true north points west of grid north when
        // west of the central meridian → azimuth of true north = −γ > 0... check sign:
        let gamma = ((lon0 + 93.0).to_radians().tan() * lat0.to_radians().sin())
            .atan()
            .to_degrees();
        assert!(
            (f.true_north_azimuth_deg() + gamma).abs() < 2e-3,
            "{} vs {}",
            f.true_north_azimuth_deg(),
            -gamma
        );
        // UTM scale factor near 0.9996 close to the central meridian (47 km away).
        assert!(
            (f.scale_factor() - 0.9996).abs() < 1e-4,
            "{}",
            f.scale_factor()
        );
        // The origin maps to the exact UTM of the origin.
        let wgs = spatial_ref("EPSG:4326").unwrap();
        let utm = spatial_ref("EPSG:32615").unwrap();
        let t = CoordTransform::new(&wgs, &utm).unwrap();
        let (mut x, mut y) = ([lon0], [lat0]);
        t.transform_coords(&mut x, &mut y, &mut []).unwrap();
        let (px, py) = f.to_projected(0.0, 0.0);
        assert!((px - x[0]).abs() < 1e-3 && (py - y[0]).abs() < 1e-3);
        // Easting in zone 15 west of the central meridian is < 500 km.
        assert!(px < 500_000.0 && px > 400_000.0, "{px}");
        // Round trip.
        let (n, e) = f.to_ned(px + 10.0, py - 20.0).unwrap();
        let (bx, by) = f.to_projected(n, e);
        assert!((bx - px - 10.0).abs() < 1e-9 && (by - py + 20.0).abs() < 1e-9);
    }

    #[test]
    fn too_large_site_is_an_error_and_geographic_crs_is_rejected() {
        let local = LocalFrame::new(27.52, -93.47);
        let err = ProjectedFrame::fit(&local, "EPSG:32615", [-20e3, -20e3, 20e3, 20e3]);
        assert!(matches!(err, Err(GridError::FitResidual { .. })), "{err:?}");
        let err = ProjectedFrame::fit(&local, "EPSG:4326", [-1.0, -1.0, 1.0, 1.0]);
        assert!(matches!(err, Err(GridError::Crs { .. })), "{err:?}");
        let err = ProjectedFrame::fit(&local, "EPSG:no-such", [-1.0, -1.0, 1.0, 1.0]);
        assert!(matches!(err, Err(GridError::Crs { .. })), "{err:?}");
    }
    #[test]
    fn metric_projected_target_accepts_utm_and_rejects_degrees_and_feet() {
        let (_, wkt) = metric_projected_target("EPSG:32615").unwrap();
        assert!(wkt.contains("UTM zone 15N"), "{wkt}");
        let e = metric_projected_target("EPSG:4326")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a projected CRS"), "{e}");
        // NAD83 / Texas South Central (ftUS).
        let e = metric_projected_target("EPSG:2278")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not metres"), "{e}");
    }

    #[test]
    fn padded_extent_widens_short_axes_about_their_middle() {
        assert_eq!(
            padded_extent([2.0, -3.0, 2.5, 7.0]).unwrap(),
            [1.75, -3.0, 2.75, 7.0]
        );
        assert_eq!(
            padded_extent([0.0, 0.0, 5.0, 5.0]).unwrap(),
            [0.0, 0.0, 5.0, 5.0]
        );
        assert!(padded_extent([0.0, f64::NAN, 1.0, 1.0]).is_err());
    }

    #[test]
    fn lattice_ned_spans_the_extent_corner_to_corner() {
        let l = lattice_ned([-1.0, 10.0, 1.0, 14.0], 3);
        assert_eq!(l.len(), 9);
        assert_eq!(l[0], [-1.0, 10.0]);
        assert_eq!(l[1], [-1.0, 12.0]);
        assert_eq!(l[3], [0.0, 10.0]);
        assert_eq!(l[8], [1.0, 14.0]);
    }

    #[test]
    fn fit_affine_recovers_an_exact_affine_map() {
        let a = [612_345.5, 0.01, 0.9996, 3_456_789.25, 0.9996, -0.01];
        let ext = [-50.0, -20.0, 30.0, 40.0];
        let ned = lattice_ned(ext, 5);
        let xy: Vec<[f64; 2]> = ned
            .iter()
            .map(|p| {
                [
                    a[0] + a[1] * p[0] + a[2] * p[1],
                    a[3] + a[4] * p[0] + a[5] * p[1],
                ]
            })
            .collect();
        let got = fit_affine(&ned, &xy, ext).unwrap();
        for (g, w) in got.iter().zip(&a) {
            assert!((g - w).abs() < 1e-8, "{got:?} vs {a:?}");
        }
        // All control points at the extent's middle: singular.
        let one = vec![[0.0, 0.0]; 4];
        assert!(fit_affine(&one, &xy[..4], [-1.0, -1.0, 1.0, 1.0]).is_err());
        assert!(fit_affine(&[], &[], ext).is_err());
    }

    #[test]
    fn worst_misfit_is_the_largest_point_distance() {
        let f = ProjectedFrame::from_affine("x", "", [100.0, 0.0, 1.0, 200.0, 1.0, 0.0]);
        // (n, e) = (1, 2) maps to (102, 201): off by (3, 4) → 5; (0, 0) → (100, 200) exact.
        let ned = [[0.0, 0.0], [1.0, 2.0]];
        let xy = [[100.0, 200.0], [105.0, 205.0]];
        assert_eq!(f.worst_misfit_m(&ned, &xy), 5.0);
        assert_eq!(f.worst_misfit_m(&[], &[]), 0.0);
    }
}
