//! Lie-group law tests (test code only), after factrs' and GTSAM's group-law test suites.
//!
//! Built for this crate's tests and, with the `test-support` feature, for other crates' tests
//! (a dev-dependency `seachange-graph = { features = ["test-support"] }`, then
//! `seachange_graph::lie_group_laws! { … }` with [`LieGroup`] implemented for the type).
//!
//! A group type implements [`LieGroup`] (identity, `Exp`, `Log`, composition, inverse, with
//! tangent vectors as `DVector`s of length [`LieGroup::DIM`]); [`lie_group_laws!`] then
//! generates, in a module of its own, `#[test]`s of
//!
//! * `exp_log_round_trip`: `Log(Exp(ξ)) = ξ` for every sample `ξ`, and `Exp(Log(X)) = X` (as
//!   `Log(Exp(Log X)) = Log X`);
//! * `compose_inverse_identity`: `Log(X·X⁻¹) = Log(X⁻¹·X) = 0`, `Log(e·X) = Log(X·e) = Log X`,
//!   associativity `Log((X·Y)·Z) = Log(X·(Y·Z))` and `(X·Y)⁻¹ = Y⁻¹·X⁻¹`;
//! * `adjoint_consistency` (when an `adjoint` is given): `Ad(X)·ξ = Log(X·Exp(ξ)·X⁻¹)` — laws
//!   that need an adjoint are skipped for types without one (say so at the invocation);
//! * one test per analytic Jacobian given, against central differences (step `h = 10⁻⁶`) of
//!   its defining identity, for the right-perturbation convention (Solà et al., *A micro Lie
//!   theory*):
//!   - `right`:     `J_r(ξ)   = ∂/∂δ Log(Exp(ξ)⁻¹·Exp(ξ + δ))`,
//!   - `right_inv`: `J_r⁻¹(ξ) = ∂/∂δ Log(Exp(ξ)·Exp(δ))`,
//!   - `left`:      `J_l(ξ)   = ∂/∂δ Log(Exp(ξ + δ)·Exp(ξ)⁻¹)`,
//!   - `left_inv`:  `J_l⁻¹(ξ) = ∂/∂δ Log(Exp(δ)·Exp(ξ))`,
//!
//!   all at `δ = 0`.
//!
//! Samples are tangent vectors; group elements are their exponentials. Samples must stay
//! inside the injectivity radius of `Exp` (rotation angles below π) and their pairwise
//! products too (the associativity and Jacobian laws compare logarithms).
//!
//! ```ignore
//! lie_group_laws! {
//!     pose3: Pose3,
//!     samples: pose3_samples(),
//!     adjoint: |x: &Pose3| to_dmatrix(&x.adjoint()),
//!     jacobians: { right: |xi| ..., right_inv: |xi| ... },
//! }
//! ```

use nalgebra::{DMatrix, DVector};

/// What the law tests need of a group type.
pub trait LieGroup: Copy + std::fmt::Debug {
    /// Tangent dimension.
    const DIM: usize;
    /// The identity element `e`.
    fn identity() -> Self;
    /// `Exp(ξ)`, `ξ` of length [`Self::DIM`].
    fn exp(xi: &DVector<f64>) -> Self;
    /// `Log(X)`.
    fn log(&self) -> DVector<f64>;
    /// `X·Y`.
    fn compose(&self, other: &Self) -> Self;
    /// `X⁻¹`.
    fn inverse(&self) -> Self;
}

/// Tolerance of the exact laws (round trip, identity, associativity, adjoint).
pub const EXACT_TOL: f64 = 1e-9;
/// Tolerance of an analytic Jacobian against central differences with `h = 10⁻⁶`.
pub const NUMERIC_TOL: f64 = 1e-6;

fn close(a: &DVector<f64>, b: &DVector<f64>, tol: f64, what: &str) {
    let err = (a - b).amax();
    assert!(
        err <= tol * (1.0 + b.amax()),
        "{what}: |Δ|∞ = {err:.3e}\n{a}\nvs\n{b}"
    );
}

/// `Log(Exp(ξ)) = ξ` and `Exp(Log X) = X`.
pub fn exp_log_round_trip<G: LieGroup>(samples: &[DVector<f64>]) {
    for xi in samples {
        assert_eq!(xi.len(), G::DIM, "sample dimension");
        let x = G::exp(xi);
        close(&x.log(), xi, EXACT_TOL, "Log(Exp(ξ)) = ξ");
        close(
            &G::exp(&x.log()).log(),
            &x.log(),
            EXACT_TOL,
            "Exp(Log X) = X",
        );
    }
    close(
        &G::identity().log(),
        &DVector::zeros(G::DIM),
        EXACT_TOL,
        "Log(e) = 0",
    );
}

/// Inverse, identity and associativity laws.
pub fn compose_inverse_identity<G: LieGroup>(samples: &[DVector<f64>]) {
    let zero = DVector::zeros(G::DIM);
    let e = G::identity();
    for (k, xi) in samples.iter().enumerate() {
        let x = G::exp(xi);
        close(
            &x.compose(&x.inverse()).log(),
            &zero,
            EXACT_TOL,
            "X·X⁻¹ = e",
        );
        close(
            &x.inverse().compose(&x).log(),
            &zero,
            EXACT_TOL,
            "X⁻¹·X = e",
        );
        close(&e.compose(&x).log(), xi, EXACT_TOL, "e·X = X");
        close(&x.compose(&e).log(), xi, EXACT_TOL, "X·e = X");
        // small partners keep every product inside the injectivity radius of Exp
        let y = G::exp(&(&samples[(k + 1) % samples.len()] * 0.25));
        let z = G::exp(&(&samples[(k + 2) % samples.len()] * 0.25));
        close(
            &x.compose(&y).compose(&z).log(),
            &x.compose(&y.compose(&z)).log(),
            EXACT_TOL,
            "(X·Y)·Z = X·(Y·Z)",
        );
        close(
            &x.compose(&y).inverse().log(),
            &y.inverse().compose(&x.inverse()).log(),
            EXACT_TOL,
            "(X·Y)⁻¹ = Y⁻¹·X⁻¹",
        );
    }
}

/// `Ad(X)·ξ = Log(X·Exp(ξ)·X⁻¹)`, for `X` the sample exponentials and small `ξ`.
pub fn adjoint_consistency<G: LieGroup>(
    samples: &[DVector<f64>],
    adjoint: impl Fn(&G) -> DMatrix<f64>,
) {
    for (k, xi_x) in samples.iter().enumerate() {
        let x = G::exp(xi_x);
        let xi = &samples[(k + 1) % samples.len()] * 0.1;
        let lhs = adjoint(&x) * &xi;
        let rhs = x.compose(&G::exp(&xi)).compose(&x.inverse()).log();
        close(&lhs, &rhs, EXACT_TOL, "Ad(X)·ξ = Log(X·Exp(ξ)·X⁻¹)");
    }
}

/// Which defining identity a Jacobian has (module docs).
#[derive(Debug, Clone, Copy)]
pub enum JacobianKind {
    /// `J_r(ξ) = ∂/∂δ Log(Exp(ξ)⁻¹·Exp(ξ + δ))`.
    Right,
    /// `J_r⁻¹(ξ) = ∂/∂δ Log(Exp(ξ)·Exp(δ))`.
    RightInv,
    /// `J_l(ξ) = ∂/∂δ Log(Exp(ξ + δ)·Exp(ξ)⁻¹)`.
    Left,
    /// `J_l⁻¹(ξ) = ∂/∂δ Log(Exp(δ)·Exp(ξ))`.
    LeftInv,
}

/// The function of `δ` whose derivative at 0 is the Jacobian of `kind` at `ξ`.
fn defining_map<G: LieGroup>(
    kind: JacobianKind,
    xi: &DVector<f64>,
    d: &DVector<f64>,
) -> DVector<f64> {
    let x = G::exp(xi);
    match kind {
        JacobianKind::Right => x.inverse().compose(&G::exp(&(xi + d))).log(),
        JacobianKind::RightInv => x.compose(&G::exp(d)).log(),
        JacobianKind::Left => G::exp(&(xi + d)).compose(&x.inverse()).log(),
        JacobianKind::LeftInv => G::exp(d).compose(&x).log(),
    }
}

/// An analytic Jacobian against central differences of its defining identity.
pub fn jacobian_matches_numeric<G: LieGroup>(
    samples: &[DVector<f64>],
    kind: JacobianKind,
    analytic: impl Fn(&DVector<f64>) -> DMatrix<f64>,
) {
    let h = 1e-6;
    for xi in samples {
        let mut numeric = DMatrix::zeros(G::DIM, G::DIM);
        for k in 0..G::DIM {
            let mut d = DVector::zeros(G::DIM);
            d[k] = h;
            let plus = defining_map::<G>(kind, xi, &d);
            let minus = defining_map::<G>(kind, xi, &(-&d));
            numeric.set_column(k, &((plus - minus) / (2.0 * h)));
        }
        let a = analytic(xi);
        let err = (&a - &numeric).amax();
        assert!(
            err <= NUMERIC_TOL * (1.0 + numeric.amax()),
            "{kind:?} Jacobian at ξ = {xi}: |Δ|∞ = {err:.3e}\nanalytic {a}\nnumeric {numeric}"
        );
    }
}

/// Generate the group-law tests of a [`LieGroup`] type in module `$name` (module docs).
///
/// `adjoint: |x: &G| -> DMatrix` and `jacobians: { right | right_inv | left | left_inv:
/// |ξ: &DVector| -> DMatrix, … }` are optional: give what the type has; a type without an
/// adjoint gets no adjoint test (note it at the invocation).
#[macro_export]
macro_rules! lie_group_laws {
    (
        $name:ident: $ty:ty,
        samples: $samples:expr
        $(, adjoint: $adjoint:expr)?
        $(, jacobians: { $($kind:ident: $jac:expr),* $(,)? })?
        $(,)?
    ) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            #[test]
            fn exp_log_round_trip() {
                $crate::lie_laws::exp_log_round_trip::<$ty>(&$samples);
            }

            #[test]
            fn compose_inverse_identity() {
                $crate::lie_laws::compose_inverse_identity::<$ty>(&$samples);
            }

            $(
                #[test]
                fn adjoint_consistency() {
                    $crate::lie_laws::adjoint_consistency::<$ty>(&$samples, $adjoint);
                }
            )?

            $($(
                #[test]
                fn $kind() {
                    $crate::lie_laws::jacobian_matches_numeric::<$ty>(
                        &$samples,
                        $crate::lie_group_laws!(@kind $kind),
                        $jac,
                    );
                }
            )*)?
        }
    };
    (@kind right) => { $crate::lie_laws::JacobianKind::Right };
    (@kind right_inv) => { $crate::lie_laws::JacobianKind::RightInv };
    (@kind left) => { $crate::lie_laws::JacobianKind::Left };
    (@kind left_inv) => { $crate::lie_laws::JacobianKind::LeftInv };
}

pub use crate::lie_group_laws;
