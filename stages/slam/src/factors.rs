//! Graph factors that carry the navigation stage's conditional dead-reckoning factors in
//! their exact, branch-safe delta form.
//!
//! * [`DrConditional`]: `r = δ_{k+1} − Φ δ_k − (Φ x̄_k + u − x̄_{k+1})`, `δ = x ⊟ x̄` (angles
//!   wrapped) about the navigation filter's nominal `x̄`, `r ~ N(0, Σ)`; Jacobian `[−Φ, I]`.
//!   Working in deltas keeps the heading branch of `x̄` (the plain `x_{k+1} − Φ x_k − u`
//!   form breaks when a heading near ±π is represented on the other branch, because Φ
//!   couples heading into position).
//! * [`DrInformation`]: the interval's information about `x_k`, cost
//!   `½ δᵀΛδ − bᵀδ` with `b = η − Λ x̄_k`; written as `½ |W (δ − m)|²` with `Λ = WᵀW`
//!   (rank-revealing, null directions dropped) and `m = Λ⁺ b`.

use nalgebra::{DMatrix, SymmetricEigen};
use seachange_core::state::{ANGLES, DIM};
use seachange_graph::graph::{Factor, SlotKind, Values, VarId, VarKind};
use seachange_graph::noise::sqrt_info_from_covariance;
use seachange_graph::{GraphError, Kernel};
use seachange_nav::ConditionalFactor;

fn delta(x: &[f64; DIM], lin: &nalgebra::SVector<f64, DIM>) -> nalgebra::SVector<f64, DIM> {
    let mut d = nalgebra::SVector::<f64, DIM>::from_fn(|i, _| x[i] - lin[i]);
    for &i in &ANGLES {
        d[i] = seachange_core::frames::wrap_pi(d[i]);
    }
    d
}

/// Conditional DR factor between two consecutive submap-origin states.
#[derive(Debug)]
pub struct DrConditional {
    from: VarId,
    to: VarId,
    factor: ConditionalFactor,
    w: DMatrix<f64>,
}

impl DrConditional {
    /// From a navigation conditional factor.
    pub fn new(from: VarId, to: VarId, factor: ConditionalFactor) -> Result<Self, GraphError> {
        let cov = DMatrix::from_column_slice(DIM, DIM, factor.sigma.as_slice());
        let w = sqrt_info_from_covariance(&cov, "DrConditional")?;
        Ok(DrConditional {
            from,
            to,
            factor,
            w,
        })
    }
}

impl Factor for DrConditional {
    fn name(&self) -> &'static str {
        "DrConditional"
    }
    fn keys(&self) -> Vec<VarId> {
        vec![self.from, self.to]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::State12); 2]
    }
    fn error_dim(&self) -> usize {
        DIM
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let a = values.state12(self.from, "DrConditional")?;
        let b = values.state12(self.to, "DrConditional")?;
        let r = self.factor.residual(a, b);
        error.copy_from_slice(r.as_slice());
        if let Some(j) = jacobian {
            j.view_mut((0, 0), (DIM, DIM))
                .copy_from(&(-self.factor.phi));
            j.view_mut((0, DIM), (DIM, DIM)).fill_with_identity();
        }
        Ok(())
    }
    fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.w
    }
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
}

/// The information an interval's measurements carry about its first state.
#[derive(Debug)]
pub struct DrInformation {
    var: VarId,
    lin: nalgebra::SVector<f64, DIM>,
    mean_delta: nalgebra::SVector<f64, DIM>,
    w: DMatrix<f64>,
}

impl DrInformation {
    /// From a navigation conditional factor; `None` when Λ is (numerically) zero.
    pub fn new(var: VarId, factor: &ConditionalFactor) -> Option<Self> {
        let (lam, b) = factor.info_in_delta();
        let sym = (lam + lam.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym);
        let lmax = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
        if lmax.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || !lmax.is_finite() {
            return None;
        }
        let keep: Vec<usize> = (0..DIM)
            .filter(|&i| eig.eigenvalues[i] > 1e-12 * lmax)
            .collect();
        let mut w = DMatrix::zeros(keep.len(), DIM);
        let mut mean = nalgebra::SVector::<f64, DIM>::zeros();
        for (row, &i) in keep.iter().enumerate() {
            let l = eig.eigenvalues[i];
            let u = eig.eigenvectors.column(i);
            mean += u * (u.dot(&b) / l);
            for c in 0..DIM {
                w[(row, c)] = l.sqrt() * u[c];
            }
        }
        Some(DrInformation {
            var,
            lin: factor.lin_from,
            mean_delta: mean,
            w,
        })
    }
}

impl Factor for DrInformation {
    fn name(&self) -> &'static str {
        "DrInformation"
    }
    fn keys(&self) -> Vec<VarId> {
        vec![self.var]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::State12)]
    }
    fn error_dim(&self) -> usize {
        DIM
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let x = values.state12(self.var, "DrInformation")?;
        let d = delta(x, &self.lin) - self.mean_delta;
        error.copy_from_slice(d.as_slice());
        if let Some(j) = jacobian {
            j.fill_with_identity();
        }
        Ok(())
    }
    fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.w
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

    #[test]
    fn conditional_residual_is_branch_safe() {
        let f = cf();
        let mut g = seachange_graph::Graph::new();
        let mut a = [0.0; 12];
        a[5] = 3.1 - 2.0 * std::f64::consts::PI; // same heading, other branch
        let mut b = [0.0; 12];
        b[0] = 1.0;
        b[5] = 3.1;
        let va = g.add_state12(a);
        let vb = g.add_state12(b);
        let fac = DrConditional::new(va, vb, f).unwrap();
        let mut e = vec![0.0; 12];
        fac.evaluate(g.values(), &mut e, None).unwrap();
        assert!(e.iter().all(|v| v.abs() < 1e-9), "{e:?}");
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

    #[test]
    fn information_factor_minimum_is_lambda_pinv_b() {
        let f = cf();
        let mut g = seachange_graph::Graph::new();
        let mut x = [0.0; 12];
        x[5] = 3.1;
        x[2] = 0.2; // Λ m = b → m = 0.8 / 4 = 0.2
        let v = g.add_state12(x);
        let fac = DrInformation::new(v, &f).unwrap();
        let mut e = vec![0.0; 12];
        fac.evaluate(g.values(), &mut e, None).unwrap();
        let r = fac.sqrt_information() * nalgebra::DVector::from_vec(e);
        assert_eq!(r.len(), 1);
        assert!(r[0].abs() < 1e-12);
    }
}
