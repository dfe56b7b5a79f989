//! Robust kernels applied to the whitened residual `r` (squared norm `s = |r|²`).
//!
//! The cost of a factor is `½ ρ(s)`; the solver uses iteratively re-weighted least squares,
//! scaling the whitened residual and Jacobian by `√w` with `w = ρ'(s)`:
//!
//! | kernel | ρ(s) | w(s) |
//! |---|---|---|
//! | none | s | 1 |
//! | Huber(k) | s if √s ≤ k else 2k√s − k² | min(1, k/√s) |
//! | Cauchy(k) | k² ln(1 + s/k²) | 1/(1 + s/k²) |
//! | GNC(c̄) | truncated least squares, see [`crate::gnc`] | set by the GNC outer loop |

/// Robust kernel of a factor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Kernel {
    /// Plain least squares.
    #[default]
    None,
    /// Huber with threshold `k` on the whitened residual norm.
    Huber(f64),
    /// Cauchy (Lorentzian) with scale `k`.
    Cauchy(f64),
    /// Graduated non-convexity towards truncated least squares with inlier threshold `c̄`
    /// on the whitened residual norm (a factor with `|r| > c̄` at the end is an outlier).
    Gnc(f64),
}

impl Kernel {
    /// `ρ(s)` (so that the factor cost is `½ ρ(s)`). GNC factors are costed with the weight
    /// the outer loop assigned (`gnc_weight · s`).
    pub fn rho(&self, s: f64, gnc_weight: f64) -> f64 {
        match *self {
            Kernel::None => s,
            Kernel::Huber(k) => {
                let r = s.sqrt();
                if r <= k { s } else { 2.0 * k * r - k * k }
            }
            Kernel::Cauchy(k) => {
                let k2 = k * k;
                k2 * (s / k2).ln_1p()
            }
            Kernel::Gnc(_) => gnc_weight * s,
        }
    }

    /// IRLS weight `ρ'(s)`.
    pub fn weight(&self, s: f64, gnc_weight: f64) -> f64 {
        match *self {
            Kernel::None => 1.0,
            Kernel::Huber(k) => {
                let r = s.sqrt();
                if r <= k { 1.0 } else { k / r }
            }
            Kernel::Cauchy(k) => 1.0 / (1.0 + s / (k * k)),
            Kernel::Gnc(_) => gnc_weight,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_derivatives_of_rho() {
        for k in [Kernel::None, Kernel::Huber(1.3), Kernel::Cauchy(0.7)] {
            for s in [0.1, 1.0, 4.0, 30.0] {
                let h = 1e-6;
                let d = (k.rho(s + h, 1.0) - k.rho(s - h, 1.0)) / (2.0 * h);
                assert!((d - k.weight(s, 1.0)).abs() < 1e-6, "{k:?} s={s}");
            }
        }
    }

    #[test]
    fn huber_is_quadratic_inside() {
        assert_eq!(Kernel::Huber(2.0).rho(1.0, 1.0), 1.0);
        assert!((Kernel::Huber(2.0).rho(16.0, 1.0) - 12.0).abs() < 1e-12);
    }
}
