//! Variables, values and the factor trait.

use crate::error::GraphError;
use crate::factors::IntoFactor;
use crate::kernel::Kernel;
use crate::se3::Pose3;
use nalgebra::{DMatrix, Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use seachange_core::frames::{euler_rates_to_body_omega, rotation_from_rpy};
use seachange_core::state;

/// Handle of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct VarId(pub usize);

/// Handle of a factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub struct FactorId(pub usize);

/// Kind of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarKind {
    /// 12-D vehicle state (`seachange_core::state` layout), tangent = plain increments.
    State12,
    /// SE(3) pose, tangent `[ω; v]` right perturbation.
    Pose,
    /// 3-D point.
    Point3,
}

impl VarKind {
    /// Tangent dimension.
    pub fn dim(self) -> usize {
        match self {
            VarKind::State12 => state::DIM,
            VarKind::Pose => 6,
            VarKind::Point3 => 3,
        }
    }

    /// Human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            VarKind::State12 => "state12",
            VarKind::Pose => "pose",
            VarKind::Point3 => "point3",
        }
    }
}

/// Value of one variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// 12-D state (angles not wrapped during optimisation; residuals wrap).
    State12([f64; 12]),
    /// SE(3) pose.
    Pose(Pose3),
    /// 3-D point.
    Point3(Vector3<f64>),
}

impl Value {
    /// Kind of this value.
    pub fn kind(&self) -> VarKind {
        match self {
            Value::State12(_) => VarKind::State12,
            Value::Pose(_) => VarKind::Pose,
            Value::Point3(_) => VarKind::Point3,
        }
    }

    /// `self ⊕ d` (d has the tangent dimension).
    pub fn retract(&self, d: &[f64]) -> Value {
        match self {
            Value::State12(x) => {
                let mut y = *x;
                for (a, b) in y.iter_mut().zip(d) {
                    *a += b;
                }
                Value::State12(y)
            }
            Value::Pose(p) => Value::Pose(p.retract(d)),
            Value::Point3(p) => Value::Point3(p + Vector3::new(d[0], d[1], d[2])),
        }
    }
}

/// The values of all variables of a graph, indexed by [`VarId`].
#[derive(Debug, Clone, Default)]
pub struct Values {
    pub(crate) vals: Vec<Value>,
}

impl Values {
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.vals.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.vals.is_empty()
    }

    /// Value of `v`.
    pub fn get(&self, v: VarId) -> Option<&Value> {
        self.vals.get(v.0)
    }

    fn wrong(&self, v: VarId, expected: VarKind, factor: &'static str) -> GraphError {
        match self.vals.get(v.0) {
            Some(x) => GraphError::WrongKind {
                factor,
                var: v.0,
                expected: expected.name(),
                found: x.kind().name(),
            },
            None => GraphError::UnknownVariable {
                factor,
                var: v.0,
                count: self.vals.len(),
            },
        }
    }

    /// 12-D state value.
    ///
    /// # Errors
    ///
    /// [`GraphError::UnknownVariable`] or [`GraphError::WrongKind`] (naming `factor`) when `v`
    /// is not a 12-D state.
    pub fn state12(&self, v: VarId, factor: &'static str) -> Result<&[f64; 12], GraphError> {
        match self.vals.get(v.0) {
            Some(Value::State12(x)) => Ok(x),
            _ => Err(self.wrong(v, VarKind::State12, factor)),
        }
    }

    /// Pose value.
    ///
    /// # Errors
    ///
    /// [`GraphError::UnknownVariable`] or [`GraphError::WrongKind`] (naming `factor`) when `v`
    /// is not a pose.
    pub fn pose(&self, v: VarId, factor: &'static str) -> Result<&Pose3, GraphError> {
        match self.vals.get(v.0) {
            Some(Value::Pose(x)) => Ok(x),
            _ => Err(self.wrong(v, VarKind::Pose, factor)),
        }
    }

    /// Point value.
    ///
    /// # Errors
    ///
    /// [`GraphError::UnknownVariable`] or [`GraphError::WrongKind`] (naming `factor`) when `v`
    /// is not a 3-D point.
    pub fn point3(&self, v: VarId, factor: &'static str) -> Result<&Vector3<f64>, GraphError> {
        match self.vals.get(v.0) {
            Some(Value::Point3(x)) => Ok(x),
            _ => Err(self.wrong(v, VarKind::Point3, factor)),
        }
    }

    /// The SE(3) pose of a pose-like variable (a pose, or the pose of a 12-D state:
    /// `(rotation_from_rpy(roll, pitch, heading), [n, e, d])`) together with the Jacobian
    /// `∂δpose/∂δvar` mapping a variable increment to the pose's right perturbation `[ω; v]`.
    ///
    /// # Errors
    ///
    /// [`GraphError::UnknownVariable`] or [`GraphError::WrongKind`] (naming `factor`) when `v`
    /// is neither a pose nor a 12-D state.
    pub fn pose_like(
        &self,
        v: VarId,
        factor: &'static str,
    ) -> Result<(Pose3, PoseJac), GraphError> {
        match self.vals.get(v.0) {
            Some(Value::Pose(p)) => Ok((*p, PoseJac::Identity)),
            Some(Value::State12(x)) => {
                let (r, e) = state_rotation(x);
                let pose =
                    Pose3::from_parts(r, Vector3::new(x[state::N], x[state::E], x[state::D]));
                let mut j = SMatrix::<f64, 6, 12>::zeros();
                j.fixed_view_mut::<3, 3>(0, state::ROLL).copy_from(&e);
                j.fixed_view_mut::<3, 3>(3, state::N)
                    .copy_from(&r.transpose());
                Ok((pose, PoseJac::State(Box::new(j))))
            }
            _ => Err(self.wrong(v, VarKind::Pose, factor)),
        }
    }

    /// Kind of a variable, if it exists.
    pub fn kind(&self, v: VarId) -> Option<VarKind> {
        self.vals.get(v.0).map(Value::kind)
    }
}

/// Jacobian of a pose-like variable's pose perturbation w.r.t. the variable's tangent.
#[derive(Debug, Clone)]
pub enum PoseJac {
    /// The variable is a pose (6 × 6 identity).
    Identity,
    /// The variable is a 12-D state (6 × 12).
    State(Box<SMatrix<f64, 6, 12>>),
}

impl PoseJac {
    /// Tangent dimension of the variable.
    pub fn dim(&self) -> usize {
        match self {
            PoseJac::Identity => 6,
            PoseJac::State(_) => 12,
        }
    }

    /// Write `m · self` (R × dim) into `j` at `(r0, c0)`.
    pub fn chain_into<const R: usize>(
        &self,
        m: &SMatrix<f64, R, 6>,
        j: &mut DMatrix<f64>,
        r0: usize,
        c0: usize,
    ) {
        match self {
            PoseJac::Identity => j.view_mut((r0, c0), (R, 6)).copy_from(m),
            PoseJac::State(s) => j.view_mut((r0, c0), (R, 12)).copy_from(&(m * s.as_ref())),
        }
    }
}

/// Position and attitude Jacobian helper for a 12-D state: rotation, and `E(roll, pitch)`.
pub(crate) fn state_rotation(x: &[f64; 12]) -> (Matrix3<f64>, Matrix3<f64>) {
    (
        rotation_from_rpy(x[state::ROLL], x[state::PITCH], x[state::HEADING]),
        euler_rates_to_body_omega(x[state::ROLL], x[state::PITCH]),
    )
}

/// What each variable slot of a factor accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlotKind {
    /// Exactly this kind.
    Exact(VarKind),
    /// A pose or a 12-D state (used through its pose).
    PoseLike,
}

impl SlotKind {
    fn accepts(self, k: VarKind) -> bool {
        match self {
            SlotKind::Exact(e) => e == k,
            SlotKind::PoseLike => matches!(k, VarKind::Pose | VarKind::State12),
        }
    }

    fn name(self) -> &'static str {
        match self {
            SlotKind::Exact(e) => e.name(),
            SlotKind::PoseLike => "pose or state12",
        }
    }
}

/// A measurement on a few variables.
///
/// `evaluate` writes the *raw* error `e` (length [`Factor::error_dim`]) and, when asked, the
/// Jacobian `∂e/∂δ` (error_dim × Σ tangent dims of `keys()`, columns in key order). The
/// solver whitens with [`Factor::sqrt_information`] `W` (`WᵀW = Ω`, rows may be fewer than
/// error_dim for rank-deficient information) and applies the kernel.
pub trait Factor: Send + Sync + std::fmt::Debug {
    /// Factor type name (for messages).
    fn name(&self) -> &'static str;
    /// Variables, in the order of the Jacobian columns (duplicates allowed).
    fn keys(&self) -> Vec<VarId>;
    /// Accepted kind per key.
    fn slot_kinds(&self) -> Vec<SlotKind>;
    /// Raw error dimension.
    fn error_dim(&self) -> usize;
    /// Raw error and optional Jacobian at `values`.
    fn evaluate(
        &self,
        values: &Values,
        error: &mut [f64],
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), GraphError>;
    /// Square-root information `W` (rows × error_dim).
    fn sqrt_information(&self) -> &DMatrix<f64>;
    /// Robust kernel.
    fn kernel(&self) -> Kernel {
        Kernel::None
    }
    /// Optional fixed-size fast path for a 6-D error on two [`Value::Pose`] variables (the
    /// keys, in order): raw error and the two 6 × 6 Jacobians, identical to
    /// [`Factor::evaluate`]. `None` (the default, or when a value is not a pose) means the
    /// solver uses [`Factor::evaluate`].
    fn evaluate_pose_pair(&self, values: &Values) -> Option<Result<PosePairJac, GraphError>> {
        let _ = values;
        None
    }
}

/// Raw error and Jacobians (with respect to the first and second pose) of a two-pose factor.
pub type PosePairJac = (Vector6<f64>, Matrix6<f64>, Matrix6<f64>);

/// A factor graph: variables (with values and fixed flags) and factors.
#[derive(Debug, Default)]
pub struct Graph {
    pub(crate) values: Values,
    pub(crate) fixed: Vec<bool>,
    pub(crate) factors: Vec<Box<dyn Factor>>,
    /// Bumped whenever the structure changes (variables, factors, fixed flags).
    pub(crate) structure_version: u64,
    pub(crate) gnc_weights: Vec<f64>,
    /// Symbolic analysis of the last solve, reused while the structure is unchanged.
    pub(crate) cache: Option<Box<crate::linear::System>>,
}

impl Graph {
    /// Empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    fn push(&mut self, v: Value) -> VarId {
        self.values.vals.push(v);
        self.fixed.push(false);
        self.structure_version += 1;
        VarId(self.values.vals.len() - 1)
    }

    /// Add a 12-D vehicle state.
    pub fn add_state12(&mut self, x0: [f64; 12]) -> VarId {
        self.push(Value::State12(x0))
    }

    /// Add an SE(3) pose.
    pub fn add_pose(&mut self, p: Pose3) -> VarId {
        self.push(Value::Pose(p))
    }

    /// Add a 3-D point.
    pub fn add_point3(&mut self, p: [f64; 3]) -> VarId {
        self.push(Value::Point3(Vector3::new(p[0], p[1], p[2])))
    }

    /// Hold a variable fixed (or release it). Unknown ids are ignored and reported as false.
    pub fn set_fixed(&mut self, v: VarId, fixed: bool) -> bool {
        match self.fixed.get_mut(v.0) {
            Some(f) => {
                if *f != fixed {
                    *f = fixed;
                    self.structure_version += 1;
                }
                true
            }
            None => false,
        }
    }

    /// Whether a variable is fixed.
    pub fn is_fixed(&self, v: VarId) -> bool {
        self.fixed.get(v.0).copied().unwrap_or(false)
    }

    /// Add a factor after checking that its variables exist and have the right kinds.
    ///
    /// # Errors
    ///
    /// The factor's own construction error (e.g. [`GraphError::BadNoise`]), or
    /// [`GraphError::UnknownVariable`] / [`GraphError::WrongKind`] when a key is not in the
    /// graph or has a kind its slot does not accept.
    pub fn add_factor(&mut self, f: impl IntoFactor) -> Result<FactorId, GraphError> {
        let f: Box<dyn Factor> = f.into_factor()?;
        let keys = f.keys();
        let kinds = f.slot_kinds();
        for (k, s) in keys.iter().zip(kinds.iter()) {
            match self.values.kind(*k) {
                None => {
                    return Err(GraphError::UnknownVariable {
                        factor: f.name(),
                        var: k.0,
                        count: self.values.len(),
                    });
                }
                Some(kind) if !s.accepts(kind) => {
                    return Err(GraphError::WrongKind {
                        factor: f.name(),
                        var: k.0,
                        expected: s.name(),
                        found: kind.name(),
                    });
                }
                Some(_) => {}
            }
        }
        let w = f.sqrt_information();
        if w.ncols() != f.error_dim() || w.iter().any(|x| !x.is_finite()) {
            return Err(GraphError::BadNoise {
                factor: f.name(),
                what: format!(
                    "square-root information is {}x{} (error dimension {}) or non-finite",
                    w.nrows(),
                    w.ncols(),
                    f.error_dim()
                ),
            });
        }
        self.factors.push(f);
        self.gnc_weights.push(1.0);
        self.structure_version += 1;
        Ok(FactorId(self.factors.len() - 1))
    }

    /// Number of variables.
    pub fn num_variables(&self) -> usize {
        self.values.len()
    }

    /// Number of factors.
    pub fn num_factors(&self) -> usize {
        self.factors.len()
    }

    /// All values.
    pub fn values(&self) -> &Values {
        &self.values
    }

    /// Factor by id.
    pub fn factor(&self, id: FactorId) -> Option<&dyn Factor> {
        self.factors.get(id.0).map(|b| b.as_ref())
    }

    /// 12-D state value with angles wrapped to (−π, π].
    pub fn state12(&self, v: VarId) -> Option<[f64; 12]> {
        match self.values.get(v) {
            Some(Value::State12(x)) => {
                let mut y = *x;
                state::normalize(&mut y);
                Some(y)
            }
            _ => None,
        }
    }

    /// Pose value.
    pub fn pose(&self, v: VarId) -> Option<Pose3> {
        match self.values.get(v) {
            Some(Value::Pose(p)) => Some(*p),
            _ => None,
        }
    }

    /// Point value.
    pub fn point3(&self, v: VarId) -> Option<[f64; 3]> {
        match self.values.get(v) {
            Some(Value::Point3(p)) => Some([p.x, p.y, p.z]),
            _ => None,
        }
    }

    /// Overwrite a value (kind must match). Returns false if the id or kind is wrong.
    pub fn set_value(&mut self, v: VarId, value: Value) -> bool {
        match self.values.vals.get_mut(v.0) {
            Some(old) if old.kind() == value.kind() => {
                *old = value;
                true
            }
            _ => false,
        }
    }

    /// Final GNC weight of a factor (1 for non-GNC factors).
    pub fn gnc_weight(&self, id: FactorId) -> Option<f64> {
        self.gnc_weights.get(id.0).copied()
    }
}
