//! The χ² distribution: CDF and its exact inverse for any degrees of freedom.
//!
//! `P(k/2, x/2)`, the regularized lower incomplete gamma function, by its power series below
//! `a + 1` and by Lentz's continued fraction for the upper tail above it (Numerical Recipes
//! §6.2); `ln Γ` by the Lanczos approximation (g = 7, 9 terms, ~1e-15). The quantile brackets
//! the root and refines it by Newton steps kept inside the bracket (bisection when a step
//! leaves it), solving on the upper tail for p > ½ so that 0.999999 keeps its digits.

use crate::robust::normal_quantile;

const LANCZOS: [f64; 9] = [
    0.999_999_999_999_809_9,
    676.520_368_121_885_1,
    -1_259.139_216_722_402_8,
    771.323_428_777_653_1,
    -176.615_029_162_140_6,
    12.507_343_278_686_905,
    -0.138_571_095_265_720_12,
    9.984_369_578_019_572e-6,
    1.505_632_735_149_311_6e-7,
];

/// ln Γ(a) for a > 0.
pub fn ln_gamma(a: f64) -> f64 {
    if a < 0.5 {
        // Reflection: Γ(a) Γ(1 − a) = π / sin(πa).
        let pi = std::f64::consts::PI;
        return (pi / (pi * a).sin()).ln() - ln_gamma(1.0 - a);
    }
    let a = a - 1.0;
    let t = a + 7.5;
    let mut s = LANCZOS[0];
    for (i, c) in LANCZOS.iter().enumerate().skip(1) {
        s += c / (a + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (a + 0.5) * t.ln() - t + s.ln()
}

/// (P(a, x), Q(a, x) = 1 − P): the regularized incomplete gamma functions, each computed
/// directly on its own side so neither loses digits to cancellation.
fn incomplete_gamma(a: f64, x: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    let log_prefix = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut term, mut sum, mut n) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        let p = (sum.ln() + log_prefix).exp().min(1.0);
        (p, 1.0 - p)
    } else {
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let step = d * c;
            h *= step;
            if (step - 1.0).abs() < 1e-16 {
                break;
            }
        }
        let q = (h.ln() + log_prefix).exp().min(1.0);
        (1.0 - q, q)
    }
}

/// χ² CDF with `dof` degrees of freedom at `x` (0 for x ≤ 0; NaN for dof = 0 or NaN x).
pub fn chi2_cdf(dof: usize, x: f64) -> f64 {
    if dof == 0 || x.is_nan() {
        return f64::NAN;
    }
    incomplete_gamma(0.5 * dof as f64, 0.5 * x).0
}

/// χ² survival function 1 − CDF, accurate far into the upper tail.
pub fn chi2_sf(dof: usize, x: f64) -> f64 {
    if dof == 0 || x.is_nan() {
        return f64::NAN;
    }
    incomplete_gamma(0.5 * dof as f64, 0.5 * x).1
}

fn chi2_pdf(dof: usize, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let a = 0.5 * dof as f64;
    ((a - 1.0) * x.ln() - 0.5 * x - a * std::f64::consts::LN_2 - ln_gamma(a)).exp()
}

/// The χ² quantile: the x with CDF(x) = p, for dof ≥ 1 and p in (0, 1), to a relative 1e-12;
/// NaN outside that domain (like [`normal_quantile`]).
///
/// # Examples
///
/// ```
/// use seachange_core::chi2::{chi2_cdf, chi2_quantile};
/// // The 99 % point of χ² with 2 degrees of freedom (a 2-D NEES gate): −2 ln 0.01.
/// let q = chi2_quantile(2, 0.99);
/// assert!((q - 9.2103).abs() < 1e-3);
/// assert!((chi2_cdf(2, q) - 0.99).abs() < 1e-9);
/// ```
pub fn chi2_quantile(dof: usize, p: f64) -> f64 {
    if dof == 0 || !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    let k = dof as f64;
    // Residual on the side where p keeps its digits: CDF − p, or (1 − p) − SF.
    let upper = p > 0.5;
    let residual = |x: f64| {
        if upper {
            (1.0 - p) - chi2_sf(dof, x)
        } else {
            chi2_cdf(dof, x) - p
        }
    };
    // Wilson–Hilferty start, then a bracket [lo, hi] with residual(lo) < 0 < residual(hi).
    let h = 2.0 / (9.0 * k);
    let wh = k * (1.0 - h + normal_quantile(p) * h.sqrt()).powi(3);
    let mut x = if wh.is_finite() && wh > 0.0 { wh } else { k };
    let (mut lo, mut hi) = (0.0_f64, x);
    while residual(hi) < 0.0 {
        lo = hi;
        hi *= 2.0;
        if !hi.is_finite() {
            return f64::NAN;
        }
    }
    for _ in 0..200 {
        let r = residual(x);
        if r == 0.0 {
            return x;
        }
        if r < 0.0 {
            lo = lo.max(x);
        } else {
            hi = hi.min(x);
        }
        let pdf = chi2_pdf(dof, x);
        let newton = x - r / pdf;
        let next = if pdf > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - x).abs() <= 1e-13 * x.max(f64::MIN_POSITIVE) || hi - lo <= 1e-15 * hi {
            return next;
        }
        x = next;
    }
    x
}

/// The probability that a standard normal lies within ±`n_sigma` (0.9973 for 3), the
/// probability of an "n-σ" gate in any dimension.
pub fn sigma_probability(n_sigma: f64) -> f64 {
    chi2_cdf(1, n_sigma * n_sigma)
}

/// Above this χ²/gate a factor is rejected without waiting for the worse ones to go first.
pub const GATE_FAR_RATIO: f64 = 4.0;

/// One round of a worst-first χ² gate: of the factors beyond their gate (`beyond`: each one's
/// key and χ²/gate > 1, in a fixed order), every one beyond [`GATE_FAR_RATIO`] times its gate
/// at once, or, when there is none, the worst alone (the first of equals). One wrong factor
/// can push a good one over its gate; taking the worst out and solving again lets the good
/// one come back, while factors far beyond are wrong whatever the rest does.
pub fn gate_rejections<K: Copy>(beyond: &[(K, f64)]) -> Vec<K> {
    let far: Vec<K> = beyond
        .iter()
        .filter(|(_, r)| *r > GATE_FAR_RATIO)
        .map(|(k, _)| *k)
        .collect();
    if !far.is_empty() {
        return far;
    }
    let mut worst: Option<(K, f64)> = None;
    for &(k, r) in beyond {
        if worst.is_none_or(|w| r > w.1) {
            worst = Some((k, r));
        }
    }
    worst.map(|w| w.0).into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CDF by brute-force integration, independent of ln Γ and of the series: with x = u² the
    /// density ∝ u^(k−1) e^(−u²/2) is smooth; Simpson's rule over [0, √x] normalised by the
    /// same integral over [0, 40].
    fn oracle_cdf(dof: usize, x: f64) -> f64 {
        let f = |u: f64| u.powi(dof as i32 - 1) * (-0.5 * u * u).exp();
        let simpson = |b: f64| {
            let n = 200_000;
            let h = b / n as f64;
            let mut s = f(0.0) + f(b);
            for i in 1..n {
                s += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
            }
            s * h / 3.0
        };
        simpson(x.sqrt()) / simpson(40.0)
    }

    #[test]
    fn textbook_table_values() {
        for (dof, p, q) in [
            (2, 0.999, 13.8155),
            (3, 0.95, 7.8147),
            (1, 0.99, 6.6349),
            (4, 0.5, 3.3567),
            (1, 0.95, 3.8415),
            (4, 0.999, 18.4668),
            (10, 0.05, 3.9403),
            (30, 0.99, 50.8922),
            (1, 0.001, 1.5708e-6),
            (100, 0.5, 99.3341),
        ] {
            let x = chi2_quantile(dof, p);
            assert!(
                (x - q).abs() < 1e-4 * q.max(1.0),
                "dof {dof} p {p}: {x} vs {q}"
            );
        }
        // 3σ in one dimension is 9 exactly.
        assert!((chi2_quantile(1, sigma_probability(3.0)) - 9.0).abs() < 1e-9);
    }

    #[test]
    fn inverse_of_the_brute_force_cdf() {
        for dof in [1, 2, 3, 4, 7, 12, 25] {
            for p in [0.001, 0.05, 0.3, 0.5, 0.9, 0.99, 0.999] {
                let x = chi2_quantile(dof, p);
                let back = oracle_cdf(dof, x);
                assert!((back - p).abs() < 1e-8, "dof {dof} p {p}: x {x} → {back}");
                assert!((chi2_cdf(dof, x) - p).abs() < 1e-12, "dof {dof} p {p}");
            }
        }
    }

    #[test]
    fn far_tails_and_monotone() {
        let p = 1.0 - 1e-12;
        let x = chi2_quantile(2, p);
        // dof 2: SF = exp(−x/2) exactly.
        assert!((x + 2.0 * (1.0 - p).ln()).abs() < 1e-9, "{x}");
        assert!((chi2_sf(2, x) / (1.0 - p) - 1.0).abs() < 1e-10);
        let mut last = 0.0;
        for i in 1..200 {
            let q = chi2_quantile(5, i as f64 / 200.0);
            assert!(q > last);
            last = q;
        }
    }

    #[test]
    fn outside_the_domain() {
        assert!(chi2_quantile(0, 0.5).is_nan());
        assert!(chi2_quantile(2, 0.0).is_nan());
        assert!(chi2_quantile(2, 1.0).is_nan());
        assert!(chi2_quantile(2, f64::NAN).is_nan());
        assert_eq!(chi2_cdf(3, -1.0), 0.0);
    }

    #[test]
    fn ln_gamma_values() {
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
        assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
        assert!(ln_gamma(1.0).abs() < 1e-14);
    }

    #[test]
    fn gate_rejections_take_every_far_factor_or_the_worst() {
        assert_eq!(gate_rejections(&[(1, 1.5), (2, 4.5), (3, 9.0)]), vec![2, 3]);
        assert_eq!(gate_rejections(&[(1, 1.5), (2, 3.9), (3, 3.9)]), vec![2]);
        assert_eq!(gate_rejections::<u8>(&[]), Vec::<u8>::new());
        // Exactly four times the gate is not yet far.
        assert_eq!(gate_rejections(&[(1, 4.0), (2, 1.2)]), vec![1]);
    }
}
