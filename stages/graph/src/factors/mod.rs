//! The project's factors. Each public struct is a plain measurement description; adding it to
//! a [`crate::Graph`] validates its noise and precomputes the square-root information.

mod pose;
mod position;
mod state;

pub use pose::{BetweenPose, BetweenWithAnchors, PriorPose, RelativePose};
pub use position::{AbsolutePosition, PriorPoint3, Range};
pub use state::{LinearConditional, LinearInformation, PriorState12};

use crate::error::GraphError;
use crate::graph::{Factor, PosePairJac, SlotKind, Values, VarId};
use crate::kernel::Kernel;
use crate::noise::{sqrt_info_from_covariance, sqrt_info_from_information};
use nalgebra::{DMatrix, SMatrix};

/// `W` from a fixed-size covariance (see [`sqrt_info_from_covariance`]).
pub(crate) fn covariance_sqrt_info<const N: usize>(
    covariance: &SMatrix<f64, N, N>,
    name: &'static str,
) -> Result<DMatrix<f64>, GraphError> {
    sqrt_info_from_covariance(
        &DMatrix::from_column_slice(N, N, covariance.as_slice()),
        name,
    )
}

/// `W` from a fixed-size PSD information matrix (see [`sqrt_info_from_information`]).
pub(crate) fn information_sqrt_info<const N: usize>(
    information: &SMatrix<f64, N, N>,
    name: &'static str,
) -> Result<DMatrix<f64>, GraphError> {
    sqrt_info_from_information(
        &DMatrix::from_column_slice(N, N, information.as_slice()),
        name,
    )
}

/// Conversion of a measurement description into a solver factor (validates the noise model).
pub trait IntoFactor {
    /// Build the boxed factor.
    fn into_factor(self) -> Result<Box<dyn Factor>, GraphError>;
}

impl IntoFactor for Box<dyn Factor> {
    fn into_factor(self) -> Result<Box<dyn Factor>, GraphError> {
        Ok(self)
    }
}

/// Internal description shared by the built-in factors.
pub(crate) trait Measurement: Send + Sync + std::fmt::Debug + 'static {
    const NAME: &'static str;
    fn keys(&self) -> Vec<VarId>;
    fn slot_kinds(&self) -> Vec<SlotKind>;
    fn error_dim(&self) -> usize;
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError>;
    fn sqrt_info(&self) -> Result<DMatrix<f64>, GraphError>;
    fn kernel(&self) -> Kernel;
    fn evaluate_pose_pair(&self, _values: &Values) -> Option<Result<PosePairJac, GraphError>> {
        None
    }
}

/// A measurement with its precomputed square-root information.
#[derive(Debug)]
pub(crate) struct Whitened<M> {
    pub(crate) m: M,
    pub(crate) w: DMatrix<f64>,
}

impl<M: Measurement> Factor for Whitened<M> {
    fn name(&self) -> &'static str {
        M::NAME
    }
    fn keys(&self) -> Vec<VarId> {
        self.m.keys()
    }
    fn slot_kinds(&self) -> Vec<SlotKind> {
        self.m.slot_kinds()
    }
    fn error_dim(&self) -> usize {
        self.m.error_dim()
    }
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError> {
        self.m.evaluate(values, error, jacobian)
    }
    fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.w
    }
    fn kernel(&self) -> Kernel {
        self.m.kernel()
    }
    fn evaluate_pose_pair(&self, values: &Values) -> Option<Result<PosePairJac, GraphError>> {
        self.m.evaluate_pose_pair(values)
    }
}

macro_rules! into_factor {
    ($($t:ty),*) => {$(
        impl IntoFactor for $t {
            fn into_factor(self) -> Result<Box<dyn Factor>, GraphError> {
                let w = Measurement::sqrt_info(&self)?;
                Ok(Box::new(Whitened { m: self, w }))
            }
        }
    )*};
}
into_factor!(
    PriorState12,
    LinearConditional,
    RelativePose,
    BetweenPose,
    PriorPose,
    BetweenWithAnchors,
    AbsolutePosition,
    Range,
    PriorPoint3
);

#[cfg(test)]
pub(crate) mod numeric {
    //! Numeric-differentiation oracle for factor Jacobians.
    use super::*;
    use crate::graph::Value;

    /// Tangent dimension of each key slot.
    fn key_dims(keys: &[VarId], values: &Values) -> Vec<usize> {
        keys.iter()
            .map(|k| values.kind(*k).unwrap().dim())
            .collect()
    }

    /// Central-difference Jacobian of the raw error w.r.t. all key tangents.
    pub fn numeric_jacobian(f: &dyn Factor, values: &Values) -> DMatrix<f64> {
        let keys = f.keys();
        let dims = key_dims(&keys, values);
        let total: usize = dims.iter().sum();
        let m = f.error_dim();
        let mut j = DMatrix::zeros(m, total);
        let h = 1e-6;
        let mut col = 0;
        // Perturb distinct variables once; duplicates get the summed derivative in each slot
        // they occupy, matching the analytic sum after merging — so compare per distinct var.
        for (slot, k) in keys.iter().enumerate() {
            for d in 0..dims[slot] {
                let mut plus = values.clone();
                let mut minus = values.clone();
                let mut dv = vec![0.0; dims[slot]];
                dv[d] = h;
                let v: Value = plus.vals[k.0];
                plus.vals[k.0] = v.retract(&dv);
                dv[d] = -h;
                minus.vals[k.0] = v.retract(&dv);
                let mut ep = vec![0.0; m];
                let mut em = vec![0.0; m];
                f.evaluate(&plus, &mut ep, None).unwrap();
                f.evaluate(&minus, &mut em, None).unwrap();
                for r in 0..m {
                    j[(r, col)] = (ep[r] - em[r]) / (2.0 * h);
                }
                col += 1;
            }
        }
        j
    }

    /// Analytic Jacobian with columns of duplicate keys summed into every slot of that key
    /// (what a perturbation of the shared variable produces).
    pub fn analytic_jacobian(f: &dyn Factor, values: &Values) -> DMatrix<f64> {
        let keys = f.keys();
        let dims = key_dims(&keys, values);
        let total: usize = dims.iter().sum();
        let m = f.error_dim();
        let mut j = DMatrix::zeros(m, total);
        let mut e = vec![0.0; m];
        f.evaluate(values, &mut e, Some(&mut j)).unwrap();
        let offs: Vec<usize> = dims
            .iter()
            .scan(0, |s, d| {
                let o = *s;
                *s += d;
                Some(o)
            })
            .collect();
        let mut merged = j.clone();
        for a in 0..keys.len() {
            for b in 0..keys.len() {
                if a != b && keys[a] == keys[b] {
                    let add = j.columns(offs[b], dims[b]).clone_owned();
                    let mut dst = merged.columns_mut(offs[a], dims[a]);
                    dst += add;
                }
            }
        }
        merged
    }

    /// Assert analytic ≈ numeric.
    pub fn check(f: &dyn Factor, values: &Values, tol: f64) {
        let a = analytic_jacobian(f, values);
        let n = numeric_jacobian(f, values);
        let err = (&a - &n).abs().max();
        assert!(
            err < tol * (1.0 + n.abs().max()),
            "{}: analytic\n{a}\nnumeric\n{n}",
            f.name()
        );
    }
}
