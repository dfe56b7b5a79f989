//! Metrics of estimates against simulated truth (definitions in docs/evaluation.md).
//!
//! Navigation ([`nav_metrics`]): for every estimate row i whose time lies inside the truth
//! span, the truth pose is interpolated at t_i (linear position, slerp attitude) and
//! e_i = estimate − truth (north, east, down; heading wrapped to (−180°, 180°]). With N rows:
//!
//! * horizontal RMS = √(Σ (e_n² + e_e²) / N);
//! * best constant offset ō = (mean e_n, mean e_e) (the least-squares offset) and the RMS
//!   after removing it, √(Σ |e_h − ō|² / N);
//! * depth RMS raw, the mean depth error b, and the RMS of e_d − b;
//! * heading RMS of the wrapped heading error;
//! * mean horizontal NEES: (1/M) Σ (e_n²/σ_n² + e_e²/σ_e²) over the M rows with both σ > 0
//!   (its expectation is 2 for a consistent estimator with uncorrelated north/east errors).
//!
//! Map shape ([`horizontal_rigid_fit`]): the best rigid 2-D transform (Procrustes) from the
//! estimated track onto truth and the horizontal RMS left after it (used by the SLAM accuracy
//! test and benchmarks; not part of `evaluation.json`).
//!
//! Bathymetry ([`bathy_metrics`]): for every finite cell of the estimated depth grid, the
//! true depth is sampled bilinearly at the cell centre; e = estimate − truth (positive = too
//! deep). Reported: median |e|, the bias b = median e, median |e − b|, RMS of e, 95th
//! percentile of |e|, and the number of cells compared.

use crate::error::SimError;
use crate::truth::Truth;
use seachange_core::frames::wrap_pi;
use seachange_core::grid::Grid;
use seachange_core::navtable::NavTable;
use seachange_core::robust::quantile_sorted;
use serde::{Deserialize, Serialize};

/// Navigation error statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavMetrics {
    /// Estimate rows compared (inside the truth span).
    pub samples: usize,
    /// Estimate rows outside the truth span (not compared).
    pub skipped: usize,
    /// Horizontal RMS error, m.
    pub horizontal_rms_m: f64,
    /// Largest horizontal error, m.
    pub horizontal_max_m: f64,
    /// Best constant offset north (mean error), m.
    pub offset_north_m: f64,
    /// Best constant offset east (mean error), m.
    pub offset_east_m: f64,
    /// Horizontal RMS after removing the best constant offset, m.
    pub horizontal_rms_offset_removed_m: f64,
    /// Largest horizontal error after removing the best constant offset, m (the worst place
    /// of the map relative to the rest: what shows up as false change).
    pub horizontal_max_offset_removed_m: f64,
    /// Depth RMS error, m.
    pub depth_rms_m: f64,
    /// Mean depth error (constant bias), m.
    pub depth_bias_m: f64,
    /// Depth RMS after removing the bias, m.
    pub depth_rms_bias_removed_m: f64,
    /// Heading RMS error, degrees.
    pub heading_rms_deg: f64,
    /// Mean horizontal NEES (NaN when no row has positive sigmas).
    pub horizontal_nees_mean: f64,
    /// Rows used for the NEES.
    pub nees_samples: usize,
}

/// Bathymetry error statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BathyMetrics {
    /// Cells compared.
    pub cells: usize,
    /// Median |estimate − truth|, m.
    pub median_abs_error_m: f64,
    /// Median signed error (estimate − truth, positive = too deep), m.
    pub bias_m: f64,
    /// Median |error − bias|, m.
    pub median_abs_error_bias_removed_m: f64,
    /// RMS error, m.
    pub rms_error_m: f64,
    /// 95th percentile of |error|, m.
    pub p95_abs_error_m: f64,
}

/// Navigation metrics of `est` against the truth trajectory.
pub fn nav_metrics(truth: &Truth, est: &NavTable) -> Result<NavMetrics, SimError> {
    nav_metrics_against(&truth.trajectory, est)
}

/// Navigation metrics of a `navigation_<method>.csv` file against the truth trajectory.
pub fn nav_metrics_file(truth: &Truth, nav_csv: &std::path::Path) -> Result<NavMetrics, SimError> {
    let est = NavTable::read_csv(nav_csv)?;
    nav_metrics(truth, &est)
}

/// Navigation metrics of `est` against a truth trajectory table.
pub fn nav_metrics_against(truth: &NavTable, est: &NavTable) -> Result<NavMetrics, SimError> {
    let mut en = Vec::new();
    let mut ee = Vec::new();
    let mut ed = Vec::new();
    let mut eh = Vec::new();
    let mut nees = Vec::new();
    let mut skipped = 0;
    for i in 0..est.len() {
        let (Some(t), Some(p)) = (truth.pose_at(est.time_s[i]), est.pose(i)) else {
            skipped += 1;
            continue;
        };
        let (dn, de, dd) = (
            p.north_m - t.north_m,
            p.east_m - t.east_m,
            p.down_m - t.down_m,
        );
        if !(dn.is_finite() && de.is_finite() && dd.is_finite()) {
            skipped += 1;
            continue;
        }
        en.push(dn);
        ee.push(de);
        ed.push(dd);
        eh.push(wrap_pi(p.heading_rad - t.heading_rad).to_degrees());
        let (sn, se) = (est.sigma_north_m[i], est.sigma_east_m[i]);
        if sn > 0.0 && se > 0.0 && sn.is_finite() && se.is_finite() {
            nees.push((dn / sn).powi(2) + (de / se).powi(2));
        }
    }
    let n = en.len();
    if n == 0 {
        return Err(SimError::Evaluate(format!(
            "none of the {} estimate rows falls inside the truth time span",
            est.len()
        )));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let rms = |v: &[f64], c: f64| {
        (v.iter().map(|x| (x - c).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let (on, oe) = (mean(&en), mean(&ee));
    let h2: f64 = en.iter().zip(&ee).map(|(a, b)| a * a + b * b).sum();
    let h2c: f64 = en
        .iter()
        .zip(&ee)
        .map(|(a, b)| (a - on).powi(2) + (b - oe).powi(2))
        .sum();
    let hmax = en
        .iter()
        .zip(&ee)
        .map(|(a, b)| (a * a + b * b).sqrt())
        .fold(0.0, f64::max);
    let hmax_c = en
        .iter()
        .zip(&ee)
        .map(|(a, b)| (a - on).hypot(b - oe))
        .fold(0.0, f64::max);
    let db = mean(&ed);
    Ok(NavMetrics {
        samples: n,
        skipped,
        horizontal_rms_m: (h2 / n as f64).sqrt(),
        horizontal_max_m: hmax,
        offset_north_m: on,
        offset_east_m: oe,
        horizontal_rms_offset_removed_m: (h2c / n as f64).sqrt(),
        horizontal_max_offset_removed_m: hmax_c,
        depth_rms_m: rms(&ed, 0.0),
        depth_bias_m: db,
        depth_rms_bias_removed_m: rms(&ed, db),
        heading_rms_deg: rms(&eh, 0.0),
        horizontal_nees_mean: if nees.is_empty() {
            f64::NAN
        } else {
            mean(&nees)
        },
        nees_samples: nees.len(),
    })
}

/// The best rigid 2-D transform from an estimated track onto truth (Procrustes:
/// `truth ≈ R(φ)(est − c_est) + c_truth`) and the horizontal RMS left after it — the error in
/// the map's *shape*, blind to the offset and rotation (e.g. a constant heading bias) that
/// terrain-relative navigation inside one session cannot observe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    /// Horizontal RMS after the transform, m.
    pub rms_m: f64,
    /// Rotation φ from the estimate's frame to truth's, degrees.
    pub rotation_deg: f64,
    /// Centroid of the estimated positions (north, east), m.
    pub est_centroid_m: [f64; 2],
    /// Centroid of the true positions, m.
    pub truth_centroid_m: [f64; 2],
}

impl RigidFit {
    /// A horizontal point of the estimate's frame mapped into truth's.
    pub fn to_truth_frame(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        let (e, t) = (self.est_centroid_m, self.truth_centroid_m);
        let a = [p[0] - e[0], p[1] - e[1]];
        [c * a[0] - s * a[1] + t[0], s * a[0] + c * a[1] + t[1]]
    }
}

/// [`RigidFit`] of `est` against the truth trajectory (rows outside the truth span are
/// skipped); `None` without any row inside it.
pub fn horizontal_rigid_fit(truth: &Truth, est: &NavTable) -> Option<RigidFit> {
    horizontal_rigid_fit_against(&truth.trajectory, est)
}

/// [`RigidFit`] of `est` against a truth trajectory table.
pub fn horizontal_rigid_fit_against(truth: &NavTable, est: &NavTable) -> Option<RigidFit> {
    let pairs: Vec<([f64; 2], [f64; 2])> = (0..est.len())
        .filter_map(|i| {
            let t = truth.pose_at(*est.time_s.get(i)?)?;
            Some(([est.north_m[i], est.east_m[i]], [t.north_m, t.east_m]))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut e, mut t) = ([0.0; 2], [0.0; 2]);
    for (a, b) in &pairs {
        for k in 0..2 {
            e[k] += a[k] / n;
            t[k] += b[k] / n;
        }
    }
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (a, b) in &pairs {
        let (a, b) = ([a[0] - e[0], a[1] - e[1]], [b[0] - t[0], b[1] - t[1]]);
        sxx += a[0] * b[0] + a[1] * b[1];
        sxy += a[0] * b[1] - a[1] * b[0];
    }
    let mut fit = RigidFit {
        rms_m: 0.0,
        rotation_deg: sxy.atan2(sxx).to_degrees(),
        est_centroid_m: e,
        truth_centroid_m: t,
    };
    let sq: f64 = pairs
        .iter()
        .map(|(a, b)| {
            let m = fit.to_truth_frame(*a);
            (m[0] - b[0]).powi(2) + (m[1] - b[1]).powi(2)
        })
        .sum();
    fit.rms_m = (sq / n).sqrt();
    Some(fit)
}

/// Bathymetry metrics of an estimated depth grid against the true terrain of `epoch`.
pub fn bathy_metrics(
    truth: &Truth,
    epoch: &str,
    est: &Grid<f64>,
) -> Result<BathyMetrics, SimError> {
    bathy_metrics_against(truth.terrain(epoch)?, est)
}

/// Bathymetry metrics of `est` (depth, positive down) against a true depth grid.
pub fn bathy_metrics_against(
    true_depth: &Grid<f64>,
    est: &Grid<f64>,
) -> Result<BathyMetrics, SimError> {
    let s = est.spec;
    let points = (0..s.rows).flat_map(move |r| {
        (0..s.cols).filter_map(move |c| {
            let (n, e) = s.center(r, c);
            est.get(r, c).map(|&v| (n, e, v))
        })
    });
    bathy_metrics_points(true_depth, points)
}

/// Bathymetry metrics of estimated depths at points `(north_m, east_m, depth_m)` (e.g. the
/// cell centres of a grid in another CRS, mapped to the site frame) against a true depth grid.
/// Non-finite estimates and points outside the true terrain are ignored.
pub fn bathy_metrics_points(
    true_depth: &Grid<f64>,
    points: impl Iterator<Item = (f64, f64, f64)>,
) -> Result<BathyMetrics, SimError> {
    let mut err = Vec::new();
    for (n, e, v) in points {
        if !v.is_finite() {
            continue;
        }
        let t = true_depth.sample_bilinear(n, e);
        if t.is_finite() {
            err.push(v - t);
        }
    }
    if err.is_empty() {
        return Err(SimError::Evaluate(
            "the estimated grid has no finite cell inside the true terrain".into(),
        ));
    }
    let rms = (err.iter().map(|x| x * x).sum::<f64>() / err.len() as f64).sqrt();
    let mut signed = err.clone();
    signed.sort_by(f64::total_cmp);
    let bias = quantile_sorted(&signed, 0.5);
    let mut abs: Vec<f64> = err.iter().map(|x| x.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let mut centred: Vec<f64> = err.iter().map(|x| (x - bias).abs()).collect();
    centred.sort_by(f64::total_cmp);
    Ok(BathyMetrics {
        cells: err.len(),
        median_abs_error_m: quantile_sorted(&abs, 0.5),
        bias_m: bias,
        median_abs_error_bias_removed_m: quantile_sorted(&centred, 0.5),
        rms_error_m: rms,
        p95_abs_error_m: quantile_sorted(&abs, 0.95),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::grid::GridSpec;

    fn table(offset: [f64; 3], sigma: f64, heading_off_deg: f64) -> NavTable {
        let mut t = NavTable::default();
        for k in 0..200 {
            let x = k as f64 * 0.1;
            let wiggle = if k % 2 == 0 { 0.3 } else { -0.3 };
            t.push(
                100.0 + x,
                [
                    x + offset[0] + wiggle,
                    2.0 * x + offset[1],
                    50.0 + offset[2] + wiggle,
                ],
                [0.01, 0.02, (359.5f64 + heading_off_deg).to_radians()],
                [sigma, sigma, sigma],
            );
        }
        t
    }

    #[test]
    fn nav_metrics_match_hand_computation() {
        let mut truth = NavTable::default();
        for k in 0..200 {
            let x = k as f64 * 0.1;
            truth.push(
                100.0 + x,
                [x, 2.0 * x, 50.0],
                [0.01, 0.02, 359.5f64.to_radians()],
                [0.0; 3],
            );
        }
        let est = table([1.0, -2.0, 0.5], 0.3, 1.0);
        let m = nav_metrics_against(&truth, &est).unwrap();
        assert_eq!(m.samples, 200);
        // e_n alternates 1 ± 0.3, e_e = −2: RMS² = mean(e_n²) + 4 = 1 + 0.09 + 4.
        assert!(
            (m.horizontal_rms_m - (5.09f64).sqrt()).abs() < 1e-9,
            "{}",
            m.horizontal_rms_m
        );
        assert!((m.offset_north_m - 1.0).abs() < 1e-9 && (m.offset_east_m + 2.0).abs() < 1e-9);
        assert!((m.horizontal_rms_offset_removed_m - 0.3).abs() < 1e-9);
        assert!(
            (m.depth_bias_m - 0.5).abs() < 1e-9 && (m.depth_rms_bias_removed_m - 0.3).abs() < 1e-9
        );
        // Heading crosses north: 359.5 + 1 → 0.5 is an error of 1°.
        assert!(
            (m.heading_rms_deg - 1.0).abs() < 1e-6,
            "{}",
            m.heading_rms_deg
        );
        // NEES = (e_n² + e_e²) / 0.09.
        assert!((m.horizontal_nees_mean - 5.09 / 0.09).abs() < 1e-6);
        // Rows outside the truth span are skipped.
        let mut late = est.clone();
        late.time_s.iter_mut().for_each(|t| *t += 1000.0);
        assert!(nav_metrics_against(&truth, &late).is_err());
    }

    #[test]
    fn rigid_fit_removes_offset_and_rotation() {
        let mut truth = NavTable::default();
        let mut est = NavTable::default();
        let phi = 0.5f64.to_radians();
        let (s, c) = phi.sin_cos();
        for k in 0..100 {
            let (n, e) = ((k % 10) as f64 * 3.0, (k / 10) as f64 * 2.0);
            truth.push(k as f64, [n, e, 10.0], [0.0; 3], [0.0; 3]);
            // est = R(−φ)·truth + offset, plus a checkerboard ±1 cm shape error (orthogonal to
            // any rotation and offset)
            let w = if (k % 10 + k / 10) % 2 == 0 {
                0.01
            } else {
                -0.01
            };
            est.push(
                k as f64,
                [c * n + s * e + 5.0, -s * n + c * e - 3.0 + w, 10.0],
                [0.0; 3],
                [0.0; 3],
            );
        }
        let f = horizontal_rigid_fit_against(&truth, &est).unwrap();
        assert!((f.rotation_deg - 0.5).abs() < 1e-3, "{f:?}");
        assert!((f.rms_m - 0.01).abs() < 1e-4, "{f:?}");
        let m = f.to_truth_frame([est.north_m[0], est.east_m[0]]);
        assert!((m[0] - truth.north_m[0]).hypot(m[1] - truth.east_m[0]) < 0.02);
        let mut late = est.clone();
        late.time_s.iter_mut().for_each(|t| *t += 1000.0);
        assert!(horizontal_rigid_fit_against(&truth, &late).is_none());
    }

    #[test]
    fn bathy_metrics_bias_and_median() {
        let spec = GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 0.1,
            rows: 50,
            cols: 50,
        };
        let mut truth = Grid::filled(spec, 0.0);
        for r in 0..50 {
            for c in 0..50 {
                let (n, e) = spec.center(r, c);
                truth.data[r * 50 + c] = 1300.0 + 0.1 * n - 0.05 * e;
            }
        }
        let mut est = truth.clone();
        for (k, v) in est.data.iter_mut().enumerate() {
            let (r, c) = (k / 50, k % 50);
            *v += 0.05 + if (r + c) % 2 == 0 { 0.01 } else { -0.01 };
        }
        est.data[0] = f64::NAN;
        let m = bathy_metrics_against(&truth, &est).unwrap();
        // Edge cells cannot be sampled bilinearly inside the truth: only the interior compares.
        // 49 × 49 centres have a bilinear neighbourhood; one is NaN: 1200 cells at +0.06, 1200 at +0.04.
        assert_eq!(m.cells, 2400);
        assert!((m.median_abs_error_m - 0.05).abs() < 1e-9);
        assert!((m.bias_m - 0.05).abs() < 1e-9);
        assert!((m.median_abs_error_bias_removed_m - 0.01).abs() < 1e-9);
        assert!((m.p95_abs_error_m - 0.06).abs() < 1e-9);
        assert!((m.rms_error_m - (0.05f64.powi(2) + 0.01f64.powi(2)).sqrt()).abs() < 1e-3);
    }
}
