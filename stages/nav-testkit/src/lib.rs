//! # seachange-nav-testkit
//!
//! Test support for `seachange-nav`, used only as a dev-dependency so that nothing here ships
//! with the navigation stage:
//!
//! * [`synth`]: a small synthetic survey (lawnmower with turns, crab, attitude motion and the
//!   sensor errors of the bundle contract) with its ground truth, independent of the project's
//!   simulator (`seachange-sim`);
//! * [`oracle`]: a dense information-form solve of a chain of linear-Gaussian conditionals with
//!   information factors — the reference against which navigation's conditional factors are
//!   proven equal to the Kalman filter and the RTS smoother.
//!
//! The crate depends on core and survey only (not on nav), so nav's own unit tests can use it.

pub mod oracle;
pub mod synth;

use nalgebra::{SMatrix, SVector};
use seachange_core::state::DIM;

/// A 12-D state vector (layout of `seachange_core::state`; the same type as nav's `Vec12`).
pub type Vec12 = SVector<f64, DIM>;
/// A 12 × 12 matrix (the same type as nav's `Mat12`).
pub type Mat12 = SMatrix<f64, DIM, DIM>;
