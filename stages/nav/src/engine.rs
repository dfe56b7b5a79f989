//! The extended Kalman filter engine and the conditional dead-reckoning accumulator that runs
//! beside it (see the crate docs for the maths).

use crate::model::{Mat12, ProcessNoise, Vec12, process_cov, propagate_cov, propagate_state};
use nalgebra::{SMatrix, SVector};
use seachange_core::frames::wrap_pi;
use seachange_core::state::{ANGLES, HEADING};

/// Outcome of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateOutcome {
    /// Applied; squared Mahalanobis distance of the innovation.
    Applied(f64),
    /// Rejected by the chi-square gate.
    Gated(f64),
    /// Innovation covariance not positive definite (skipped).
    Singular,
}

/// Symmetrise in place.
pub fn symmetrize(p: &mut Mat12) {
    for i in 0..12 {
        for j in (i + 1)..12 {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

/// Wrap the angle components of a state vector.
pub fn wrap_angles(x: &mut Vec12) {
    for &i in &ANGLES {
        x[i] = wrap_pi(x[i]);
    }
}

/// Kalman gain shared by the filter and the
/// conditional accumulator. Returns (K, S⁻¹) or `None` when S is not positive definite.
fn gain<const M: usize>(
    p: &Mat12,
    h: &SMatrix<f64, M, 12>,
    r: &SMatrix<f64, M, M>,
) -> Option<(SMatrix<f64, 12, M>, SMatrix<f64, M, M>)> {
    let pht = p * h.transpose();
    let s = h * pht + r;
    let s_inv = s.cholesky()?.inverse();
    Some((pht * s_inv, s_inv))
}

/// Covariance update `P − K (H P)`, symmetrised (the short form: the gain is optimal, so it
/// equals the Joseph form up to rounding; symmetrisation keeps it well conditioned).
fn covariance_update<const M: usize>(
    p: &Mat12,
    k: &SMatrix<f64, 12, M>,
    h: &SMatrix<f64, M, 12>,
) -> Mat12 {
    let mut out = p - k * (h * p);
    symmetrize(&mut out);
    out
}

/// The filter state.
#[derive(Debug, Clone)]
pub struct Engine {
    /// State mean (angles wrapped).
    pub x: Vec12,
    /// Covariance.
    pub p: Mat12,
    /// Current time, s.
    pub t: f64,
    /// Process noise.
    pub noise: ProcessNoise,
}

impl Engine {
    /// Propagate to `t` (no-op when `t <= self.t`); returns Δt.
    pub fn predict_to(&mut self, t: f64) -> f64 {
        let dt = t - self.t;
        if dt > 0.0 {
            propagate_state(&mut self.x, dt);
            wrap_angles(&mut self.x);
            self.p = propagate_cov(&self.p, dt) + process_cov(&self.noise, dt);
            self.t = t;
            dt
        } else {
            0.0
        }
    }

    /// Measurement update with innovation `nu` (already wrapped where angular), Jacobian `h`
    /// and noise `r`; rejected when `νᵀ (H P Hᵀ + R_gate)⁻¹ ν` exceeds the chi-square gate
    /// (`gate = (threshold, R_gate)`; `R_gate` is the white part of the noise, so slowly
    /// varying error terms entered as equivalent white noise do not open the gate).
    pub fn update<const M: usize>(
        &mut self,
        nu: &SVector<f64, M>,
        h: &SMatrix<f64, M, 12>,
        r: &SMatrix<f64, M, M>,
        gate: Option<(f64, SMatrix<f64, M, M>)>,
    ) -> UpdateOutcome {
        let Some((k, s_inv)) = gain(&self.p, h, r) else {
            return UpdateOutcome::Singular;
        };
        let mut d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
        if let Some((g, r_gate)) = gate {
            let s_gate = h * self.p * h.transpose() + r_gate;
            let Some(ch) = s_gate.cholesky() else {
                return UpdateOutcome::Singular;
            };
            d2 = (nu.transpose() * ch.inverse() * nu)[(0, 0)];
            if d2.is_nan() || d2 > g {
                return UpdateOutcome::Gated(d2);
            }
        }
        self.x += k * nu;
        wrap_angles(&mut self.x);
        self.p = covariance_update(&self.p, &k, h);
        UpdateOutcome::Applied(d2)
    }
}

/// The conditional dead-reckoning accumulator over one SLAM interval: the same filter run
/// from a zero initial covariance, with the state at the interval start `x_k` kept symbolic:
/// `x = Φ x_k + u`, covariance `Σ`; plus the information `(Λ, η)` the interval's measurements
/// carry about `x_k` (prediction-error decomposition of `p(z | x_k)`).
#[derive(Debug, Clone)]
pub struct CondAcc {
    /// Φ so far.
    pub phi: Mat12,
    /// u so far.
    pub u: Vec12,
    /// Σ so far.
    pub sigma: Mat12,
    /// Λ so far.
    pub lam: Mat12,
    /// η so far.
    pub eta: Vec12,
    /// The nominal (linearisation) state at the interval start.
    pub lin_from: Vec12,
    /// Unwrapped heading of the latest nominal state (continuous over the interval).
    pub ref_heading: f64,
}

impl CondAcc {
    /// Start at the nominal state `x0`.
    pub fn new(x0: &Vec12) -> Self {
        CondAcc {
            phi: Mat12::identity(),
            u: Vec12::zeros(),
            sigma: Mat12::zeros(),
            lam: Mat12::zeros(),
            eta: Vec12::zeros(),
            lin_from: *x0,
            ref_heading: x0[HEADING],
        }
    }

    /// `x` with its heading on the interval's continuous branch.
    pub fn unwrap(&self, x: &Vec12) -> Vec12 {
        let mut y = *x;
        y[HEADING] = self.ref_heading + wrap_pi(x[HEADING] - self.ref_heading);
        y
    }

    /// Track the nominal's heading branch.
    pub fn follow(&mut self, x: &Vec12) {
        self.ref_heading += wrap_pi(x[HEADING] - self.ref_heading);
    }

    /// Prediction over `dt`.
    pub fn predict(&mut self, noise: &ProcessNoise, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        for i in 0..6 {
            for j in 0..12 {
                self.phi[(i, j)] += dt * self.phi[(i + 6, j)];
            }
            self.u[i] += dt * self.u[i + 6];
        }
        self.sigma = propagate_cov(&self.sigma, dt) + process_cov(noise, dt);
    }

    /// Update with the measurement linearised at the nominal `x_lin` (the filter's predicted
    /// state): `z̃ = ν + H x_lin` is the equivalent linear measurement `z̃ = H x + v`.
    pub fn update<const M: usize>(
        &mut self,
        nu: &SVector<f64, M>,
        h: &SMatrix<f64, M, 12>,
        r: &SMatrix<f64, M, M>,
        x_lin: &Vec12,
    ) {
        let xl = self.unwrap(x_lin);
        let z = nu + h * xl;
        let Some((k, s_inv)) = gain(&self.sigma, h, r) else {
            return;
        };
        let ha = h * self.phi;
        let nu0 = z - h * self.u;
        let hats = ha.transpose() * s_inv;
        self.lam += hats * ha;
        self.eta += hats * nu0;
        // (I − K H) Φ = Φ − K (H Φ); likewise for u.
        self.phi -= k * ha;
        let hu = h * self.u;
        self.u += k * (z - hu);
        self.sigma = covariance_update(&self.sigma, &k, h);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gating_rejects_far_innovations() {
        let mut e = Engine {
            x: Vec12::zeros(),
            p: Mat12::identity(),
            t: 0.0,
            noise: ProcessNoise { q: [0.0; 6] },
        };
        let h = SMatrix::<f64, 1, 12>::from_fn(|_, j| if j == 0 { 1.0 } else { 0.0 });
        let r = SMatrix::<f64, 1, 1>::new(1.0);
        // S = 2; d² = 10²/2 = 50 > 10.83
        let o = e.update(&SVector::<f64, 1>::new(10.0), &h, &r, Some((10.83, r)));
        assert!(matches!(o, UpdateOutcome::Gated(d) if (d - 50.0).abs() < 1e-12));
        assert_eq!(e.x[0], 0.0);
        let o = e.update(&SVector::<f64, 1>::new(1.0), &h, &r, Some((10.83, r)));
        assert!(matches!(o, UpdateOutcome::Applied(_)));
        assert!((e.x[0] - 0.5).abs() < 1e-12 && (e.p[(0, 0)] - 0.5).abs() < 1e-12);
    }
}
