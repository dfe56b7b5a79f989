//! Stable-ground statistics of a difference (the dissertation's Table 4), the IHO S-44-style
//! check, and the elevation-change distributions.
//!
//! Stable cells are the compared cells classified 0. Over them: count, mean, median, std,
//! RMS, NMAD of Δ and the median and p95 of |Δ|; the fraction of compared cells flagged
//! (false change where nothing changed); the fraction of stable cells beyond 1.96 σ_Δ with
//! the per-cell test alone (the calibration check) for σ_Δ and for the uncalibrated model.
//! IHO: the share of compared cells with |Δ| ≤ TVU(d) = √(a² + (b·d)²), d the depth of `from`.

use seachange_core::robust::{median, quantile};
use serde::Serialize;

/// One method's statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Statistics {
    /// Cells where both maps have data.
    pub compared_cells: u64,
    /// Cells classified lowering or raising.
    pub flagged_cells: u64,
    /// flagged / compared.
    pub flagged_fraction: f64,
    /// Stable (unflagged) cells.
    pub stable_cells: u64,
    /// Mean Δ on stable cells, m.
    pub stable_mean_m: f64,
    /// Median Δ, m.
    pub stable_median_m: f64,
    /// Standard deviation of Δ, m.
    pub stable_std_m: f64,
    /// RMS of Δ, m.
    pub stable_rms_m: f64,
    /// NMAD of Δ, m.
    pub stable_nmad_m: f64,
    /// Median |Δ|, m.
    pub stable_abs_median_m: f64,
    /// 95th percentile of |Δ|, m.
    pub stable_abs_p95_m: f64,
    /// Median σ_Δ on stable cells, m.
    pub stable_sigma_median_m: f64,
    /// Stable cells with |Δ| > 1.96 σ_Δ (per-cell test, before coherence), fraction.
    pub beyond_1_96_sigma: f64,
    /// The same with the uncalibrated error model.
    pub beyond_1_96_sigma_model: f64,
    /// Compared cells with |Δ| within the IHO TVU, fraction.
    pub within_tvu: f64,
}

/// NMAD of the finite values `v` about their median `m`: `seachange_core::robust::nmad`
/// without sorting `v` again.
fn nmad_about(v: &[f64], m: f64) -> f64 {
    1.4826 * median(v.iter().map(|x| (x - m).abs()))
}

/// Statistics of `change` classified as `class`, with σ `sigma` and the model σ.
pub fn statistics(
    change: &[f32],
    sigma: &[f32],
    sigma_model: &[f32],
    class: &[f32],
    from_elevation: &[f32],
    tvu: (f64, f64),
) -> Statistics {
    let mut stable = Vec::new();
    let (mut compared, mut flagged, mut beyond, mut beyond_model, mut within) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    for i in 0..change.len() {
        let d = f64::from(change[i]);
        if !d.is_finite() || !class[i].is_finite() {
            continue;
        }
        compared += 1;
        let depth = -f64::from(from_elevation[i]);
        if d.abs() <= (tvu.0 * tvu.0 + (tvu.1 * depth).powi(2)).sqrt() {
            within += 1;
        }
        if class[i] != 0.0 {
            flagged += 1;
            continue;
        }
        stable.push(d);
        if d.abs() > 1.96 * f64::from(sigma[i]) {
            beyond += 1;
        }
        if d.abs() > 1.96 * f64::from(sigma_model[i]) {
            beyond_model += 1;
        }
    }
    let n = stable.len() as f64;
    let frac = |k: u64, of: f64| if of > 0.0 { k as f64 / of } else { f64::NAN };
    let mean = stable.iter().sum::<f64>() / n;
    let var = stable.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    // Selection quantiles (the same values as of the sorted samples, without the sorts).
    let stable_median = quantile(stable.iter().copied(), 0.5);
    let abs: Vec<f64> = stable.iter().map(|d| d.abs()).collect();
    let sig = quantile(
        (0..change.len())
            .filter(|&i| class[i] == 0.0 && change[i].is_finite())
            .map(|i| f64::from(sigma[i])),
        0.5,
    );
    Statistics {
        compared_cells: compared,
        flagged_cells: flagged,
        flagged_fraction: frac(flagged, compared as f64),
        stable_cells: stable.len() as u64,
        stable_mean_m: mean,
        stable_median_m: stable_median,
        stable_std_m: var.sqrt(),
        stable_rms_m: (stable.iter().map(|d| d * d).sum::<f64>() / n).sqrt(),
        stable_nmad_m: nmad_about(&stable, stable_median),
        stable_abs_median_m: quantile(abs.iter().copied(), 0.5),
        stable_abs_p95_m: quantile(abs.iter().copied(), 0.95),
        stable_sigma_median_m: sig,
        beyond_1_96_sigma: frac(beyond, n),
        beyond_1_96_sigma_model: frac(beyond_model, n),
        within_tvu: frac(within, compared as f64),
    }
}

/// One histogram bin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Bin {
    /// Lower edge, m.
    pub low_m: f64,
    /// Upper edge, m.
    pub high_m: f64,
    /// Area of all compared cells in the bin, m².
    pub area_raw_m2: f64,
    /// Their volume |Δ|·a, m³.
    pub volume_raw_m3: f64,
    /// Area of significant cells, m².
    pub area_thresholded_m2: f64,
    /// Their volume, m³.
    pub volume_thresholded_m3: f64,
}

/// Areal and volumetric elevation-change distribution on bins of `bin_m` over ±`range_m`
/// (values beyond fall into the end bins).
pub fn histogram(change: &[f32], class: &[f32], cell_m: f64, bin_m: f64, range_m: f64) -> Vec<Bin> {
    let half = (range_m / bin_m).ceil() as i64;
    let mut bins: Vec<Bin> = (-half..half)
        .map(|k| Bin {
            low_m: k as f64 * bin_m,
            high_m: (k + 1) as f64 * bin_m,
            ..Bin::default()
        })
        .collect();
    let a = cell_m * cell_m;
    for i in 0..change.len() {
        let d = f64::from(change[i]);
        if !d.is_finite() || !class[i].is_finite() {
            continue;
        }
        let k = ((d / bin_m).floor() as i64 + half).clamp(0, 2 * half - 1) as usize;
        let b = &mut bins[k];
        b.area_raw_m2 += a;
        b.volume_raw_m3 += a * d.abs();
        if class[i] != 0.0 {
            b.area_thresholded_m2 += a;
            b.volume_thresholded_m3 += a * d.abs();
        }
    }
    bins
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_statistics_equal_the_sorted_ones() {
        use seachange_core::robust::{nmad, quantile_sorted, sorted_finite};
        let v: Vec<f64> = (0..2001u64)
            .map(|i| ((i * 7919) % 613) as f64 * 0.25e-3 - 0.07)
            .collect();
        let sorted = sorted_finite(v.iter().copied());
        let m = quantile(v.iter().copied(), 0.5);
        assert_eq!(m, quantile_sorted(&sorted, 0.5));
        assert_eq!(nmad_about(&v, m), nmad(v.iter().copied()));
        assert!(nmad_about(&[], f64::NAN).is_nan());
    }

    #[test]
    fn stats_and_histogram_by_hand() {
        let change = [0.01f32, -0.01, 0.02, 0.5, f32::NAN];
        let class = [0.0f32, 0.0, 0.0, 1.0, f32::NAN];
        let sigma = [0.01f32; 5];
        let elev = [-10.0f32; 5];
        let s = statistics(&change, &sigma, &sigma, &class, &elev, (0.15, 0.0075));
        assert_eq!(
            (s.compared_cells, s.flagged_cells, s.stable_cells),
            (4, 1, 3)
        );
        assert!((s.stable_median_m - 0.01).abs() < 1e-7);
        assert!((s.beyond_1_96_sigma - 1.0 / 3.0).abs() < 1e-9);
        // TVU at 10 m: √(0.15² + 0.075²) = 0.168 → 0.5 is outside.
        assert!((s.within_tvu - 0.75).abs() < 1e-9);
        let h = histogram(&change, &class, 0.1, 0.01, 0.1);
        assert_eq!(h.len(), 20);
        let total: f64 = h.iter().map(|b| b.area_raw_m2).sum();
        assert!((total - 0.04).abs() < 1e-12);
        // 0.5 clamps into the top bin.
        assert!((h[19].area_thresholded_m2 - 0.01).abs() < 1e-12);
    }
}
