//! The 4-DoF transform between two level frames: `p_a = Rz(yaw) · p_b + t`.
//!
//! Registration estimates x, y, z and yaw; roll and pitch are left to the attitude sensor,
//! which observes them absolutely to ~0.01° (a 20 m submap tilted by 0.01° moves its edge
//! by 3.5 mm, below the sonar's range noise), so estimating them from terrain would add
//! noise and couple them to the lever arm instead of adding information.

use nalgebra::{Matrix3, Vector3, Vector4};
use seachange_core::frames::{rot_z, wrap_pi};

/// `a_from_b` between level frames: translation (m) and yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose4 {
    /// x (north-aligned), m.
    pub x_m: f64,
    /// y (east-aligned), m.
    pub y_m: f64,
    /// z (down), m.
    pub z_m: f64,
    /// Rotation about z, rad.
    pub yaw_rad: f64,
}

impl Pose4 {
    /// A pure translation.
    pub fn translation(x_m: f64, y_m: f64, z_m: f64) -> Pose4 {
        Pose4 {
            x_m,
            y_m,
            z_m,
            yaw_rad: 0.0,
        }
    }

    /// As a parameter vector `[x, y, z, yaw]`.
    pub fn to_vector(&self) -> Vector4<f64> {
        Vector4::new(self.x_m, self.y_m, self.z_m, self.yaw_rad)
    }

    /// From `[x, y, z, yaw]` (yaw wrapped).
    pub fn from_vector(v: &Vector4<f64>) -> Pose4 {
        Pose4 {
            x_m: v[0],
            y_m: v[1],
            z_m: v[2],
            yaw_rad: wrap_pi(v[3]),
        }
    }

    /// Rotation matrix.
    pub fn rotation(&self) -> Matrix3<f64> {
        rot_z(self.yaw_rad)
    }

    /// Apply to a point of frame b.
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            c * p[0] - s * p[1] + self.x_m,
            s * p[0] + c * p[1] + self.y_m,
            p[2] + self.z_m,
        ]
    }

    /// Inverse (`b_from_a`).
    pub fn inverse(&self) -> Pose4 {
        let (s, c) = self.yaw_rad.sin_cos();
        Pose4 {
            x_m: -(c * self.x_m + s * self.y_m),
            y_m: -(-s * self.x_m + c * self.y_m),
            z_m: -self.z_m,
            yaw_rad: wrap_pi(-self.yaw_rad),
        }
    }

    /// `self ∘ other`.
    pub fn compose(&self, other: &Pose4) -> Pose4 {
        let t = self.apply(&[other.x_m, other.y_m, other.z_m]);
        Pose4 {
            x_m: t[0],
            y_m: t[1],
            z_m: t[2],
            yaw_rad: wrap_pi(self.yaw_rad + other.yaw_rad),
        }
    }

    /// `self − other` as a parameter vector (yaw wrapped).
    pub fn difference(&self, other: &Pose4) -> Vector4<f64> {
        Vector4::new(
            self.x_m - other.x_m,
            self.y_m - other.y_m,
            self.z_m - other.z_m,
            wrap_pi(self.yaw_rad - other.yaw_rad),
        )
    }

    /// Translation vector.
    pub fn t(&self) -> Vector3<f64> {
        Vector3::new(self.x_m, self.y_m, self.z_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_compose() {
        let a = Pose4 {
            x_m: 1.0,
            y_m: -2.0,
            z_m: 0.5,
            yaw_rad: 0.3,
        };
        let b = Pose4 {
            x_m: -0.4,
            y_m: 0.7,
            z_m: 0.1,
            yaw_rad: -1.1,
        };
        let id = a.compose(&a.inverse());
        assert!(id.to_vector().norm() < 1e-12);
        let p = [0.3, 0.9, -0.2];
        let q1 = a.compose(&b).apply(&p);
        let q2 = a.apply(&b.apply(&p));
        for k in 0..3 {
            assert!((q1[k] - q2[k]).abs() < 1e-12);
        }
        let r = a.rotation() * Vector3::new(p[0], p[1], p[2]) + a.t();
        assert!((r[0] - a.apply(&p)[0]).abs() < 1e-12);
    }

    use nalgebra::{DMatrix, DVector, Matrix4};
    use seachange_graph::lie_laws::LieGroup;

    /// `sin θ/θ`, `(1 − cos θ)/θ`, `(θ − sin θ)/θ²` and `(1 − cos θ)/θ²`, with their series
    /// near 0.
    fn coefficients(th: f64) -> [f64; 4] {
        if th.abs() < 1e-4 {
            let t2 = th * th;
            [
                1.0 - t2 / 6.0,
                th / 2.0 - th * t2 / 24.0,
                th / 6.0 - th * t2 / 120.0,
                0.5 - t2 / 24.0,
            ]
        } else {
            let (s, c) = th.sin_cos();
            [
                s / th,
                (1.0 - c) / th,
                (th - s) / (th * th),
                (1.0 - c) / (th * th),
            ]
        }
    }

    /// SE(2) × ℝ with tangent `[ρₓ, ρ_y, z, θ]`: `Exp` is SE(2)'s (`t = V(θ)·ρ`) with z added;
    /// the group operations are Pose4's own.
    impl LieGroup for Pose4 {
        const DIM: usize = 4;
        fn identity() -> Self {
            Pose4::default()
        }
        fn exp(xi: &DVector<f64>) -> Self {
            let [a, b, _, _] = coefficients(xi[3]);
            Pose4 {
                x_m: a * xi[0] - b * xi[1],
                y_m: b * xi[0] + a * xi[1],
                z_m: xi[2],
                yaw_rad: wrap_pi(xi[3]),
            }
        }
        fn log(&self) -> DVector<f64> {
            let [a, b, _, _] = coefficients(self.yaw_rad);
            // V⁻¹ = [[a, b], [−b, a]] / (a² + b²)
            let det = a * a + b * b;
            DVector::from_column_slice(&[
                (a * self.x_m + b * self.y_m) / det,
                (-b * self.x_m + a * self.y_m) / det,
                self.z_m,
                self.yaw_rad,
            ])
        }
        fn compose(&self, other: &Self) -> Self {
            Pose4::compose(self, other)
        }
        fn inverse(&self) -> Self {
            Pose4::inverse(self)
        }
    }

    /// `Ad(X)`: `[[R, 0, (t_y, −t_x)ᵀ], [0, 1, 0], [0, 0, 1]]` (Solà et al., SE(2)).
    fn adjoint(x: &Pose4) -> DMatrix<f64> {
        let (s, c) = x.yaw_rad.sin_cos();
        #[rustfmt::skip]
        let m = Matrix4::new(
            c, -s, 0.0, x.y_m,
            s, c, 0.0, -x.x_m,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        DMatrix::from_column_slice(4, 4, m.as_slice())
    }

    /// SE(2)'s right (`left = false`) or left Jacobian at `ξ`, z's block the identity.
    fn jacobian(xi: &DVector<f64>, left: bool) -> Matrix4<f64> {
        let [a, b, c, d] = coefficients(xi[3]);
        let (r1, r2) = (xi[0], xi[1]);
        let sg = if left { 1.0 } else { -1.0 };
        #[rustfmt::skip]
        let rows = [
            a, -sg * b, 0.0, r1 * c + sg * r2 * d,
            sg * b, a, 0.0, -sg * r1 * d + r2 * c,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        ];
        Matrix4::from_row_slice(&rows)
    }

    fn dm(m: Matrix4<f64>) -> DMatrix<f64> {
        DMatrix::from_column_slice(4, 4, m.as_slice())
    }

    fn inv(m: Matrix4<f64>) -> DMatrix<f64> {
        dm(m.try_inverse().unwrap_or_else(Matrix4::zeros))
    }

    /// Generic, small-yaw (series branches), near-π and pure-translation tangent vectors.
    fn pose4_samples() -> Vec<DVector<f64>> {
        [
            [1.0, -2.0, 0.5, 0.3],
            [0.4, 0.7, -0.1, 1e-7],
            [-1.5, 0.2, 2.0, 2.9],
            [0.3, -0.8, 0.0, -2.5],
            [2.0, 1.0, -0.3, 5e-5],
            [0.5, -0.5, 1.0, 0.0],
        ]
        .iter()
        .map(|x| DVector::from_column_slice(x))
        .collect()
    }

    // Pose4 (SE(2) × ℝ): every law; all four Jacobians.
    seachange_graph::lie_group_laws! {
        pose4_laws: Pose4,
        samples: pose4_samples(),
        adjoint: adjoint,
        jacobians: {
            right: |xi: &DVector<f64>| dm(jacobian(xi, false)),
            right_inv: |xi: &DVector<f64>| inv(jacobian(xi, false)),
            left: |xi: &DVector<f64>| dm(jacobian(xi, true)),
            left_inv: |xi: &DVector<f64>| inv(jacobian(xi, true)),
        },
    }
}
