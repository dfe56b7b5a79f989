//! A dense information-form solve of a conditional-factor chain: the reference ("oracle")
//! against which the factor construction is proven equal to the Kalman filter and the RTS
//! smoother, and which a graph solver can be checked against on small problems.
//!
//! Variables are the wrapped deltas `δ_k = x_k ⊟ x̄_k` from the factors' linearisation points,
//! so the solve is valid across heading ±π. Cost:
//!
//! ```text
//! ½‖δ_0 − (m_0 ⊟ x̄_0)‖²_{P_0⁻¹} + Σ_k ½‖δ_{k+1} − Φ_k δ_k − ū_k‖²_{Σ_k⁻¹}
//!                                  + Σ_k [½ δ_kᵀ Λ_k δ_k − (η_k − Λ_k x̄_k)ᵀ δ_k]
//! ```
//!
//! with `ū_k = Φ_k x̄_k + u_k − x̄_{k+1}`. The normal equations are assembled densely and
//! solved by Cholesky; marginal covariances are the diagonal blocks of the inverse.

use crate::factors::{ConditionalFactor, GaussianPrior};
use crate::model::{Mat12, Vec12};
use nalgebra::{DMatrix, DVector};
use seachange_core::frames::wrap_pi;
use seachange_core::state::{ANGLES, DIM};

/// Estimate and covariance of each variable.
#[derive(Debug, Clone)]
pub struct ChainSolution {
    /// Means (angles wrapped).
    pub mean: Vec<Vec12>,
    /// Marginal covariances.
    pub covariance: Vec<Mat12>,
}

fn wrapped(mut d: Vec12) -> Vec12 {
    for &i in &ANGLES {
        d[i] = wrap_pi(d[i]);
    }
    d
}

/// Solve the chain made of `prior` and `factors[..n]` (variables `0..=n`). With
/// `use_info = false` the information factors `(Λ, η)` are left out (a plain chain of
/// conditionals). `None` when the normal matrix is not positive definite.
pub fn solve_chain(
    prior: &GaussianPrior,
    factors: &[ConditionalFactor],
    use_info: bool,
) -> Option<ChainSolution> {
    let nv = factors.len() + 1;
    let n = nv * DIM;
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DVector::<f64>::zeros(n);
    // linearisation point of each variable
    let mut lin: Vec<Vec12> = Vec::with_capacity(nv);
    lin.push(factors.first().map(|f| f.lin_from).unwrap_or(prior.mean));
    for f in factors {
        lin.push(f.lin_to);
    }
    // prior
    let p_inv = prior.covariance.cholesky()?.inverse();
    let d0 = wrapped(prior.mean - lin[0]);
    add_block(&mut a, 0, 0, &p_inv);
    add_vec(&mut b, 0, &(p_inv * d0));
    for (k, f) in factors.iter().enumerate() {
        // δ_k on f.lin_from's branch; lin[k] equals f.lin_from up to 2π in heading.
        let s_inv = f.sigma.cholesky()?.inverse();
        let shift = wrapped(f.lin_from - lin[k]);
        // r = δ_{k+1} − Φ (δ_k − shift) − ū,  ū = Φ x̄_k + u − x̄_{k+1}
        let ubar = f.phi * f.lin_from + f.u - f.lin_to - f.phi * shift;
        let phi = f.phi;
        let (i, j) = (k, k + 1);
        add_block(&mut a, i, i, &(phi.transpose() * s_inv * phi));
        add_block(&mut a, i, j, &(-(phi.transpose() * s_inv)));
        add_block(&mut a, j, i, &(-(s_inv * phi)));
        add_block(&mut a, j, j, &s_inv);
        add_vec(&mut b, i, &(-(phi.transpose() * s_inv * ubar)));
        add_vec(&mut b, j, &(s_inv * ubar));
        if use_info {
            let (lam, eta_d) = f.info_in_delta();
            // in δ_k (lin[k] branch): δ_f = δ_k − shift
            add_block(&mut a, i, i, &lam);
            add_vec(&mut b, i, &(eta_d + lam * shift));
        }
    }
    let ch = a.cholesky()?;
    let x = ch.solve(&b);
    let inv = ch.inverse();
    let mut mean = Vec::with_capacity(nv);
    let mut covariance = Vec::with_capacity(nv);
    for k in 0..nv {
        let d = Vec12::from_fn(|r, _| x[k * DIM + r]);
        mean.push(wrapped(lin[k] + d));
        covariance.push(Mat12::from_fn(|r, c| inv[(k * DIM + r, k * DIM + c)]));
    }
    Some(ChainSolution { mean, covariance })
}

fn add_block(a: &mut DMatrix<f64>, bi: usize, bj: usize, m: &Mat12) {
    for r in 0..DIM {
        for c in 0..DIM {
            a[(bi * DIM + r, bj * DIM + c)] += m[(r, c)];
        }
    }
}

fn add_vec(b: &mut DVector<f64>, bi: usize, v: &Vec12) {
    for r in 0..DIM {
        b[bi * DIM + r] += v[r];
    }
}
