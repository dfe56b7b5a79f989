//! The lattice-phase term of the registration's error.
//!
//! The registration interpolates submap `a` bilinearly between its cell centres at the points
//! of `b`. With cell noise `σ_c` in `a`, the expected cost `E C(t)` holds, besides the signal
//! `tᵀ A t` (`A = Σ g gᵀ`, cost units), the interpolated noise `σ_c² Σ_k w(u_k) w(v_k)` with
//! `w(u) = (1 − u)² + u² = ½ + 2(u − ½)²` of the sub-cell position `(u, v)` of `b`'s point `k`
//! in `a`'s lattice. `b`'s points sit near its own cell centres, so all `u_k` move together
//! with `t` and the cost prefers the offsets where `b`'s points fall midway between `a`'s
//! centres: near that lock the noise term is `L |t − t₀|²`, `L = nσ_c²/h²` (both axes at
//! `w = ½`), with `t₀ = h(½ − φ)` for the sub-cell phase `φ` of the true offset, and it repeats
//! every cell. Minimising `tᵀ A t + L|t − t₀|²` gives `t = (A + L)⁻¹ L t₀`; over a uniform phase
//! (`Cov t₀ = h²/12`) the error along a principal axis of `A` (eigenvalue `A_u`) has the
//! standard deviation
//!
//! ```text
//! σ_lattice,u = L/(A_u + L) · h/√12
//! ```
//!
//! which the predicted 1-σ adds in quadrature to the Cramér–Rao term `1/√λ_u`
//! (`A_u = λ_u σ_r²/η`). `A_u/L = mean(g_u²)·h²/σ_c²` is the squared ratio of the terrain's
//! RMS height change across one cell to the cell noise. Where it is small the registration
//! cannot tell cells apart: in the validation experiment (docs/matchability.md) accepted
//! registrations with `A_u/L < ¼` (`L/(A_u + L) > 0.8`) erred by several cells (0.1–0.5 m on
//! a 10 cm lattice) while those above it stayed within their predicted σ, so a direction with
//! `A_u ≤ min_lock_ratio·L` is reported unobserved ([`Lattice::holds`]).

/// The lattice-lock model of one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    /// Lock stiffness `L = nσ_c²/h²`, cost units (m² per m²).
    pub stiffness: f64,
    /// `σ_r²/η`: cost units per unit of information, m².
    pub cost_per_information_m2: f64,
    /// Cell `h`, m.
    pub cell_m: f64,
}

impl Lattice {
    /// The model of `cells` cells of `cell_m` with cell-height 1-σ `cell_sigma_m`, for an
    /// information computed with residual σ `residual_sigma_m` and effective-sample factor `eta`.
    pub fn new(
        cells: usize,
        cell_m: f64,
        cell_sigma_m: f64,
        residual_sigma_m: f64,
        eta: f64,
    ) -> Lattice {
        Lattice {
            stiffness: cells as f64 * cell_sigma_m * cell_sigma_m / (cell_m * cell_m),
            cost_per_information_m2: residual_sigma_m * residual_sigma_m / eta.max(1e-12),
            cell_m,
        }
    }

    /// The terrain's cost curvature `A_u` along an axis of information `lambda_per_m2`.
    fn signal(&self, lambda_per_m2: f64) -> f64 {
        (lambda_per_m2 * self.cost_per_information_m2).max(0.0)
    }

    /// Whether the terrain holds the estimate in the right cell: `A_u > min_ratio·L`.
    pub fn holds(&self, lambda_per_m2: f64, min_ratio: f64) -> bool {
        self.signal(lambda_per_m2) > min_ratio * self.stiffness
    }

    /// `σ_lattice,u`, m (0 without cell noise).
    pub fn sigma_m(&self, lambda_per_m2: f64) -> f64 {
        let l = self.stiffness;
        if l.is_nan() || l <= 0.0 {
            return 0.0;
        }
        l / (self.signal(lambda_per_m2) + l) * self.cell_m / 12f64.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits() {
        let m = Lattice::new(1600, 0.1, 0.01, 0.012, 0.7);
        // No signal: a uniform error over the cell, and not held.
        assert!((m.sigma_m(0.0) - 0.1 / 12f64.sqrt()).abs() < 1e-12);
        assert!(!m.holds(0.0, 0.25));
        // Signal equal to the lock stiffness: half of it, held.
        let l = 1600.0 * 1e-4 / 0.01;
        let lambda = l * 0.7 / (0.012 * 0.012);
        assert!((m.sigma_m(lambda) - 0.05 / 12f64.sqrt()).abs() < 1e-12);
        assert!(m.holds(lambda, 0.25) && !m.holds(0.24 * lambda, 0.25));
        // Noise-free cells: nothing, and always held.
        let clean = Lattice::new(1600, 0.1, 0.0, 0.012, 0.7);
        assert_eq!(clean.sigma_m(1e4), 0.0);
        assert!(clean.holds(1e-9, 0.25));
    }
}
