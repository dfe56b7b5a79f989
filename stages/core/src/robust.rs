//! Order statistics shared by the stages: quantiles, median, NMAD, and the standard normal
//! distribution (CDF and quantile) used for significance tests.
//!
//! * `quantile_sorted(v, q)`: linear interpolation between order statistics,
//!   position `q·(n − 1)` (the "type 7" definition of R and NumPy's default).
//! * NMAD = 1.4826 · median |xᵢ − median x|, a robust σ (equals σ for Gaussian data).
//! * Φ(x) = ½ erfc(−x/√2) with erfc from the Chebyshev-fitted rational approximation of
//!   Numerical Recipes (fractional error < 1.2·10⁻⁷ everywhere); Φ⁻¹ by Newton iteration on Φ
//!   from a logistic start, to 1e-12.

/// The `q` quantile (0–1) of ascending `v`; NaN when empty.
pub fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let i = pos.floor() as usize;
    let j = (i + 1).min(v.len() - 1);
    let f = pos - i as f64;
    v[i] + f * (v[j] - v[i])
}

/// Finite values of `v`, sorted ascending.
pub fn sorted_finite(v: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    out.sort_by(f64::total_cmp);
    out
}

/// The `q` quantile of the finite values of `v` (the same value as
/// `quantile_sorted(&sorted_finite(v), q)`), by selection in O(n) instead of a sort; NaN when
/// there are none.
pub fn quantile(v: impl IntoIterator<Item = f64>, q: f64) -> f64 {
    let mut x: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    if x.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (x.len() - 1) as f64;
    let i = pos.floor() as usize;
    let f = pos - i as f64;
    let (_, vi, right) = x.select_nth_unstable_by(i, f64::total_cmp);
    let vi = *vi;
    // The next order statistic is the smallest value right of the i-th.
    let vj = right.iter().copied().fold(f64::INFINITY, f64::min);
    if vj.is_finite() {
        vi + f * (vj - vi)
    } else {
        vi
    }
}

/// Median of the finite values; NaN when there are none.
///
/// # Examples
///
/// ```
/// use seachange_core::robust::{median, nmad};
/// assert_eq!(median([3.0, 1.0, f64::NAN, 2.0]), 2.0); // NaN is ignored
/// // One gross outlier barely moves the robust σ: 1.4826 × median |x − 2|.
/// assert!((nmad([1.0, 2.0, 3.0, 2.0, 100.0]) - 1.4826).abs() < 1e-12);
/// ```
pub fn median(v: impl IntoIterator<Item = f64>) -> f64 {
    quantile(v, 0.5)
}

/// Normalised median absolute deviation of the finite values (a robust σ); NaN when empty.
pub fn nmad(v: impl IntoIterator<Item = f64>) -> f64 {
    let s = sorted_finite(v);
    let m = quantile_sorted(&s, 0.5);
    1.4826 * median(s.iter().map(|x| (x - m).abs()))
}

/// Complementary error function (Numerical Recipes' `erfcc`, |relative error| < 1.2·10⁻⁷).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Standard normal CDF Φ(x).
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// Standard normal quantile Φ⁻¹(p) for p in (0, 1); ±∞ at the ends, NaN outside.
pub fn normal_quantile(p: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    // Logistic start (Φ ≈ 1/(1 + e^(−1.702 x))), then Newton on Φ(x) − p.
    let mut x = (p / (1.0 - p)).ln() / 1.702;
    for _ in 0..60 {
        let pdf = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        if pdf < 1e-300 {
            break;
        }
        let step = (normal_cdf(x) - p) / pdf;
        x -= step.clamp(-2.0, 2.0);
        if step.abs() < 1e-12 {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_quantile_equals_the_sorted_one() {
        // A deterministic scrambled sample with ties, NaNs and infinities.
        let v: Vec<f64> = (0..1001u64)
            .map(|i| match i % 97 {
                0 => f64::NAN,
                1 => f64::INFINITY,
                _ => ((i * 7919) % 613) as f64 * 0.25 - 40.0,
            })
            .collect();
        let sorted = sorted_finite(v.iter().copied());
        for q in [0.0, 0.01, 0.25, 0.5, 0.8, 0.95, 0.999, 1.0] {
            assert_eq!(
                quantile(v.iter().copied(), q),
                quantile_sorted(&sorted, q),
                "q {q}"
            );
        }
        for n in 1..6 {
            let w: Vec<f64> = (0..n).map(|k| (k * 3 % 5) as f64).collect();
            let s = sorted_finite(w.iter().copied());
            assert_eq!(
                quantile(w.iter().copied(), 0.5),
                quantile_sorted(&s, 0.5),
                "n {n}"
            );
        }
        assert!(quantile([f64::NAN], 0.5).is_nan());
    }

    #[test]
    fn quantiles_median_nmad() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&v, 0.5), 2.5);
        assert_eq!(quantile_sorted(&v, 1.0), 4.0);
        assert!(quantile_sorted(&[], 0.5).is_nan());
        assert_eq!(median([3.0, f64::NAN, 1.0, 2.0]), 2.0);
        // NMAD of {-1, 0, 1}: MAD = 1.
        assert!((nmad([-1.0, 0.0, 1.0]) - 1.4826).abs() < 1e-12);
    }

    #[test]
    fn normal_distribution_matches_tables() {
        // Textbook values: Φ(1.959964) = 0.975, Φ(1) = 0.841344746, Φ(−3) = 0.001349898.
        assert!((normal_cdf(1.959_964) - 0.975).abs() < 1e-6);
        assert!((normal_cdf(1.0) - 0.841_344_746).abs() < 1e-6);
        assert!((normal_cdf(-3.0) - 0.001_349_898).abs() < 1e-7);
        assert!((normal_quantile(0.975) - 1.959_964).abs() < 1e-5);
        assert!((normal_quantile(0.5)).abs() < 1e-6);
        assert!((normal_quantile(0.001_349_898) + 3.0).abs() < 1e-4);
        assert!(normal_quantile(1.5).is_nan());
    }
}
