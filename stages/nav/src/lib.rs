//! # seachange-nav
//!
//! Navigation for one dive session: depth from pressure ([`depth`]), a 12-state
//! constant-velocity extended Kalman filter for dead reckoning ([`Mode::Dr`]: attitude, DVL,
//! depth), the aided baseline ([`Mode::Aided`]: plus USBL and LBL with chi-square gating, then a
//! Rauch–Tung–Striebel smoother), and the method's core: **conditional dead-reckoning factors**
//! between SLAM times ([`conditional_chain`]).
//!
//! ## State and models
//!
//! State `x = [n, e, d, φ, θ, ψ, ṅ, ė, ḋ, φ̇, θ̇, ψ̇]` (`seachange_core::state`). Process: each
//! of the six coordinates is a constant-velocity axis driven by white acceleration of density
//! `q` (exact discretisation, see [`model`]). Measurements (analytic Jacobians, checked against
//! numeric differentiation): attitude `[φ, θ, ψ]` with wrapped innovations; body-origin depth
//! `d`; DVL `R_mountᵀ (R(φ,θ,ψ)ᵀ ṗ + ω × r_dvl)` with `ω = E(φ, θ) [φ̇, θ̇, ψ̇]`; USBL
//! `p + R r_usbl`; LBL `‖p + R r_lbl − b‖`. Noise from `meta.noise`; the DVL's slowly varying
//! errors (scale, heading bias) enter as the equivalent white noise of a Gauss–Markov process
//! (`NavParams::dvl_bias_correlation_s`), LBL beacon-position errors likewise. Missing DVL
//! (no bottom lock) and time gaps simply lengthen the prediction: the covariance grows.
//!
//! ## Conditional factors
//!
//! Between SLAM times `t_k < t_{k+1}` run the same filter with the state at `t_k` kept
//! symbolic. Starting from `x = x_k` (`Φ = I, u = 0, Σ = 0`), each prediction and each update
//! (gain `K` from `Σ`, measurement linearised as `z̃ = H x + v` at the DR filter's predicted
//! state) maps
//!
//! ```text
//! predict:  Φ ← F Φ,            u ← F u,                   Σ ← F Σ Fᵀ + Q
//! update:   Φ ← (I − K H) Φ,    u ← (I − K H) u + K z̃,     Σ ← (I − K H) Σ
//! ```
//!
//! so `p(x_{k+1} | x_k, z_(k,k+1]) = N(Φ x_k + u, Σ)`. The same run also yields the
//! prediction-error decomposition of `p(z_(k,k+1] | x_k) = Π N(z̃_j − H_j(A_j x_k + b_j); 0, S_j)`
//! (`A_j, b_j` the pre-update `Φ, u`, `S_j = H Σ Hᵀ + R`), i.e. an information factor
//! `Λ = Σ (H A)ᵀ S⁻¹ (H A)`, `η = Σ (H A)ᵀ S⁻¹ (z̃ − H b)` on `x_k`. Then, exactly,
//!
//! ```text
//! p(x_0..x_K | Z) ∝ p(x_0 | Z_≤t0) · Π_k p(x_{k+1} | x_k, z_(k,k+1]) · p(z_(k,k+1] | x_k)
//! ```
//!
//! so the graph of prior + conditionals + information factors reproduces the Kalman filter at
//! every SLAM time (graph truncated at `t_k`) and the RTS smoother (whole graph) — tested to
//! 1e-9 against a dense information-form solve. Under absolute measurements (depth, roll,
//! pitch, heading) the corresponding rows of Φ decay to zero with the interval length (the
//! factor carries absolute information there) while north and east keep `Φ = 1` (relative);
//! [`phi_table()`] tabulates this. Dropping `Λ, η` (a plain "between" factor) loses the interval's
//! information about `x_k`; on absolute axes this is most of the depth/attitude information.
//!
//! ## Depth
//!
//! See [`depth`]: barometric, TEOS-10 (standard ocean or measured density), tide, lever arm.

pub mod calibration;
pub mod depth;
pub mod engine;
pub mod error;
pub mod factors;
pub mod filter;
pub mod model;
pub mod params;

pub use calibration::horizontal_nees;
pub use depth::{CorrectionRange, DepthSolution, depth_series};
pub use error::NavError;
pub use factors::{
    ConditionalChain, ConditionalFactor, GaussianPrior, conditional_chain, conditional_factors,
    initial_prior,
};
pub use filter::{NavSolution, NavStats, run_navigation};
pub use params::{Mode, NavParams, PARAM_DOCS};
pub mod phi_table;

pub use phi_table::{PhiTable, phi_table};

/// The output-contract navigation table of a solution: pose of the body origin at each
/// ping time with the 1-σ of north, east and down.
pub fn navtable(sol: &NavSolution) -> seachange_core::navtable::NavTable {
    let mut t = seachange_core::navtable::NavTable::default();
    for ((time, x), p) in sol.time_s.iter().zip(&sol.state).zip(&sol.covariance) {
        t.push(
            *time,
            [x[0], x[1], x[2]],
            [x[3], x[4], x[5]],
            [
                p[(0, 0)].max(0.0).sqrt(),
                p[(1, 1)].max(0.0).sqrt(),
                p[(2, 2)].max(0.0).sqrt(),
            ],
        );
    }
    t
}

pub mod stage;
