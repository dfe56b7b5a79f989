//! A dense information-form solve of a conditional-factor chain: the reference ("oracle")
//! against which the factor construction is proven equal to the Kalman filter and the RTS
//! smoother, and which a graph solver can be checked against on small problems.
//!
//! Variables are the wrapped deltas `δ_k = x_k ⊟ x̄_k` from the links' linearisation points,
//! so the solve is valid across heading ±π. Cost:
//!
//! ```text
//! ½‖δ_0 − (m_0 ⊟ x̄_0)‖²_{P_0⁻¹} + Σ_k ½‖δ_{k+1} − Φ_k δ_k − ū_k‖²_{Σ_k⁻¹}
//!                                  + Σ_k [½ δ_kᵀ Λ_k δ_k − (η_k − Λ_k x̄_k)ᵀ δ_k]
//! ```
//!
//! with `ū_k = Φ_k x̄_k + u_k − x̄_{k+1}`. The normal equations are assembled densely and
//! solved by Cholesky; marginal covariances are the diagonal blocks of the inverse.
//!
//! The inputs are plain matrices ([`ChainLink`]), so this crate needs nothing from nav: a
//! navigation `ConditionalFactor` maps to a link field by field, with
//! `info_delta = info_in_delta()`.

use crate::{Mat12, Vec12};
use nalgebra::{DMatrix, DVector};
use seachange_core::frames::wrap_pi;
use seachange_core::state::{ANGLES, DIM};

/// One conditional `x_{k+1} = Φ x_k + u + w`, `w ~ N(0, Σ)`, with its information factor on
/// `x_k`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainLink {
    /// Φ.
    pub phi: Mat12,
    /// u.
    pub u: Vec12,
    /// Σ (symmetric positive definite).
    pub sigma: Mat12,
    /// Linearisation point `x̄_k`.
    pub lin_from: Vec12,
    /// Linearisation point `x̄_{k+1}` (heading continuous from `lin_from`).
    pub lin_to: Vec12,
    /// `(Λ, η − Λ x̄_k)`: the information factor on `x_k` in deltas from `lin_from`.
    pub info_delta: (Mat12, Vec12),
}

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

/// Solve the chain made of the prior `N(prior_mean, prior_cov)` on the first variable and
/// `links[..n]` (variables `0..=n`). With `use_info = false` the information factors are left
/// out (a plain chain of conditionals). `None` when the normal matrix is not positive definite.
pub fn solve_chain(
    prior_mean: &Vec12,
    prior_cov: &Mat12,
    links: &[ChainLink],
    use_info: bool,
) -> Option<ChainSolution> {
    let nv = links.len() + 1;
    let n = nv * DIM;
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DVector::<f64>::zeros(n);
    let lin = linearisation_points(prior_mean, links);
    // prior
    let p_inv = prior_cov.cholesky()?.inverse();
    let d0 = wrapped(prior_mean - lin[0]);
    add_block(&mut a, 0, 0, &p_inv);
    add_vec(&mut b, 0, &(p_inv * d0));
    for (k, f) in links.iter().enumerate() {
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
            let (lam, eta_d) = f.info_delta;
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

/// The linearisation point of each variable: the first link's `lin_from` (the prior mean
/// without links), then every link's `lin_to`.
fn linearisation_points(prior_mean: &Vec12, links: &[ChainLink]) -> Vec<Vec12> {
    let mut lin: Vec<Vec12> = Vec::with_capacity(links.len() + 1);
    lin.push(links.first().map(|f| f.lin_from).unwrap_or(*prior_mean));
    for f in links {
        lin.push(f.lin_to);
    }
    lin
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

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::state::HEADING;

    fn link(phi: Mat12, u: Vec12, sigma: Mat12) -> ChainLink {
        ChainLink {
            phi,
            u,
            sigma,
            lin_from: Vec12::zeros(),
            lin_to: u,
            info_delta: (Mat12::zeros(), Vec12::zeros()),
        }
    }

    #[test]
    fn a_prior_alone_is_returned() {
        let m = Vec12::from_element(0.25);
        let p = Mat12::identity() * 2.0;
        let s = solve_chain(&m, &p, &[], true).unwrap();
        assert!((s.mean[0] - m).norm() < 1e-12);
        assert!((s.covariance[0] - p).norm() < 1e-12);
        assert!(solve_chain(&m, &Mat12::zeros(), &[], true).is_none());
    }

    /// Without information factors, the last variable of a chain is the Kalman prediction
    /// `N(Φ m + u, Φ P Φᵀ + Σ)`; the first stays at the prior.
    #[test]
    fn a_chain_of_conditionals_is_the_prediction() {
        let m = Vec12::from_fn(|i, _| 0.1 * i as f64);
        let p = Mat12::identity() * 0.5;
        let mut phi = Mat12::identity();
        phi[(0, 6)] = 2.0;
        let u = Vec12::from_element(1.0);
        let sigma = Mat12::identity() * 0.1;
        let l = link(phi, u, sigma);
        let s = solve_chain(&m, &p, &[l], false).unwrap();
        assert!((s.mean[1] - (phi * m + u)).norm() < 1e-9, "{}", s.mean[1]);
        assert!((s.covariance[1] - (phi * p * phi.transpose() + sigma)).norm() < 1e-9);
        assert!((s.mean[0] - m).norm() < 1e-9);
    }

    /// An information factor `Λ = I, η − Λ x̄ = g` on `x_0` combines with the prior like a
    /// direct measurement: `(P⁻¹ + Λ)⁻¹ (P⁻¹ m + g)`; with `use_info = false` it is ignored.
    #[test]
    fn the_information_factor_is_a_measurement_of_the_first_variable() {
        let m = Vec12::zeros();
        let p = Mat12::identity();
        let mut l = link(Mat12::identity(), Vec12::zeros(), Mat12::identity());
        l.info_delta = (Mat12::identity(), Vec12::from_element(1.0));
        let with = solve_chain(&m, &p, std::slice::from_ref(&l), true).unwrap();
        assert!((with.mean[0] - Vec12::from_element(0.5)).norm() < 1e-9);
        assert!((with.covariance[0] - Mat12::identity() * 0.5).norm() < 1e-9);
        let without = solve_chain(&m, &p, &[l], false).unwrap();
        assert!(without.mean[0].norm() < 1e-12);
    }

    /// Linearisation points on the other heading branch give the same (wrapped) answer.
    #[test]
    fn headings_across_pi_solve_in_wrapped_deltas() {
        let mut m = Vec12::zeros();
        m[HEADING] = std::f64::consts::PI - 0.01;
        let p = Mat12::identity() * 0.01;
        let mut l = link(Mat12::identity(), Vec12::zeros(), Mat12::identity() * 0.01);
        l.lin_from[HEADING] = -std::f64::consts::PI + 0.02;
        l.lin_to = l.lin_from;
        let s = solve_chain(&m, &p, &[l], false).unwrap();
        for k in 0..2 {
            assert!(wrap_pi(s.mean[k][HEADING] - m[HEADING]).abs() < 1e-9, "{k}");
        }
    }
}
