//! Calibration of the gap-filled surface's uncertainty by leave-out cross-validation: hide a
//! seeded random subset of observed cells, interpolate them from the rest with the same rule as
//! the fill ([`cross_validation_samples`]), and fit the roughness rate k of
//! σ² = Σwᵢuᵢ² + (k·d)² on half of the samples so that 95 % of |error| ≤ 1.96σ, testing the
//! coverage on the other half ([`calibrate`]). The method is described in
//! [`crate::gapfill`]'s module docs.

use crate::GridError;
use crate::gapfill::{
    CV_HIDE_FRACTION, Calibration, FillParams, TILE, Z95, fillable, interpolate_cells,
    max_run_cells,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seachange_core::grid::GridSpec;

/// The q-quantile order statistic (⌈q·n⌉-th smallest) of `v`; NaN when empty.
fn order_statistic(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

/// One cross-validation sample: the estimate at a hidden cell and its observed value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvSample {
    /// z_interp − z_obs, m.
    pub error_m: f64,
    /// Σ wᵢuᵢ² + u_obs², m².
    pub variance_m2: f64,
    /// Distance to the nearest observed (not hidden) cell, m.
    pub nearest_m: f64,
}

/// Fit k on the even-indexed samples and test it on the odd-indexed ones (see module docs).
pub fn calibrate(samples: &[CvSample]) -> Calibration {
    let need = |s: &CvSample| {
        let excess = (s.error_m / Z95).powi(2) - s.variance_m2;
        if excess <= 0.0 {
            0.0
        } else if s.nearest_m > 0.0 {
            excess.sqrt() / s.nearest_m
        } else {
            f64::INFINITY
        }
    };
    let fit: Vec<f64> = samples.iter().step_by(2).map(need).collect();
    let fit_cells = fit.len();
    let k = order_statistic(fit, 0.95);
    let k = if k.is_finite() { k } else { 0.0 };
    let test: Vec<&CvSample> = samples.iter().skip(1).step_by(2).collect();
    let inside = test
        .iter()
        .filter(|s| s.error_m.abs() <= Z95 * (s.variance_m2 + (k * s.nearest_m).powi(2)).sqrt())
        .count();
    let coverage = if test.is_empty() {
        f64::NAN
    } else {
        inside as f64 / test.len() as f64
    };
    let rms_error_m = if samples.is_empty() {
        f64::NAN
    } else {
        (samples.iter().map(|s| s.error_m * s.error_m).sum::<f64>() / samples.len() as f64).sqrt()
    };
    Calibration {
        roughness_rate_m_per_m: k,
        fit_cells,
        test_cells: test.len(),
        coverage,
        rms_error_m,
    }
}

/// Hide a seeded random subset of observed cells and interpolate them from the rest with the
/// same rule; the samples in draw order.
pub fn cross_validation_samples(
    spec: &GridSpec,
    elev: &[f32],
    sigma: &[f32],
    mask: &[bool],
    p: &FillParams,
) -> Result<Vec<CvSample>, GridError> {
    if p.cv_cells == 0 || max_run_cells(p.max_gap_m, spec.cell_m) == 0 || spec.cols == 0 {
        return Ok(Vec::new());
    }
    let tcols = spec.cols.div_ceil(TILE);
    let trows = spec.rows.div_ceil(TILE);
    let mut tiles: Vec<usize> = (0..trows * tcols).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed ^ 0x6761_7066_696c_6c00);
    tiles.shuffle(&mut rng);
    let mut hidden = Vec::new();
    for t in tiles {
        if hidden.len() >= p.cv_cells {
            break;
        }
        let (tr, tc) = (t / tcols, t % tcols);
        for r in tr * TILE..((tr + 1) * TILE).min(spec.rows) {
            for c in tc * TILE..((tc + 1) * TILE).min(spec.cols) {
                let i = r * spec.cols + c;
                if mask[i] && rng.gen_bool(CV_HIDE_FRACTION) {
                    hidden.push(i);
                }
            }
        }
    }
    hidden.truncate(p.cv_cells);
    let mut reduced = mask.to_vec();
    for &i in &hidden {
        reduced[i] = false;
    }
    let targets: Vec<usize> = hidden
        .into_iter()
        .filter(|&i| fillable(spec, &reduced, i / spec.cols, i % spec.cols, p.max_gap_m))
        .collect();
    let est = interpolate_cells(spec, elev, sigma, &reduced, &targets, p.max_gap_m)?;
    Ok(targets
        .iter()
        .zip(est)
        .filter_map(|(&i, e)| {
            let e = e?;
            let u = f64::from(sigma[i]);
            let u2 = if u.is_finite() { u * u } else { 0.0 };
            Some(CvSample {
                error_m: e.elevation_m - f64::from(elev[i]),
                variance_m2: e.variance_nn_m2 + u2,
                nearest_m: e.nearest_m,
            })
        })
        .collect())
}
