//! Position factors: USBL absolute position, LBL range, point prior.
//!
//! With a sensor lever arm `l` (body frame) on a pose `(R, t)`, the sensor sits at
//! `q = t + R l`; under the right perturbation `[ω; v]`, `∂q = [−R[l]×, R]`.

use super::{Measurement, covariance_sqrt_info};
use crate::error::GraphError;
use crate::graph::{SlotKind, Values, VarId, VarKind};
use crate::kernel::Kernel;
use crate::noise::sqrt_info_from_sigmas;
use nalgebra::{DMatrix, Matrix3, SMatrix, Vector3};
use seachange_core::frames::skew;

fn sensor_position(
    values: &Values,
    var: VarId,
    lever: &[f64; 3],
    name: &'static str,
) -> Result<(Vector3<f64>, SMatrix<f64, 3, 6>, crate::graph::PoseJac), GraphError> {
    let (p, jp) = values.pose_like(var, name)?;
    let l = Vector3::new(lever[0], lever[1], lever[2]);
    let r = p.matrix_r();
    let q = p.translation + r * l;
    let mut dq = SMatrix::<f64, 3, 6>::zeros();
    dq.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-(r * skew(&l))));
    dq.fixed_view_mut::<3, 3>(0, 3).copy_from(r);
    Ok((q, dq, jp))
}

/// Absolute position of a sensor on the vehicle (USBL fix): `e = t + R l + b − z`,
/// `e ~ N(0, Σ)`, with `b` the optional constant bias shared by every fix of the sensor (a
/// point variable; without it `b = 0`).
#[derive(Debug, Clone)]
pub struct AbsolutePosition {
    /// State (or pose) variable.
    pub var: VarId,
    /// Sensor position in the body frame, metres.
    pub lever_arm_body: [f64; 3],
    /// Measured sensor position, site NED metres.
    pub position_ned: [f64; 3],
    /// Measurement covariance, m².
    pub covariance: Matrix3<f64>,
    /// Robust kernel.
    pub kernel: Kernel,
    /// The sensor's constant bias (a `Point3` variable), if modelled.
    pub bias: Option<VarId>,
}

impl Measurement for AbsolutePosition {
    const NAME: &'static str = "AbsolutePosition";
    fn keys(&self) -> Vec<VarId> {
        let mut k = vec![self.var];
        k.extend(self.bias);
        k
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        let mut k = vec![SlotKind::PoseLike];
        if self.bias.is_some() {
            k.push(SlotKind::Exact(VarKind::Point3));
        }
        k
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
        let (q, dq, jp) = sensor_position(values, self.var, &self.lever_arm_body, Self::NAME)?;
        let b = match self.bias {
            Some(v) => *values.point3(v, Self::NAME)?,
            None => Vector3::zeros(),
        };
        let z = Vector3::new(
            self.position_ned[0],
            self.position_ned[1],
            self.position_ned[2],
        );
        error.copy_from_slice((q + b - z).as_slice());
        if let Some(j) = jacobian {
            jp.chain_into(&dq, j, 0, 0);
            if self.bias.is_some() {
                let c = jp.dim();
                j.view_mut((0, c), (3, 3)).fill_with_identity();
            }
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        covariance_sqrt_info(&self.covariance, Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        self.kernel
    }
}

/// Range from a vehicle-mounted transducer to a point (LBL beacon):
/// `e = |t + R l − b| − range_m`, `e ~ N(0, σ²)`.
#[derive(Debug, Clone)]
pub struct Range {
    /// State (or pose) variable.
    pub state: VarId,
    /// Beacon (point) variable.
    pub point: VarId,
    /// Transducer position in the body frame, metres.
    pub lever_arm_body: [f64; 3],
    /// Measured range, metres.
    pub range_m: f64,
    /// Range standard deviation, metres.
    pub sigma_m: f64,
    /// Robust kernel.
    pub kernel: Kernel,
}

impl Measurement for Range {
    const NAME: &'static str = "Range";
    fn keys(&self) -> Vec<VarId> {
        vec![self.state, self.point]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::PoseLike, SlotKind::Exact(VarKind::Point3)]
    }
    fn error_dim(&self) -> usize {
        1
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        let (q, dq, jp) = sensor_position(values, self.state, &self.lever_arm_body, Self::NAME)?;
        let b = values.point3(self.point, Self::NAME)?;
        let d = q - b;
        let n = d.norm();
        error[0] = n - self.range_m;
        if let Some(j) = jacobian {
            let u = if n > 1e-12 { d / n } else { Vector3::zeros() };
            let ut = u.transpose();
            jp.chain_into(&(ut * dq), j, 0, 0);
            let c = jp.dim();
            j.view_mut((0, c), (1, 3)).copy_from(&(-ut));
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        sqrt_info_from_sigmas(&[self.sigma_m], Self::NAME)
    }
    fn kernel(&self) -> Kernel {
        self.kernel
    }
}

/// Gaussian prior on a point: `e = p − mean`.
#[derive(Debug, Clone)]
pub struct PriorPoint3 {
    /// Point variable.
    pub var: VarId,
    /// Prior mean, metres.
    pub mean: [f64; 3],
    /// Covariance, m².
    pub covariance: Matrix3<f64>,
}

impl Measurement for PriorPoint3 {
    const NAME: &'static str = "PriorPoint3";
    fn keys(&self) -> Vec<VarId> {
        vec![self.var]
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        vec![SlotKind::Exact(VarKind::Point3)]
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
        let p = values.point3(self.var, Self::NAME)?;
        for i in 0..3 {
            error[i] = p[i] - self.mean[i];
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{IntoFactor, numeric};
    use crate::graph::Graph;
    use crate::se3::Pose3;
    use nalgebra::Vector6;

    #[test]
    fn jacobians_match_numeric() {
        let mut g = Graph::new();
        let mut x = [0.0; 12];
        for (i, v) in x.iter_mut().enumerate() {
            *v = (0.3 + i as f64).sin();
        }
        let s = g.add_state12(x);
        let p = g.add_pose(Pose3::exp(&Vector6::new(0.2, -0.4, 1.0, 3.0, 1.0, -2.0)));
        let b = g.add_point3([10.0, -5.0, 30.0]);
        let lever = [0.5, -0.2, 1.5];
        let cov = Matrix3::new(2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5);
        let fs: Vec<Box<dyn crate::graph::Factor>> = vec![
            AbsolutePosition {
                var: s,
                lever_arm_body: lever,
                position_ned: [1.0, 2.0, 3.0],
                covariance: cov,
                kernel: Kernel::None,
                bias: Some(b),
            }
            .into_factor()
            .unwrap(),
            AbsolutePosition {
                var: p,
                lever_arm_body: lever,
                position_ned: [1.0, 2.0, 3.0],
                covariance: cov,
                kernel: Kernel::None,
                bias: None,
            }
            .into_factor()
            .unwrap(),
            Range {
                state: s,
                point: b,
                lever_arm_body: lever,
                range_m: 30.0,
                sigma_m: 0.1,
                kernel: Kernel::None,
            }
            .into_factor()
            .unwrap(),
            Range {
                state: p,
                point: b,
                lever_arm_body: lever,
                range_m: 30.0,
                sigma_m: 0.1,
                kernel: Kernel::None,
            }
            .into_factor()
            .unwrap(),
            PriorPoint3 {
                var: b,
                mean: [9.0, -4.0, 31.0],
                covariance: cov,
            }
            .into_factor()
            .unwrap(),
        ];
        for f in &fs {
            numeric::check(f.as_ref(), g.values(), 1e-6);
        }
    }
}
