//! Factor-graph solver: sparse Levenberg–Marquardt on faer, the project's factors, robust
//! kernels, graduated non-convexity, marginals, chordal initialisation and g2o I/O.
//!
//! # Problem
//!
//! Minimise `F(x) = ½ Σᵢ ρᵢ(|Wᵢ eᵢ(x)|²)` over variables living on manifolds — 12-D vehicle
//! states (`seachange_core::state` layout, plain increments, angle residuals wrapped), SE(3)
//! poses (right perturbation `T·Exp([ω; v])`) and 3-D points. `Wᵢ` is the square-root
//! information (`WᵢᵀWᵢ = Ωᵢ`, fewer rows than the error dimension when Ωᵢ is rank-deficient),
//! `ρᵢ` a robust kernel ([`Kernel`]). The reported cost is GTSAM's convention `½ Σ rᵀΩr`.
//!
//! The linear-Gaussian factors of a navigation filter ([`LinearConditional`]
//! `x_to = Φ x_from + u + w` and the unary [`LinearInformation`] `½ δᵀΛδ − bᵀδ`) are evaluated
//! in wrapped deltas `δ = x ⊟ x̄` about explicit linearisation points (module `factors`), so
//! they are exact for a linear model and unaffected by the branch a heading near ±π is on.
//!
//! # Linearisation and linear algebra
//!
//! Every factor is linearised in parallel (rayon): whitened, kernel-weighted Jacobian
//! `Jᵢ = √wᵢ Wᵢ ∂eᵢ/∂δ` and residual `rᵢ = √wᵢ Wᵢ eᵢ` (two-pose factors with full-rank
//! information take a fixed-size 6 × 6 path, [`Factor::evaluate_pose_pair`]), then its dense
//! `JᵢᵀJᵢ`, `Jᵢᵀrᵢ` are scattered in factor order (deterministic) into the lower triangle of
//! the sparse normal matrix `H = JᵀJ`, `g = Jᵀr`, through slot-index maps built once per
//! graph structure (one block-level search per variable pair, then arithmetic), so numeric
//! assembly is a pure scatter. The
//! structure is analysed once (and cached in the [`Graph`] across [`solve()`] calls until
//! variables, factors or fixed flags change): AMD fill-reducing ordering on the variable
//! (block) graph, the reduced system laid out in that order, and faer's supernodal symbolic
//! Cholesky (given the transposed, upper pattern with no ordering, so each numeric
//! factorisation reads the assembled lower triangle in place); each iteration only
//! refactorises numerically. Factors on two free poses (g2o edges, registrations) keep three
//! 6 × 6 block addresses instead of per-entry maps and form `JᵢᵀJᵢ` with fixed-size products.
//! METIS nested dissection (vendored METIS 5.2 through `metis-sys`) was measured against
//! this AMD ordering on the benchmark graphs and did not reduce the fill where it matters
//! (docs/benchmarks.md), so AMD stays.
//!
//! # Methods
//!
//! [`solve()`] runs Levenberg–Marquardt (Marquardt scaling `H + λ diag(H)`, Nielsen's λ rule)
//! (with chord steps that reuse the previous factor near the optimum; see module `solve`)
//! or Gauss–Newton, then — if any factor has [`Kernel::Gnc`] — the GNC-TLS outer loop
//! ([`gnc`]). [`marginals()`] gives tangent-space covariances by block solves with the
//! factor. [`chordal`] gives rotation-averaging initial values for pose graphs; [`g2o`] reads
//! and writes 3-D pose graphs; [`cli::solve_g2o_cli`] is the `seachange graph solve` command.

pub mod chordal;
pub mod cli;
pub mod error;
pub mod factors;
pub mod g2o;
pub mod gnc;
pub mod graph;
pub mod kernel;
#[cfg(any(test, feature = "test-support"))]
pub mod lie_laws;
mod linear;
pub mod marginals;
pub mod noise;
mod pattern;
pub mod se3;
pub mod solve;

pub use cli::{CliReport, Init, solve_g2o_cli, solve_g2o_with};
pub use error::{GraphError, LinearError};
pub use factors::{
    AbsolutePosition, BetweenPose, BetweenWithAnchors, IntoFactor, LinearConditional,
    LinearInformation, PriorPoint3, PriorPose, PriorState12, Range, RelativePose,
};
pub use graph::{
    Factor, FactorId, Graph, PoseJac, PosePairJac, SlotKind, Value, Values, VarId, VarKind,
};
pub use kernel::Kernel;
pub use marginals::marginals;
pub use se3::Pose3;
pub use solve::{Method, SolveReport, SolverOptions, Termination, Timing, solve};
