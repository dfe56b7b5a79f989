//! Normal projection: how the surface normals constrain north and east.
//!
//! A height field `z(x, y)` (down) has the normal `n ∝ (−∂z/∂x, −∂z/∂y, 1)`. A horizontal
//! shift `t` changes the height seen at a point by `−∇z·t`, so only the normals' horizontal
//! components constrain it, and only their *variation*: a uniform slope tilts every normal
//! alike and constrains a mix of horizontal and vertical offset (the registration
//! marginalises z). The metric is the covariance of the horizontal normal components over
//! the window, `N = mean((n_h − n̄_h)(n_h − n̄_h)ᵀ)` on `[north, east]` (dimensionless), with
//! its principal axes.

use crate::gradients::CellSample;
use crate::principal::{Principal, principal};
use nalgebra::{Matrix2, Vector2};

/// The normal-projection metric of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalProjection {
    /// `N` on `[north, east]`: `[[Σn_x², Σn_x n_y], [Σn_x n_y, Σn_y²]]/n` (centred).
    pub matrix: Matrix2<f64>,
    /// Its principal axes (weak = the least constrained horizontal axis).
    pub axes: Principal,
}

/// Horizontal components of the unit normal at a sample.
fn horizontal_normal(s: &CellSample) -> Vector2<f64> {
    let norm = (1.0 + s.dz_dx * s.dz_dx + s.dz_dy * s.dz_dy).sqrt();
    Vector2::new(-s.dz_dx, -s.dz_dy) / norm
}

/// The normal-projection metric of the samples (NaN without samples).
pub fn normal_projection(samples: &[CellSample]) -> NormalProjection {
    let n = samples.len() as f64;
    let mean = samples
        .iter()
        .fold(Vector2::zeros(), |m, s| m + horizontal_normal(s) / n);
    let matrix = samples.iter().fold(Matrix2::zeros(), |m, s| {
        let d = horizontal_normal(s) - mean;
        m + d * d.transpose() / n
    });
    let matrix = if samples.is_empty() {
        Matrix2::from_element(f64::NAN)
    } else {
        matrix
    };
    NormalProjection {
        matrix,
        axes: principal(&matrix),
    }
}
