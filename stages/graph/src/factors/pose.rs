//! Pose factors: relative pose (registration / g2o edges), pose prior, and the multi-session
//! between-with-anchors factor. Errors live in the SE(3) tangent `[ω; v]`:
//!
//! ```text
//! relative:  e = Log(M⁻¹ · A⁻¹ B)            ∂e/∂δB = J_r⁻¹(e),  ∂e/∂δA = −J_r⁻¹(e)·Ad(B⁻¹A)
//! prior:     e = Log(M⁻¹ · X)                ∂e/∂δX = J_r⁻¹(e)
//! anchors:   W_i = A_a ∘ X_i, W_j = A_b ∘ X_j, e = Log(M⁻¹ · W_i⁻¹ W_j)
//!            ∂δW/∂δA = Ad(X⁻¹), ∂δW/∂δX = I
//! ```
//!
//! Information matrices are 6 × 6 in the `[ω; v]` (rotation first) order and may be
//! rank-deficient.

use super::{Measurement, information_sqrt_info};
use crate::error::GraphError;
use crate::graph::{PosePairJac, SlotKind, Value, Values, VarId};
use crate::kernel::Kernel;
use crate::se3::{Pose3, se3_right_jacobian_inv};
use nalgebra::{DMatrix, Matrix6, SMatrix};

fn write6(error: &mut [f64], e: &nalgebra::Vector6<f64>) {
    error.copy_from_slice(e.as_slice());
}

/// Relative-pose error between two pose-like variables.
fn eval_relative(
    values: &Values,
    a: VarId,
    b: VarId,
    measured_inv: &Pose3,
    name: &'static str,
    error: &mut [f64],
    jacobian: Option<&mut DMatrix<f64>>,
) -> Result<(), GraphError> {
    let (pa, ja) = values.pose_like(a, name)?;
    let (pb, jb) = values.pose_like(b, name)?;
    let rel = pa.between(&pb);
    let e = measured_inv.compose(&rel).log();
    write6(error, &e);
    if let Some(j) = jacobian {
        let jri = se3_right_jacobian_inv(&e);
        let da: Matrix6<f64> = -(jri * rel.inverse().adjoint());
        ja.chain_into(&da, j, 0, 0);
        jb.chain_into(&jri, j, 0, ja.dim());
    }
    Ok(())
}

/// [`eval_relative`] on two plain poses with fixed-size results (`None` for other kinds).
fn eval_relative_pair(
    values: &Values,
    a: VarId,
    b: VarId,
    measured_inv: &Pose3,
) -> Option<Result<PosePairJac, GraphError>> {
    let (Some(Value::Pose(pa)), Some(Value::Pose(pb))) =
        (values.vals.get(a.0), values.vals.get(b.0))
    else {
        return None;
    };
    let rel = pa.between(pb);
    let e = measured_inv.compose(&rel).log();
    let jri = se3_right_jacobian_inv(&e);
    let da: Matrix6<f64> = -(jri * rel.inverse().adjoint());
    Some(Ok((e, da, jri)))
}

/// Registration between the poses of two states (or poses): `measured_a_from_b ≈ A⁻¹ B`.
#[derive(Debug, Clone)]
pub struct RelativePose {
    /// First state (the frame `a`).
    pub a: VarId,
    /// Second state.
    pub b: VarId,
    /// Measured pose of `b` in `a`.
    pub measured_a_from_b: Pose3,
    /// Information in `[ω; v]` order; PSD, possibly rank-deficient.
    pub information: SMatrix<f64, 6, 6>,
    /// Robust kernel.
    pub kernel: Kernel,
}

impl Measurement for RelativePose {
    const NAME: &'static str = "RelativePose";
    fn keys(&self) -> Vec<VarId> {
        vec![self.a, self.b]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::PoseLike; 2]
    }
    fn error_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        eval_relative(
            values,
            self.a,
            self.b,
            &self.measured_a_from_b.inverse(),
            Self::NAME,
            error,
            jacobian,
        )
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        information_sqrt_info(&self.information, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        self.kernel
    }
    fn evaluate_pose_pair(&self, values: &Values) -> Option<Result<PosePairJac, GraphError>> {
        eval_relative_pair(values, self.a, self.b, &self.measured_a_from_b.inverse())
    }
}

/// g2o-style between factor on two poses: `measured ≈ A⁻¹ B`.
#[derive(Debug, Clone)]
pub struct BetweenPose {
    /// First pose.
    pub a: VarId,
    /// Second pose.
    pub b: VarId,
    /// Measured `a_from_b`.
    pub measured: Pose3,
    /// Information in `[ω; v]` order.
    pub information: SMatrix<f64, 6, 6>,
}

impl Measurement for BetweenPose {
    const NAME: &'static str = "BetweenPose";
    fn keys(&self) -> Vec<VarId> {
        vec![self.a, self.b]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::PoseLike; 2]
    }
    fn error_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        eval_relative(
            values,
            self.a,
            self.b,
            &self.measured.inverse(),
            Self::NAME,
            error,
            jacobian,
        )
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        information_sqrt_info(&self.information, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
    fn evaluate_pose_pair(&self, values: &Values) -> Option<Result<PosePairJac, GraphError>> {
        eval_relative_pair(values, self.a, self.b, &self.measured.inverse())
    }
}

/// Prior on a pose (or on the pose of a state): `e = Log(mean⁻¹ X)`.
#[derive(Debug, Clone)]
pub struct PriorPose {
    /// Variable.
    pub var: VarId,
    /// Prior mean.
    pub mean: Pose3,
    /// Information in `[ω; v]` order.
    pub information: SMatrix<f64, 6, 6>,
}

impl Measurement for PriorPose {
    const NAME: &'static str = "PriorPose";
    fn keys(&self) -> Vec<VarId> {
        vec![self.var]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::PoseLike]
    }
    fn error_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let (x, jx) = values.pose_like(self.var, Self::NAME)?;
        let e = self.mean.between(&x).log();
        write6(error, &e);
        if let Some(j) = jacobian {
            jx.chain_into(&se3_right_jacobian_inv(&e), j, 0, 0);
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        information_sqrt_info(&self.information, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
}

/// Multi-session link: `measured ≈ (anchor_a ∘ x_i)⁻¹ ∘ (anchor_b ∘ x_j)` — the pose of
/// `x_j` (session b) seen from `x_i` (session a), each session placed in the world by its
/// anchor. `x_i`, `x_j` may be states or poses; anchors may also be either.
#[derive(Debug, Clone)]
pub struct BetweenWithAnchors {
    /// Anchor (world_from_session) of session a.
    pub anchor_a: VarId,
    /// Variable in session a.
    pub x_i: VarId,
    /// Anchor of session b.
    pub anchor_b: VarId,
    /// Variable in session b.
    pub x_j: VarId,
    /// Measured `i_from_j`.
    pub measured: Pose3,
    /// Information in `[ω; v]` order; PSD, possibly rank-deficient.
    pub information: SMatrix<f64, 6, 6>,
    /// Robust kernel.
    pub kernel: Kernel,
}

impl Measurement for BetweenWithAnchors {
    const NAME: &'static str = "BetweenWithAnchors";
    fn keys(&self) -> Vec<VarId> {
        vec![self.anchor_a, self.x_i, self.anchor_b, self.x_j]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::PoseLike; 4]
    }
    fn error_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let (aa, jaa) = values.pose_like(self.anchor_a, Self::NAME)?;
        let (xi, jxi) = values.pose_like(self.x_i, Self::NAME)?;
        let (ab, jab) = values.pose_like(self.anchor_b, Self::NAME)?;
        let (xj, jxj) = values.pose_like(self.x_j, Self::NAME)?;
        let wi = aa.compose(&xi);
        let wj = ab.compose(&xj);
        let rel = wi.between(&wj);
        let e = self.measured.inverse().compose(&rel).log();
        write6(error, &e);
        if let Some(j) = jacobian {
            let jri = se3_right_jacobian_inv(&e);
            let dwi: Matrix6<f64> = -(jri * rel.inverse().adjoint());
            let mut c = 0;
            jaa.chain_into(&(dwi * xi.inverse().adjoint()), j, 0, c);
            c += jaa.dim();
            jxi.chain_into(&dwi, j, 0, c);
            c += jxi.dim();
            jab.chain_into(&(jri * xj.inverse().adjoint()), j, 0, c);
            c += jab.dim();
            jxj.chain_into(&jri, j, 0, c);
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        information_sqrt_info(&self.information, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        self.kernel
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{IntoFactor, numeric};
    use crate::graph::Graph;
    use nalgebra::Vector6;

    fn pose(a: f64) -> Pose3 {
        Pose3::exp(&Vector6::new(
            0.3 * a,
            -0.5 + a,
            0.2,
            1.0 + a,
            -2.0,
            0.5 * a,
        ))
    }

    fn st(a: f64) -> [f64; 12] {
        let mut x = [0.0; 12];
        for (i, v) in x.iter_mut().enumerate() {
            *v = (a + 0.7 * i as f64).cos();
        }
        x
    }

    #[test]
    fn jacobians_match_numeric() {
        let mut g = Graph::new();
        let p0 = g.add_pose(pose(0.1));
        let p1 = g.add_pose(pose(0.7));
        let s0 = g.add_state12(st(0.2));
        let s1 = g.add_state12(st(1.3));
        let info = SMatrix::<f64, 6, 6>::identity();
        let m = pose(0.4);
        let fs: Vec<Box<dyn crate::graph::Factor>> = vec![
            RelativePose {
                a: s0,
                b: s1,
                measured_a_from_b: m,
                information: info,
                kernel: Kernel::None,
            }
            .into_factor()
            .unwrap(),
            RelativePose {
                a: p0,
                b: s1,
                measured_a_from_b: m,
                information: info,
                kernel: Kernel::None,
            }
            .into_factor()
            .unwrap(),
            BetweenPose {
                a: p0,
                b: p1,
                measured: m,
                information: info,
            }
            .into_factor()
            .unwrap(),
            PriorPose {
                var: s0,
                mean: m,
                information: info,
            }
            .into_factor()
            .unwrap(),
            PriorPose {
                var: p1,
                mean: m,
                information: info,
            }
            .into_factor()
            .unwrap(),
            BetweenWithAnchors {
                anchor_a: p0,
                x_i: s0,
                anchor_b: p1,
                x_j: s1,
                measured: m,
                information: info,
                kernel: Kernel::None,
            }
            .into_factor()
            .unwrap(),
            // same session: both anchors identical (duplicate key)
            BetweenWithAnchors {
                anchor_a: p0,
                x_i: s0,
                anchor_b: p0,
                x_j: s1,
                measured: m,
                information: info,
                kernel: Kernel::None,
            }
            .into_factor()
            .unwrap(),
        ];
        for f in &fs {
            numeric::check(f.as_ref(), g.values(), 1e-6);
        }
    }

    #[test]
    fn pose_pair_fast_path_matches_generic() {
        let mut g = Graph::new();
        let p0 = g.add_pose(pose(0.1));
        let p1 = g.add_pose(pose(0.7));
        let s1 = g.add_state12(st(1.3));
        let info = SMatrix::<f64, 6, 6>::identity();
        let m = pose(0.4);
        let between = BetweenPose {
            a: p0,
            b: p1,
            measured: m,
            information: info,
        }
        .into_factor()
        .unwrap();
        let relative = RelativePose {
            a: p1,
            b: p0,
            measured_a_from_b: m,
            information: info,
            kernel: Kernel::Huber(1.0),
        }
        .into_factor()
        .unwrap();
        for f in [&between, &relative] {
            let (e, ja, jb) = f.evaluate_pose_pair(g.values()).unwrap().unwrap();
            let mut e_ref = [0.0; 6];
            let mut j_ref = DMatrix::zeros(6, 12);
            f.evaluate(g.values(), &mut e_ref, Some(&mut j_ref))
                .unwrap();
            for r in 0..6 {
                assert!((e[r] - e_ref[r]).abs() < 1e-14);
                for c in 0..6 {
                    assert!((ja[(r, c)] - j_ref[(r, c)]).abs() < 1e-14);
                    assert!((jb[(r, c)] - j_ref[(r, 6 + c)]).abs() < 1e-14);
                }
            }
        }
        // a 12-D state is not a plain pose: the generic path must be used
        let mixed = RelativePose {
            a: p0,
            b: s1,
            measured_a_from_b: m,
            information: info,
            kernel: Kernel::None,
        }
        .into_factor()
        .unwrap();
        assert!(mixed.evaluate_pose_pair(g.values()).is_none());
    }

    #[test]
    fn zero_error_at_truth() {
        let mut g = Graph::new();
        let a = g.add_pose(pose(0.1));
        let b = g.add_pose(pose(0.9));
        let f = BetweenPose {
            a,
            b,
            measured: pose(0.1).between(&pose(0.9)),
            information: SMatrix::identity(),
        };
        let mut e = [1.0; 6];
        f.evaluate(g.values(), &mut e, None).unwrap();
        assert!(e.iter().all(|x| x.abs() < 1e-12));
    }
}
