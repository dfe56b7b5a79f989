//! The residual noise model of the prediction: what two independent surveys of the same
//! window leave in the registration's height residual `r = z_b − h_a(p)`.
//!
//! With independent cell heights of 1-σ `σ_c` in both submaps and `h_a` bilinear between the
//! centres of `a`'s cells at a point uniformly placed in a cell, `Var r = σ_c²(1 + (2/3)²) =
//! (13/9)σ_c²`. Neighbouring residuals share `a`'s cells: with independent sub-cell positions
//! the lag-one covariance is `σ_c²·E[u(1−u')]·E[(1−v)(1−v') + vv'] = σ_c²/8`, so
//! `ρ = (1/8)/(13/9) = 9/104 ≈ 0.087` ([`MODEL_LAG_ONE`]). The bilinear gradient of one surface
//! has per-axis noise variance `v_g = 2σ_c²·E[(1−u)² + u²]/h² = (4/3)σ_c²/h²` for cell `h`
//! (the quantity `seachange-slam`'s noise-floor test estimates from `E|g_a − g_b|² = 4v_g`).

use seachange_slam::registration::effective_sample_factor;

/// Lag-one residual correlation of the model (independent cell noise, bilinear interpolation).
pub const MODEL_LAG_ONE: f64 = 9.0 / 104.0;

/// Residual variance over one surface's cell variance, `1 + (2/3)²`.
const RESIDUAL_OVER_CELL_VARIANCE: f64 = 13.0 / 9.0;

/// Registration residual statistics of a pair of surveys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// 1-σ of the height residual at the finest level, m.
    pub residual_sigma_m: f64,
    /// Lag-one correlation of the residuals along rows and columns.
    pub lag_one: f64,
}

impl NoiseModel {
    /// The effective-sample factor `η` (the same formula as the registration).
    pub fn effective_sample_factor(&self) -> f64 {
        effective_sample_factor(self.lag_one, self.lag_one)
    }

    /// Residual variance at pyramid level `level` (cells averaging `4^level` finest cells), m².
    pub fn residual_variance_m2(&self, level: usize) -> f64 {
        let shrink = f64::from(1u32 << (2 * level.min(15)));
        self.residual_sigma_m * self.residual_sigma_m / shrink
    }

    /// One surface's cell-height 1-σ, m.
    pub fn cell_sigma_m(&self) -> f64 {
        self.residual_sigma_m / RESIDUAL_OVER_CELL_VARIANCE.sqrt()
    }

    /// Per-axis variance of one surface's bilinear gradient on cells of `cell_m`.
    pub fn gradient_noise_variance(&self, cell_m: f64) -> f64 {
        let s = self.cell_sigma_m();
        4.0 / 3.0 * s * s / (cell_m * cell_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_values() {
        let n = NoiseModel {
            residual_sigma_m: 0.013,
            lag_one: MODEL_LAG_ONE,
        };
        let c = n.cell_sigma_m();
        assert!((c * c * 13.0 / 9.0 - 0.013 * 0.013).abs() < 1e-15);
        assert!((n.residual_variance_m2(1) - 0.013 * 0.013 / 4.0).abs() < 1e-15);
        let eta = n.effective_sample_factor();
        let one = (1.0 - MODEL_LAG_ONE) / (1.0 + MODEL_LAG_ONE);
        assert!((eta - one * one).abs() < 1e-12 && eta > 0.7 && eta < 0.72);
        assert!((n.gradient_noise_variance(0.1) - 4.0 / 3.0 * c * c / 0.01).abs() < 1e-12);
    }
}
