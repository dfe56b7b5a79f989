//! The spatial correlation of the difference on stable ground, for the volume uncertainty.
//!
//! Empirical semivariogram along rows and columns at lags `h = k·cell`
//! (k = 1, 2, 3, 4, 6, 8, 12, …, up to half the grid):
//! `γ(h) = ½ · mean over pairs of stable cells (e_i − e_j)²`, with `e = Δ` on stable cells.
//! Model: nugget plus one spherical structure,
//! `γ(h) = c₀ + c₁ · sph(h/L)`, `sph(u) = 1.5u − 0.5u³` for u < 1, 1 beyond,
//! fitted by pair-count-weighted least squares: for each L on a log lattice (0.1–50 m) the
//! best non-negative (c₀, c₁) by linear least squares; the L with the least residual wins.
//!
//! The mean correlation of the errors of two points drawn uniformly in a disk of area A
//! (the approximation of a patch by a disk, as Rolstad et al. 2009) is
//! `ρ̄(A) = ∫₀^{2R} ρ(h) p_R(h) dh`, ρ = 1 − sph, with the disk line-picking density
//! `p_R(h) = (4h / (π R²)) · (acos(h/2R) − (h/2R)·√(1 − (h/2R)²))`, R = √(A/π),
//! by the midpoint rule on 512 steps.

use rayon::prelude::*;
use seachange_core::grid::GridSpec;

/// The fitted model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Variogram {
    /// Nugget c₀ (uncorrelated variance), m².
    pub nugget_m2: f64,
    /// Sill of the correlated part c₁, m².
    pub correlated_m2: f64,
    /// Range L, m.
    pub range_m: f64,
    /// Pairs used.
    pub pairs: u64,
}

impl Variogram {
    /// Fraction of the variance that is spatially correlated (0 without data).
    pub fn correlated_fraction(&self) -> f64 {
        let t = self.nugget_m2 + self.correlated_m2;
        if t > 0.0 { self.correlated_m2 / t } else { 0.0 }
    }
}

fn sph(u: f64) -> f64 {
    if u >= 1.0 {
        1.0
    } else {
        1.5 * u - 0.5 * u * u * u
    }
}

/// Empirical semivariogram: `(lag m, γ m², pairs)`; the lags in parallel.
pub fn empirical(e: &[f32], stable: &[bool], spec: &GridSpec) -> Vec<(f64, f64, u64)> {
    let (rows, cols) = (spec.rows, spec.cols);
    let mut lags = vec![1usize, 2, 3, 4];
    while let Some(&l) = lags.last() {
        let next = l + l / 2;
        if next > rows.max(cols) / 2 {
            break;
        }
        lags.push(next);
    }
    // Δ where usable (stable and finite), NaN elsewhere: one load per cell and pair end.
    let usable: Vec<f32> = e
        .iter()
        .zip(stable)
        .map(|(&v, &s)| if s && v.is_finite() { v } else { f32::NAN })
        .collect();
    lags.par_iter()
        .filter_map(|&k| {
            let (s, n) = lag_sums(&usable, rows, cols, k);
            (n > 0).then(|| (k as f64 * spec.cell_m, 0.5 * s / n as f64, n))
        })
        .collect()
}

/// `Σ (e_i − e_j)²` and the number of pairs of finite cells of `v` (rows × cols) at lag `k`
/// along the row and along the column, row by row.
fn lag_sums(v: &[f32], rows: usize, cols: usize, k: usize) -> (f64, u64) {
    let (mut s, mut n) = (0.0f64, 0u64);
    for r in 0..rows {
        let row = &v[r * cols..(r + 1) * cols];
        if k < cols {
            let (ds, dn) = pair_sums(&row[..cols - k], &row[k..]);
            s += ds;
            n += dn;
        }
        if r + k < rows {
            let (ds, dn) = pair_sums(row, &v[(r + k) * cols..(r + k + 1) * cols]);
            s += ds;
            n += dn;
        }
    }
    (s, n)
}

/// Lanes of [`pair_sums`]: independent accumulators, so that the sum is not one chain of
/// dependent additions (and vectorises).
const LANES: usize = 8;

/// `Σ (a_i − b_i)²` (the difference in f32, squared in f64) and the count over the pairs where
/// neither is NaN; the sum in [`LANES`] fixed lanes added in order (deterministic).
fn pair_sums(a: &[f32], b: &[f32]) -> (f64, u64) {
    let mut s = [0.0f64; LANES];
    let mut n = [0u64; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail = ca.remainder().iter().zip(cb.remainder());
    for (x, y) in ca.zip(cb) {
        for j in 0..LANES {
            let d = f64::from(x[j] - y[j]);
            let ok = !d.is_nan();
            s[j] += if ok { d * d } else { 0.0 };
            n[j] += u64::from(ok);
        }
    }
    for (j, (x, y)) in tail.enumerate() {
        let d = f64::from(x - y);
        if !d.is_nan() {
            s[j] += d * d;
            n[j] += 1;
        }
    }
    (s.iter().sum(), n.iter().sum())
}

/// Fit the nugget + spherical model to an empirical semivariogram.
pub fn fit(points: &[(f64, f64, u64)]) -> Variogram {
    let pairs = points.iter().map(|p| p.2).sum();
    let mut best = Variogram {
        nugget_m2: points.first().map_or(0.0, |p| p.1),
        correlated_m2: 0.0,
        range_m: 0.0,
        pairs,
    };
    let mut best_sse = f64::INFINITY;
    for i in 0..60 {
        let l = 0.1 * (500.0f64).powf(i as f64 / 59.0);
        // Weighted normal equations for (c0, c1).
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(h, g, n) in points {
            let w = n as f64;
            let s = sph(h / l);
            a11 += w;
            a12 += w * s;
            a22 += w * s * s;
            b1 += w * g;
            b2 += w * g * s;
        }
        let det = a11 * a22 - a12 * a12;
        let (mut c0, mut c1) = if det.abs() > 1e-30 {
            ((b1 * a22 - b2 * a12) / det, (a11 * b2 - a12 * b1) / det)
        } else {
            (b1 / a11.max(1e-30), 0.0)
        };
        if c0 < 0.0 {
            c0 = 0.0;
            c1 = if a22 > 0.0 { b2 / a22 } else { 0.0 };
        }
        if c1 < 0.0 {
            c1 = 0.0;
            c0 = if a11 > 0.0 { b1 / a11 } else { 0.0 };
        }
        let sse: f64 = points
            .iter()
            .map(|&(h, g, n)| n as f64 * (g - c0 - c1 * sph(h / l)).powi(2))
            .sum();
        if sse < best_sse {
            best_sse = sse;
            best = Variogram {
                nugget_m2: c0,
                correlated_m2: c1,
                range_m: l,
                pairs,
            };
        }
    }
    best
}

/// Mean spherical correlation ρ̄ of two uniform points in a disk of area `area_m2`.
pub fn mean_correlation(area_m2: f64, range_m: f64) -> f64 {
    if area_m2.is_nan() || area_m2 <= 0.0 {
        return 1.0;
    }
    if range_m.is_nan() || range_m <= 0.0 {
        return 0.0;
    }
    let r = (area_m2 / std::f64::consts::PI).sqrt();
    let steps = 512;
    let dh = 2.0 * r / steps as f64;
    let mut acc = 0.0;
    for k in 0..steps {
        let h = (k as f64 + 0.5) * dh;
        let u = h / (2.0 * r);
        let p = 4.0 * h / (std::f64::consts::PI * r * r) * (u.acos() - u * (1.0 - u * u).sqrt());
        acc += (1.0 - sph(h / range_m)) * p * dh;
    }
    acc.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_density_integrates_to_one_and_limits_hold() {
        // Range far beyond the disk: fully correlated; tiny range: uncorrelated.
        assert!((mean_correlation(1.0, 1e6) - 1.0).abs() < 1e-3);
        assert!(mean_correlation(100.0, 1e-4) < 1e-4);
        // Against a deterministic quasi-Monte-Carlo estimate over a unit-area disk, L = 0.5 m.
        let r = (1.0 / std::f64::consts::PI).sqrt();
        let mut pts = Vec::new();
        let g = 60;
        for i in 0..g {
            for j in 0..g {
                let (x, y) = (
                    (i as f64 + 0.5) / g as f64 * 2.0 - 1.0,
                    (j as f64 + 0.5) / g as f64 * 2.0 - 1.0,
                );
                if x * x + y * y <= 1.0 {
                    pts.push((x * r, y * r));
                }
            }
        }
        let (mut s, mut n) = (0.0, 0.0);
        for a in &pts {
            for b in &pts {
                let h = ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
                s += 1.0 - sph(h / 0.5);
                n += 1.0;
            }
        }
        let brute = s / n;
        assert!(
            (mean_correlation(1.0, 0.5) - brute).abs() < 0.01,
            "{} {brute}",
            mean_correlation(1.0, 0.5)
        );
    }

    /// The variogram as first written (a test per cell and pair end), for comparison.
    fn empirical_reference(e: &[f32], stable: &[bool], spec: &GridSpec) -> Vec<(f64, f64, u64)> {
        let (rows, cols) = (spec.rows, spec.cols);
        let mut lags = vec![1usize, 2, 3, 4];
        while let Some(&l) = lags.last() {
            let next = l + l / 2;
            if next > rows.max(cols) / 2 {
                break;
            }
            lags.push(next);
        }
        let ok = |k: usize| stable[k] && e[k].is_finite();
        lags.iter()
            .filter_map(|&k| {
                let (mut s, mut n) = (0.0f64, 0u64);
                for r in 0..rows {
                    for c in 0..cols {
                        let i = r * cols + c;
                        if !ok(i) {
                            continue;
                        }
                        if c + k < cols && ok(i + k) {
                            s += f64::from(e[i] - e[i + k]).powi(2);
                            n += 1;
                        }
                        if r + k < rows && ok(i + k * cols) {
                            s += f64::from(e[i] - e[i + k * cols]).powi(2);
                            n += 1;
                        }
                    }
                }
                (n > 0).then(|| (k as f64 * spec.cell_m, 0.5 * s / n as f64, n))
            })
            .collect()
    }

    #[test]
    fn empirical_equals_the_cell_by_cell_reference() {
        let spec = GridSpec::at_origin(37, 53, 0.05);
        let e: Vec<f32> = (0..spec.len())
            .map(|i| match i % 17 {
                3 => f32::NAN,
                5 => f32::INFINITY,
                _ => ((i * 7919) % 101) as f32 * 1e-3 - 0.05,
            })
            .collect();
        let stable: Vec<bool> = (0..spec.len()).map(|i| i % 11 != 4).collect();
        let (fast, slow) = (
            empirical(&e, &stable, &spec),
            empirical_reference(&e, &stable, &spec),
        );
        assert_eq!(fast.len(), slow.len());
        for (f, s) in fast.iter().zip(&slow) {
            // The same pairs; the sums in another order (lanes), so equal to rounding.
            assert_eq!((f.0, f.2), (s.0, s.2));
            assert!((f.1 - s.1).abs() <= 1e-12 * s.1.abs(), "{f:?} {s:?}");
        }
    }

    #[test]
    fn fit_recovers_a_model() {
        let pts: Vec<(f64, f64, u64)> = (1..40)
            .map(|k| {
                let h = k as f64 * 0.1;
                (h, 1e-4 + 4e-4 * sph(h / 1.5), 1000)
            })
            .collect();
        let v = fit(&pts);
        assert!((v.nugget_m2 - 1e-4).abs() < 2e-5, "{v:?}");
        assert!((v.correlated_m2 - 4e-4).abs() < 4e-5, "{v:?}");
        assert!((v.range_m - 1.5).abs() < 0.2, "{v:?}");
    }
}
