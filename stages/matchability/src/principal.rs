//! Principal axes of a symmetric 2 × 2 matrix on the horizontal `[north, east]` axes.

use nalgebra::{Matrix2, SymmetricEigen};

/// Eigenvalues and the direction of the smaller one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Principal {
    /// Smaller eigenvalue.
    pub weak: f64,
    /// Larger eigenvalue.
    pub strong: f64,
    /// Direction of the smaller eigenvalue's eigenvector, degrees clockwise from north in
    /// [0, 180) (an axis: θ and θ + 180° are the same).
    pub weak_direction_deg: f64,
}

/// Axis angle of `(north, east)`, degrees clockwise from north in [0, 180).
pub fn axis_deg(north: f64, east: f64) -> f64 {
    let d = east.atan2(north).to_degrees().rem_euclid(180.0);
    if d >= 180.0 { 0.0 } else { d }
}

/// The principal axes of `m` (symmetrised first); a non-finite matrix gives NaN everywhere.
pub fn principal(m: &Matrix2<f64>) -> Principal {
    if !m.iter().all(|v| v.is_finite()) {
        return Principal {
            weak: f64::NAN,
            strong: f64::NAN,
            weak_direction_deg: f64::NAN,
        };
    }
    let e = SymmetricEigen::new((m + m.transpose()) * 0.5);
    let (w, s) = if e.eigenvalues[0] <= e.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let v = e.eigenvectors.column(w);
    Principal {
        weak: e.eigenvalues[w],
        strong: e.eigenvalues[s],
        weak_direction_deg: axis_deg(v[0], v[1]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_and_angles() {
        // Strong along north: the weak axis points east (90°).
        let p = principal(&Matrix2::new(4.0, 0.0, 0.0, 1.0));
        assert_eq!((p.weak, p.strong), (1.0, 4.0));
        assert!((p.weak_direction_deg - 90.0).abs() < 1e-9);
        // Weak along north-east.
        let p = principal(&Matrix2::new(2.5, -1.5, -1.5, 2.5));
        assert!((p.weak - 1.0).abs() < 1e-12 && (p.strong - 4.0).abs() < 1e-12);
        assert!((p.weak_direction_deg - 45.0).abs() < 1e-9, "{p:?}");
        assert!((axis_deg(-1.0, 0.0)).abs() < 1e-12);
        assert!((axis_deg(1.0, -1.0) - 135.0).abs() < 1e-12);
        assert!(
            principal(&Matrix2::new(f64::NAN, 0.0, 0.0, 1.0))
                .weak
                .is_nan()
        );
    }
}
