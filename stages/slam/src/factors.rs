//! SLAM's graph factors.
//!
//! * [`dr_conditional`] / [`dr_information`]: the navigation stage's conditional
//!   dead-reckoning factor `x_{k+1} = Φ x_k + u + w` (and the interval's information about
//!   `x_k`) as the graph crate's [`LinearConditional`] / [`LinearInformation`], which evaluate
//!   it in the exact, branch-safe delta form about the navigation filter's nominal `x̄`
//!   (`r = δ_{k+1} − Φ δ_k − (Φ x̄_k + u − x̄_{k+1})`, `δ = x ⊟ x̄`; information cost
//!   `½ δᵀΛδ − bᵀδ`, `b = η − Λ x̄_k`).
//! * [`LinkTranslation`]: a 3-DoF registration link on two origin positions.

use nalgebra::DMatrix;
use seachange_core::state::DIM;
use seachange_graph::graph::{Factor, SlotKind, Values, VarId, VarKind};
use seachange_graph::{GraphError, Kernel, LinearConditional, LinearInformation};
use seachange_nav::ConditionalFactor;

/// The conditional DR factor between two consecutive submap-origin states.
pub fn dr_conditional(from: VarId, to: VarId, factor: &ConditionalFactor) -> LinearConditional {
    LinearConditional {
        from,
        to,
        phi: factor.phi,
        u: factor.u,
        covariance: factor.sigma,
        lin_from: factor.lin_from,
        lin_to: factor.lin_to,
    }
}

/// The information an interval's measurements carry about its first state.
pub fn dr_information(var: VarId, factor: &ConditionalFactor) -> LinearInformation {
    let (information, information_vector) = factor.info_in_delta();
    LinearInformation {
        var,
        lin: factor.lin_from,
        information,
        information_vector,
    }
}

/// A 3-DoF registration link on the world-frame offset of two origin positions:
/// `e = (p_b − p_a) − t`, information `Ω₃` (rank-deficient allowed), robust kernel. The
/// submap clouds are built in NED-aligned level frames from the per-ping DR attitude, so their
/// measured offset does not depend on the origins' headings; using it directly (instead of a
/// body-frame relative pose) keeps a translation link from pulling the origin heading through
/// the origin-to-origin lever.
#[derive(Debug)]
pub struct LinkTranslation {
    a: VarId,
    b: VarId,
    t: nalgebra::Vector3<f64>,
    w: DMatrix<f64>,
    kernel: Kernel,
}

impl LinkTranslation {
    /// From the measured offset (level frame of a = NED axes) and its 3×3 information.
    pub fn new(
        a: VarId,
        b: VarId,
        t: nalgebra::Vector3<f64>,
        information: &nalgebra::Matrix3<f64>,
        kernel: Kernel,
    ) -> Result<Self, GraphError> {
        let info = DMatrix::from_column_slice(3, 3, information.as_slice());
        let w = seachange_graph::noise::sqrt_info_from_information(&info, "LinkTranslation")?;
        Ok(LinkTranslation { a, b, t, w, kernel })
    }
}

impl Factor for LinkTranslation {
    fn name(&self) -> &'static str {
        "LinkTranslation"
    }
    fn keys(&self) -> Vec<VarId> {
        vec![self.a, self.b]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::State12); 2]
    }
    fn error_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let a = values.state12(self.a, "LinkTranslation")?;
        let b = values.state12(self.b, "LinkTranslation")?;
        for k in 0..3 {
            error[k] = b[k] - a[k] - self.t[k];
        }
        if let Some(j) = jacobian {
            j.fill(0.0);
            for k in 0..3 {
                j[(k, k)] = -1.0;
                j[(k, DIM + k)] = 1.0;
            }
        }
        Ok(())
    }
    fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.w
    }
    fn kernel(&self) -> Kernel {
        self.kernel
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, SVector};
    use seachange_graph::IntoFactor;

    fn cf() -> ConditionalFactor {
        let mut phi = SMatrix::<f64, 12, 12>::identity();
        phi[(5, 5)] = 0.1;
        phi[(0, 5)] = 2.0; // heading couples into north
        let mut lin_from = SVector::<f64, 12>::zeros();
        lin_from[5] = 3.1;
        let mut lin_to = lin_from;
        lin_to[0] = 1.0;
        let mut lam = SMatrix::<f64, 12, 12>::zeros();
        lam[(2, 2)] = 4.0;
        ConditionalFactor {
            from_time_s: 0.0,
            to_time_s: 1.0,
            phi,
            u: lin_to - phi * lin_from,
            sigma: SMatrix::<f64, 12, 12>::identity() * 0.01,
            info_from: lam,
            info_vec_from: lam * lin_from
                + SVector::<f64, 12>::from_fn(|i, _| if i == 2 { 0.8 } else { 0.0 }),
            lin_from,
            lin_to,
        }
    }

    /// The graph factor evaluates navigation's residual (the oracle), on either heading branch.
    #[test]
    fn conditional_matches_navigation_residual() {
        let f = cf();
        let mut g = seachange_graph::Graph::new();
        let mut a = [0.0; 12];
        a[5] = 3.1 - 2.0 * std::f64::consts::PI; // same heading, other branch
        a[0] = 0.3;
        let mut b = [0.0; 12];
        b[0] = 1.2;
        b[5] = 3.05;
        let va = g.add_state12(a);
        let vb = g.add_state12(b);
        let fac = dr_conditional(va, vb, &f).into_factor().unwrap();
        let mut e = vec![0.0; 12];
        fac.evaluate(g.values(), &mut e, None).unwrap();
        let r = f.residual(&a, &b);
        assert!(
            e.iter().zip(r.iter()).all(|(x, y)| (x - y).abs() < 1e-12),
            "{e:?} {r}"
        );
        assert!((e[0] - (0.2 - 0.3)).abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn information_factor_minimum_is_lambda_pinv_b() {
        let f = cf();
        let mut g = seachange_graph::Graph::new();
        let mut x = [0.0; 12];
        x[5] = 3.1;
        x[2] = 0.2; // Λ m = b → m = 0.8 / 4 = 0.2
        let v = g.add_state12(x);
        let info = dr_information(v, &f);
        assert_eq!(info.rank().unwrap(), 1);
        let fac = info.into_factor().unwrap();
        let mut e = vec![0.0; 12];
        fac.evaluate(g.values(), &mut e, None).unwrap();
        let r = fac.sqrt_information() * nalgebra::DVector::from_vec(e);
        assert_eq!(r.len(), 1);
        assert!(r[0].abs() < 1e-12);
    }

    #[test]
    fn translation_link_error_and_rank_deficient_information() {
        let mut g = seachange_graph::Graph::new();
        let mut a = [0.0; 12];
        a[0] = 1.0;
        let mut b = [0.0; 12];
        b[0] = 4.0;
        b[1] = 2.0;
        b[5] = 1.0; // heading does not enter
        let (va, vb) = (g.add_state12(a), g.add_state12(b));
        let info = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(100.0, 0.0, 400.0));
        let f = LinkTranslation::new(
            va,
            vb,
            nalgebra::Vector3::new(3.0, 1.5, 0.0),
            &info,
            Kernel::None,
        )
        .unwrap();
        let mut e = vec![0.0; 3];
        let mut j = DMatrix::zeros(3, 24);
        f.evaluate(g.values(), &mut e, Some(&mut j)).unwrap();
        assert_eq!(e, vec![0.0, 0.5, 0.0]);
        assert_eq!(f.sqrt_information().nrows(), 2); // east unobserved
        let r = f.sqrt_information() * nalgebra::DVector::from_vec(e);
        assert!(r.norm() < 1e-12, "the unobserved east error costs nothing");
        assert_eq!(j[(0, 0)], -1.0);
        assert_eq!(j[(1, 13)], 1.0);
    }
}
