//! Factors on the 12-D vehicle state: prior and linear-Gaussian conditional.

use super::Measurement;
use crate::error::GraphError;
use crate::graph::{SlotKind, Values, VarId, VarKind};
use crate::kernel::Kernel;
use crate::noise::sqrt_info_from_covariance;
use nalgebra::{DMatrix, SMatrix, SVector};
use seachange_core::state;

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
        sqrt_info_from_covariance(
            &DMatrix::from_column_slice(12, 12, self.covariance.as_slice()),
            Self::NAME,
        )
    }
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
}

/// Linear-Gaussian conditional from the navigation filter:
/// `x_to = Φ x_from + u + w`, `w ~ N(0, Σ)`; error `e = x_to − Φ x_from − u` with the angle
/// components wrapped to (−π, π].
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
        let a = SVector::<f64, 12>::from_column_slice(values.state12(self.from, Self::NAME)?);
        let b = SVector::<f64, 12>::from_column_slice(values.state12(self.to, Self::NAME)?);
        let e = b - self.phi * a - self.u;
        error.copy_from_slice(e.as_slice());
        for &i in &state::ANGLES {
            error[i] = seachange_core::frames::wrap_pi(error[i]);
        }
        if let Some(j) = jacobian {
            j.view_mut((0, 0), (12, 12)).copy_from(&(-self.phi));
            j.view_mut((0, 12), (12, 12)).fill_with_identity();
        }
        Ok(())
    }
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError> {
        sqrt_info_from_covariance(
            &DMatrix::from_column_slice(12, 12, self.covariance.as_slice()),
            Self::NAME,
        )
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

    fn state(seed: f64) -> [f64; 12] {
        let mut x = [0.0; 12];
        for (i, v) in x.iter_mut().enumerate() {
            *v = (seed + i as f64 * 0.37).sin() * 2.0;
        }
        x[state::HEADING] = 3.1;
        x
    }

    #[test]
    fn jacobians_match_numeric() {
        let mut g = Graph::new();
        let a = g.add_state12(state(0.1));
        let b = g.add_state12(state(0.9));
        let mut phi = SMatrix::<f64, 12, 12>::identity();
        for i in 0..3 {
            phi[(i, i + 6)] = 0.5;
        }
        phi[(5, 11)] = 0.5;
        let f = LinearConditional {
            from: a,
            to: b,
            phi,
            u: SVector::<f64, 12>::from_element(0.01),
            covariance: SMatrix::<f64, 12, 12>::identity() * 0.1,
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
    }

    #[test]
    fn conditional_error_wraps_heading() {
        let mut g = Graph::new();
        let mut xa = [0.0; 12];
        xa[state::HEADING] = 3.1;
        let mut xb = [0.0; 12];
        xb[state::HEADING] = -3.1;
        let a = g.add_state12(xa);
        let b = g.add_state12(xb);
        let f = LinearConditional {
            from: a,
            to: b,
            phi: SMatrix::identity(),
            u: SVector::zeros(),
            covariance: SMatrix::identity(),
        };
        let mut e = [0.0; 12];
        f.evaluate(g.values(), &mut e, None).unwrap();
        let expect = 2.0 * std::f64::consts::PI - 6.2;
        assert!(
            (e[state::HEADING] - expect).abs() < 1e-12,
            "{}",
            e[state::HEADING]
        );
    }
}
