//! Factors on the 12-D vehicle state: prior, linear-Gaussian conditional and linear
//! information.
//!
//! The two linear factors come from a filter linearised about nominal states `x̄` and work in
//! wrapped deltas `δ = x ⊟ x̄` (plain differences, angle components wrapped to (−π, π]):
//!
//! ```text
//! conditional:  x_to = Φ x_from + u + w, w ~ N(0, Σ)
//!               r = δ_to − Φ δ_from − (Φ x̄_from + u − x̄_to),   ∂r/∂(δx_from, δx_to) = [−Φ, I]
//! information:  cost ½ δᵀΛδ − bᵀδ (+ const) = ½ |W (δ − m)|²,   Λ = WᵀW, m = Λ⁺ b,  ∂e/∂δx = I
//! ```
//!
//! Without wrapping, the conditional residual equals `x_to − Φ x_from − u`. The delta form
//! stays valid when a heading near ±π is represented on the other branch: only `δ` sees the
//! variable's branch, and it is wrapped *before* Φ couples heading into position (wrapping
//! `x_to − Φ x_from − u` after the product is off by `2π·Φ[:, heading]`). The information
//! factor keeps only the eigen-directions of Λ with `λ > 10⁻¹² λ_max` (no force along the
//! null space); it has `rank(Λ)` whitened rows.

use super::{IntoFactor, Measurement, covariance_sqrt_info};
use crate::error::GraphError;
use crate::graph::{Factor, SlotKind, Values, VarId, VarKind};
use crate::kernel::Kernel;
use crate::noise::{information_eigenpairs, sqrt_info_from_eigenpairs};
use nalgebra::{DMatrix, SMatrix, SVector};
use seachange_core::state;

type Vec12 = SVector<f64, 12>;

/// `δ = x ⊟ x̄` (angles wrapped).
fn delta(x: &[f64; 12], lin: &Vec12) -> Vec12 {
    Vec12::from(state::difference(x, &(*lin).into()))
}

/// Gaussian prior on a 12-D state: `e = x ⊟ mean` (angles wrapped), `e ~ N(0, Σ)`.
#[derive(Debug, Clone)]
pub struct PriorState12 {
    /// State variable.
    pub var: VarId,
    /// Prior mean.
    pub mean: [f64; 12],
    /// Prior covariance.
    pub covariance: SMatrix<f64, 12, 12>,
}

impl Measurement for PriorState12 {
    const NAME: &'static str = "PriorState12";
    fn keys(&self) -> Vec<VarId> {
        vec![self.var]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::State12)]
    }
    fn error_dim(&self) -> usize {
        12
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let x = values.state12(self.var, Self::NAME)?;
        error.copy_from_slice(&state::difference(x, &self.mean));
        if let Some(j) = jacobian {
            j.fill_with_identity();
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        covariance_sqrt_info(&self.covariance, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
}

/// Linear-Gaussian conditional from a navigation filter, `x_to = Φ x_from + u + w`,
/// `w ~ N(0, Σ)`, evaluated in wrapped deltas about the linearisation points:
/// `r = δ_to − Φ δ_from − (Φ x̄_from + u − x̄_to)` (see the module docs).
///
/// `u` and `lin_to` must be on the heading branch continuous from `lin_from` (as a filter
/// propagating `lin_from` produces them); the variables may be on any branch.
#[derive(Debug, Clone)]
pub struct LinearConditional {
    /// Earlier state.
    pub from: VarId,
    /// Later state.
    pub to: VarId,
    /// Transition matrix Φ.
    pub phi: SMatrix<f64, 12, 12>,
    /// Control / offset term u.
    pub u: SVector<f64, 12>,
    /// Process-noise covariance Σ.
    pub covariance: SMatrix<f64, 12, 12>,
    /// Linearisation point `x̄_from`.
    pub lin_from: SVector<f64, 12>,
    /// Linearisation point `x̄_to`.
    pub lin_to: SVector<f64, 12>,
}

impl LinearConditional {
    /// The simple case linearised about `x̄ = 0`: `r = (x_to ⊟ 0) − Φ (x_from ⊟ 0) − u`. Only
    /// branch-safe while the headings stay away from ±π; prefer explicit linearisation points.
    pub fn about_zero(
        from: VarId,
        to: VarId,
        phi: SMatrix<f64, 12, 12>,
        u: SVector<f64, 12>,
        covariance: SMatrix<f64, 12, 12>,
    ) -> Self {
        LinearConditional {
            from,
            to,
            phi,
            u,
            covariance,
            lin_from: SVector::zeros(),
            lin_to: SVector::zeros(),
        }
    }

    /// The residual `r` at the given states (what the factor whitens with `Σ^{-½}`).
    pub fn residual(&self, x_from: &[f64; 12], x_to: &[f64; 12]) -> SVector<f64, 12> {
        let d0 = delta(x_from, &self.lin_from);
        let d1 = delta(x_to, &self.lin_to);
        let ubar = self.phi * self.lin_from + self.u - self.lin_to;
        d1 - self.phi * d0 - ubar
    }
}

impl Measurement for LinearConditional {
    const NAME: &'static str = "LinearConditional";
    fn keys(&self) -> Vec<VarId> {
        vec![self.from, self.to]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::State12); 2]
    }
    fn error_dim(&self) -> usize {
        12
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let a = values.state12(self.from, Self::NAME)?;
        let b = values.state12(self.to, Self::NAME)?;
        error.copy_from_slice(self.residual(a, b).as_slice());
        if let Some(j) = jacobian {
            j.view_mut((0, 0), (12, 12)).copy_from(&(-self.phi));
            j.view_mut((0, 12), (12, 12)).fill_with_identity();
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        covariance_sqrt_info(&self.covariance, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
}

/// Unary linear information about a 12-D state: cost `½ δᵀΛδ − bᵀδ` (+ const) with
/// `δ = x ⊟ lin`, whitened as `½ |W (δ − m)|²` (`Λ = WᵀW` rank-revealing, `m = Λ⁺ b`).
/// Λ is positive semi-definite and may be rank-deficient (or zero: the factor then has no
/// rows and costs nothing; [`LinearInformation::rank`] lets callers skip it).
#[derive(Debug, Clone)]
pub struct LinearInformation {
    /// State variable.
    pub var: VarId,
    /// Linearisation point `x̄`.
    pub lin: SVector<f64, 12>,
    /// Information matrix Λ (symmetric PSD).
    pub information: SMatrix<f64, 12, 12>,
    /// Information vector `b` in delta coordinates (`b = η − Λ x̄` for an absolute `η`).
    pub information_vector: SVector<f64, 12>,
}

impl LinearInformation {
    const NAME: &'static str = "LinearInformation";

    /// `W` (rank × 12) and `m = Λ⁺ b`.
    fn square_root(&self) -> Result<(DMatrix<f64>, Vec12), GraphError> {
        let lam = DMatrix::from_column_slice(12, 12, self.information.as_slice());
        let pairs = information_eigenpairs(&lam, Self::NAME)?;
        let b = nalgebra::DVector::from_column_slice(self.information_vector.as_slice());
        let mut m = Vec12::zeros();
        for (l, v) in &pairs {
            let s = v.dot(&b) / l;
            for (mi, vi) in m.iter_mut().zip(v.iter()) {
                *mi += s * vi;
            }
        }
        Ok((sqrt_info_from_eigenpairs(&pairs, 12), m))
    }

    /// Number of informative directions of Λ (0: the factor would cost nothing).
    ///
    /// # Errors
    ///
    /// As [`information_eigenpairs`] on Λ.
    pub fn rank(&self) -> Result<usize, GraphError> {
        let lam = DMatrix::from_column_slice(12, 12, self.information.as_slice());
        Ok(information_eigenpairs(&lam, Self::NAME)?.len())
    }
}

/// [`LinearInformation`] with its square root and `m` precomputed.
#[derive(Debug)]
struct WhitenedInformation {
    var: VarId,
    lin: Vec12,
    mean_delta: Vec12,
    w: DMatrix<f64>,
}

impl Factor for WhitenedInformation {
    fn name(&self) -> &'static str {
        LinearInformation::NAME
    }
    fn keys(&self) -> Vec<VarId> {
        vec![self.var]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::State12)]
    }
    fn error_dim(&self) -> usize {
        12
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let x = values.state12(self.var, LinearInformation::NAME)?;
        let e = delta(x, &self.lin) - self.mean_delta;
        error.copy_from_slice(e.as_slice());
        if let Some(j) = jacobian {
            j.fill_with_identity();
        }
        Ok(())
    }
    fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.w
    }
}

impl IntoFactor for LinearInformation {
    fn into_factor(self) -> Result<Box<dyn Factor>, GraphError> {
        let (w, mean_delta) = self.square_root()?;
        Ok(Box::new(WhitenedInformation {
            var: self.var,
            lin: self.lin,
            mean_delta,
            w,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::numeric;
    use crate::graph::Graph;
    use crate::solve::{SolverOptions, solve};
    use std::f64::consts::PI;
    use std::ops::AddAssign;

    type Mat12 = SMatrix<f64, 12, 12>;

    fn state(seed: f64) -> [f64; 12] {
        let mut x = [0.0; 12];
        for (i, v) in x.iter_mut().enumerate() {
            *v = (seed + i as f64 * 0.37).sin() * 2.0;
        }
        x[state::HEADING] = 3.1;
        x
    }

    /// Constant-velocity Φ with heading coupled into north (as a DVL model does).
    fn coupled_phi() -> Mat12 {
        let mut phi = Mat12::identity();
        for i in 0..6 {
            phi[(i, i + 6)] = 0.5;
        }
        phi[(state::N, state::HEADING)] = 2.0;
        phi
    }

    /// A rank-3 PSD Λ and a b in its range.
    fn rank3_information() -> (Mat12, Vec12) {
        let mut lam = Mat12::zeros();
        let v = Vec12::from_fn(|i, _| (0.4 * i as f64).cos());
        lam += v * v.transpose() * 3.0;
        lam[(state::D, state::D)] += 4.0;
        lam[(state::HEADING, state::HEADING)] += 9.0;
        let b = lam * Vec12::from_fn(|i, _| 0.01 * i as f64 - 0.03);
        (lam, b)
    }

    fn cost(f: &dyn Factor, values: &Values) -> f64 {
        let mut e = vec![0.0; f.error_dim()];
        f.evaluate(values, &mut e, None).unwrap();
        0.5 * (f.sqrt_information() * nalgebra::DVector::from_vec(e)).norm_squared()
    }

    #[test]
    fn jacobians_match_numeric() {
        let mut g = Graph::new();
        let a = g.add_state12(state(0.1));
        let b = g.add_state12(state(0.9));
        let f = LinearConditional {
            from: a,
            to: b,
            phi: coupled_phi(),
            u: Vec12::from_element(0.01),
            covariance: Mat12::identity() * 0.1,
            lin_from: Vec12::from(state(0.15)),
            lin_to: Vec12::from(state(0.85)),
        }
        .into_factor()
        .unwrap();
        numeric::check(f.as_ref(), g.values(), 1e-6);
        let p = PriorState12 {
            var: a,
            mean: state(0.3),
            covariance: SMatrix::identity(),
        }
        .into_factor()
        .unwrap();
        numeric::check(p.as_ref(), g.values(), 1e-6);
        let (information, information_vector) = rank3_information();
        let i = LinearInformation {
            var: b,
            lin: Vec12::from(state(0.7)),
            information,
            information_vector,
        }
        .into_factor()
        .unwrap();
        assert_eq!(i.sqrt_information().nrows(), 3);
        numeric::check(i.as_ref(), g.values(), 1e-6);
    }

    /// The same heading on the other branch (+π side vs −π side) gives the same residual and
    /// cost; the plain `wrap(x_to − Φ x_from − u)` form does not.
    #[test]
    fn heading_near_pi_on_either_branch_gives_the_same_cost() {
        let phi = coupled_phi();
        let mut lin_from = Vec12::zeros();
        lin_from[state::HEADING] = 3.1;
        lin_from[state::VN] = 0.2;
        let u = Vec12::from_fn(|i, _| 0.003 * i as f64);
        let lin_to = phi * lin_from + u; // continuous branch, heading 3.1 + 0.033 > π
        let (information, information_vector) = rank3_information();
        let mut x_from = state(0.2);
        x_from[state::HEADING] = 3.12;
        let mut x_to = state(0.6);
        x_to[state::HEADING] = -3.13; // = 3.153 on lin_to's branch
        let mut x_from_other = x_from;
        x_from_other[state::HEADING] -= 2.0 * PI; // ≈ −3.163: same angle, −π side
        let mut x_to_other = x_to;
        x_to_other[state::HEADING] += 2.0 * PI;

        let mut costs = Vec::new();
        let mut residuals = Vec::new();
        for (xa, xb) in [
            (x_from, x_to),
            (x_from_other, x_to),
            (x_from, x_to_other),
            (x_from_other, x_to_other),
        ] {
            let mut g = Graph::new();
            let a = g.add_state12(xa);
            let b = g.add_state12(xb);
            let c = LinearConditional {
                from: a,
                to: b,
                phi,
                u,
                covariance: Mat12::identity() * 0.01,
                lin_from,
                lin_to,
            };
            residuals.push(c.residual(&xa, &xb));
            let i = LinearInformation {
                var: a,
                lin: lin_from,
                information,
                information_vector,
            };
            let total = cost(c.into_factor().unwrap().as_ref(), g.values())
                + cost(i.into_factor().unwrap().as_ref(), g.values());
            costs.push(total);
        }
        for k in 1..4 {
            assert!((residuals[k] - residuals[0]).amax() < 1e-12, "{k}");
            assert!((costs[k] - costs[0]).abs() < 1e-9 * costs[0], "{costs:?}");
        }
        // the old form: wrapping after the product moves north by 2π·Φ[N, heading]
        let plain = |xa: &[f64; 12], xb: &[f64; 12]| {
            let e = Vec12::from(*xb) - phi * Vec12::from(*xa) - u;
            e[state::N]
        };
        let jump = (plain(&x_from_other, &x_to) - plain(&x_from, &x_to)).abs();
        assert!((jump - 4.0 * PI).abs() < 1e-9, "{jump}");
    }

    /// prior + conditionals + (rank-deficient) information on a linear chain: the solver's
    /// optimum equals the dense information-form solution `H x = η`.
    #[test]
    fn linear_chain_matches_dense_information_solve() {
        let n = 4;
        let mut phi = coupled_phi();
        phi[(state::N, state::HEADING)] = 0.7;
        let q = {
            let mut q = Mat12::identity() * 0.02;
            q[(0, 1)] = 0.005;
            q[(1, 0)] = 0.005;
            q
        };
        let p = Mat12::identity() * 0.5;
        let mu = state(0.4).map(|v| 0.3 * v);
        let (lam, b) = rank3_information();
        let lin: Vec<Vec12> = (0..n)
            .map(|k| Vec12::from(state(1.0 + k as f64)) * 0.2)
            .collect();
        let us: Vec<Vec12> = (1..n)
            .map(|k| Vec12::from_fn(|i, _| 0.05 * ((k * 12 + i) as f64).sin()))
            .collect();

        let mut g = Graph::new();
        let ids: Vec<VarId> = lin.iter().map(|l| g.add_state12((*l).into())).collect();
        g.add_factor(PriorState12 {
            var: ids[0],
            mean: mu,
            covariance: p,
        })
        .unwrap();
        for k in 1..n {
            g.add_factor(LinearConditional {
                from: ids[k - 1],
                to: ids[k],
                phi,
                u: us[k - 1],
                covariance: q,
                lin_from: lin[k - 1],
                lin_to: lin[k],
            })
            .unwrap();
            g.add_factor(LinearInformation {
                var: ids[k - 1],
                lin: lin[k - 1],
                information: lam,
                information_vector: b,
            })
            .unwrap();
        }
        let rep = solve(&mut g, &SolverOptions::default()).unwrap();
        assert!(rep.termination.converged(), "{rep:?}");

        // dense oracle in absolute coordinates (no angle reaches ±π here)
        let dim = 12 * n;
        let mut h = DMatrix::<f64>::zeros(dim, dim);
        let mut eta = nalgebra::DVector::<f64>::zeros(dim);
        let pi = p.try_inverse().unwrap();
        h.view_mut((0, 0), (12, 12)).add_assign(&pi);
        eta.rows_mut(0, 12).add_assign(&(pi * Vec12::from(mu)));
        let om = q.try_inverse().unwrap();
        for k in 1..n {
            let (i, j) = (12 * (k - 1), 12 * k);
            let pto = phi.transpose() * om;
            h.view_mut((i, i), (12, 12)).add_assign(&(pto * phi + lam));
            h.view_mut((i, j), (12, 12)).add_assign(&(-pto));
            h.view_mut((j, i), (12, 12)).add_assign(&(-pto.transpose()));
            h.view_mut((j, j), (12, 12)).add_assign(&om);
            let u = us[k - 1];
            eta.rows_mut(i, 12)
                .add_assign(&(-pto * u + b + lam * lin[k - 1]));
            eta.rows_mut(j, 12).add_assign(&(om * u));
        }
        let x = h.cholesky().unwrap().solve(&eta);
        for k in 0..n {
            let s = g.values().state12(ids[k], "t").unwrap();
            for c in 0..12 {
                assert!(
                    (s[c] - x[12 * k + c]).abs() < 1e-8,
                    "state {k} comp {c}: {} vs {}",
                    s[c],
                    x[12 * k + c]
                );
            }
        }
    }

    #[test]
    fn zero_information_has_no_rows() {
        let mut g = Graph::new();
        let v = g.add_state12([0.0; 12]);
        let i = LinearInformation {
            var: v,
            lin: Vec12::zeros(),
            information: Mat12::zeros(),
            information_vector: Vec12::zeros(),
        };
        assert_eq!(i.rank().unwrap(), 0);
        let f = i.into_factor().unwrap();
        assert_eq!(f.sqrt_information().nrows(), 0);
        let mut bad = Mat12::identity();
        bad[(3, 3)] = -1.0;
        let neg = LinearInformation {
            var: v,
            lin: Vec12::zeros(),
            information: bad,
            information_vector: Vec12::zeros(),
        };
        assert!(neg.rank().is_err());
    }

    /// The 12-D state as the solver treats it: the retraction is plain addition
    /// ([`crate::graph::Value::retract`]), differences wrap the angle components
    /// ([`state::difference`]). As a group it is the abelian `ℝ⁹ × (S¹)³`: `X·Y = X ⊕ Y`,
    /// `X⁻¹ = −X`, `Exp(ξ) = 0 ⊕ ξ`, `Log X = X ⊟ 0`.
    #[derive(Debug, Clone, Copy)]
    struct State12([f64; 12]);

    impl crate::lie_laws::LieGroup for State12 {
        const DIM: usize = 12;
        fn identity() -> Self {
            State12([0.0; 12])
        }
        fn exp(xi: &nalgebra::DVector<f64>) -> Self {
            State12([0.0; 12]).compose(&State12(std::array::from_fn(|i| xi[i])))
        }
        fn log(&self) -> nalgebra::DVector<f64> {
            nalgebra::DVector::from_column_slice(&state::difference(&self.0, &[0.0; 12]))
        }
        fn compose(&self, other: &Self) -> Self {
            match crate::graph::Value::State12(self.0).retract(&other.0) {
                crate::graph::Value::State12(x) => State12(x),
                v => panic!("retract changed the kind: {v:?}"),
            }
        }
        fn inverse(&self) -> Self {
            State12(self.0.map(|x| -x))
        }
    }

    /// Angles in (−π, π) (`state` keeps roll and pitch in [−2, 2]), one heading near the wrap.
    fn state12_samples() -> Vec<nalgebra::DVector<f64>> {
        (0..4)
            .map(|k| {
                let mut x = state(k as f64 + 0.5);
                x[state::HEADING] = [3.0, -2.9, 0.4, -0.1][k];
                nalgebra::DVector::from_column_slice(&x)
            })
            .collect()
    }

    // The state is abelian, so `Ad = I`; it has no analytic Jacobians of its own (`Exp` and
    // `Log` have identity Jacobians; the factors' Jacobians are tested above).
    crate::lie_laws::lie_group_laws! {
        state12_laws: State12,
        samples: state12_samples(),
        adjoint: |_: &State12| nalgebra::DMatrix::identity(12, 12),
    }
}
