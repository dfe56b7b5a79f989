//! SE(3) poses with the tangent convention `ξ = [ω; v]` (rotation first, GTSAM's order).
//!
//! * `Exp(ξ) = (exp(ω), J_l(ω) v)`, `Log` its inverse (`v = J_l(ω)⁻¹ t`).
//! * Variables are perturbed on the right: `T ⊕ δ = T · Exp(δ)`.
//! * `Ad_T = [[R, 0], [[t]× R, R]]` so that `T · Exp(ξ) · T⁻¹ = Exp(Ad_T ξ)`.
//! * The right Jacobian of SE(3) is `J_r(ξ) = [[J_r(ω), 0], [Q_r(ξ), J_r(ω)]]` with
//!   `Q_r(ω, v) = Q_l(−ω, −v)` (Barfoot's Q), and `Log(Exp(ξ)·Exp(δ)) ≈ ξ + J_r(ξ)⁻¹ δ`.

use nalgebra::{Matrix3, Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use seachange_core::frames::{exp_so3, log_so3, skew};

/// A rigid transform `a_from_b`: `p_a = rotation · p_b + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose3 {
    /// Rotation `a_from_b`.
    pub rotation: Rotation3<f64>,
    /// Origin of `b` expressed in `a`.
    pub translation: Vector3<f64>,
}

impl Default for Pose3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose3 {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// From a rotation matrix (assumed orthonormal) and a translation.
    pub fn from_parts(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation: Rotation3::from_matrix_unchecked(rotation),
            translation,
        }
    }

    /// From a unit quaternion and a translation.
    pub fn from_quaternion(q: &UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation: q.to_rotation_matrix(),
            translation,
        }
    }

    /// Rotation as a unit quaternion.
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.rotation)
    }

    /// Rotation matrix.
    pub fn matrix_r(&self) -> &Matrix3<f64> {
        self.rotation.matrix()
    }

    /// `self ∘ other` (`a_from_b ∘ b_from_c = a_from_c`).
    pub fn compose(&self, other: &Pose3) -> Pose3 {
        Pose3 {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// Inverse transform (`b_from_a`).
    pub fn inverse(&self) -> Pose3 {
        let rt = self.rotation.inverse();
        Pose3 {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// `self⁻¹ ∘ other` — the pose of `other` seen from `self`.
    pub fn between(&self, other: &Pose3) -> Pose3 {
        self.inverse().compose(other)
    }

    /// Apply to a point.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Exponential map of `ξ = [ω; v]`.
    ///
    /// # Examples
    ///
    /// ```
    /// use nalgebra::Vector6;
    /// use seachange_graph::Pose3;
    /// // [ω; v]: a quarter turn about down (z) while moving 2 m.
    /// let xi = Vector6::new(0.0, 0.0, std::f64::consts::FRAC_PI_2, 2.0, 0.0, 0.0);
    /// let p = Pose3::exp(&xi);
    /// assert!((p.log() - xi).norm() < 1e-12);
    /// let identity = p.compose(&p.inverse());
    /// assert!(identity.log().norm() < 1e-12);
    /// ```
    pub fn exp(xi: &Vector6<f64>) -> Pose3 {
        let w = Vector3::new(xi[0], xi[1], xi[2]);
        let v = Vector3::new(xi[3], xi[4], xi[5]);
        Pose3::from_parts(exp_so3(&w), so3_left_jacobian(&w) * v)
    }

    /// Logarithm map, `ξ = [ω; v]`.
    pub fn log(&self) -> Vector6<f64> {
        let w = log_so3(self.rotation.matrix());
        let v = so3_left_jacobian_inv(&w) * self.translation;
        Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    /// Right-perturbation retraction `T · Exp(δ)` (the exact exponential: it keeps
    /// relative-pose errors nearly linear in δ, which matters for Gauss–Newton's convergence).
    pub fn retract(&self, d: &[f64]) -> Pose3 {
        let xi = Vector6::new(d[0], d[1], d[2], d[3], d[4], d[5]);
        self.compose(&Pose3::exp(&xi))
    }

    /// Adjoint matrix in the `[ω; v]` order.
    pub fn adjoint(&self) -> Matrix6<f64> {
        let r = self.rotation.matrix();
        let tr = skew(&self.translation) * r;
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        a.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
        a.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr);
        a
    }

    /// Re-orthonormalise the rotation (SVD projection onto SO(3)).
    pub fn renormalized(&self) -> Pose3 {
        Pose3::from_parts(project_to_so3(self.rotation.matrix()), self.translation)
    }
}

/// Nearest rotation matrix (Frobenius norm) to `m`, by SVD with the determinant fixed to +1.
pub fn project_to_so3(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let d = (u * vt).determinant();
            let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d.signum()));
            u * s * vt
        }
        _ => Matrix3::identity(),
    }
}

/// SO(3) left Jacobian `J_l(ω) = I + (1−cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²`.
pub fn so3_left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = w.norm_squared();
    let t = t2.sqrt();
    let k = skew(w);
    let (a, b) = if t < 1e-4 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// SO(3) right Jacobian `J_r(ω) = J_l(−ω)`.
pub fn so3_right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian(&(-w))
}

/// `J_l(ω)⁻¹ = I − ½[ω]× + (1/θ² − (1+cos θ)/(2θ sin θ)) [ω]×²`.
pub fn so3_left_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = w.norm_squared();
    let t = t2.sqrt();
    let k = skew(w);
    let c = if t < 1e-4 {
        1.0 / 12.0 + t2 / 720.0
    } else {
        1.0 / t2 - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() - k * 0.5 + k * k * c
}

/// `J_r(ω)⁻¹ = J_l(−ω)⁻¹`.
pub fn so3_right_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian_inv(&(-w))
}

/// Barfoot's `Q_l(ω, v)` block of the SE(3) left Jacobian.
fn q_left(w: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let wx = skew(w);
    let vx = skew(v);
    let t2 = w.norm_squared();
    let t = t2.sqrt();
    let (c1, c2, c3) = if t < 1e-3 {
        (
            1.0 / 6.0 - t2 / 120.0,
            1.0 / 24.0 - t2 / 720.0,
            1.0 / 120.0 - t2 / 2520.0,
        )
    } else {
        let (s, c) = t.sin_cos();
        (
            (t - s) / (t2 * t),
            (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2),
            (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t),
        )
    };
    let wv = wx * vx;
    let vw = vx * wx;
    let wvw = wv * wx;
    vx * 0.5
        + (wv + vw + wvw) * c1
        + (wx * wv + vw * wx - wvw * 3.0) * c2
        + (wvw * wx + wx * wvw) * c3
}

/// SE(3) right Jacobian `J_r(ξ)` in the `[ω; v]` order.
pub fn se3_right_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
    let w = Vector3::new(-xi[0], -xi[1], -xi[2]);
    let v = Vector3::new(-xi[3], -xi[4], -xi[5]);
    let j = so3_left_jacobian(&w);
    let q = q_left(&w, &v);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&q);
    m
}

/// SE(3) inverse right Jacobian `J_r(ξ)⁻¹ = [[J⁻¹, 0], [−J⁻¹ Q J⁻¹, J⁻¹]]`.
pub fn se3_right_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
    let w = Vector3::new(-xi[0], -xi[1], -xi[2]);
    let v = Vector3::new(-xi[3], -xi[4], -xi[5]);
    let ji = so3_left_jacobian_inv(&w);
    let q = q_left(&w, &v);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&ji);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-(ji * q * ji)));
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Pose3 {
        Pose3::exp(&Vector6::new(0.3, -0.7, 1.1, 2.0, -1.0, 0.5))
    }

    use crate::lie_laws::{LieGroup, lie_group_laws};
    use nalgebra::{DMatrix, DVector};

    fn v6(xi: &DVector<f64>) -> Vector6<f64> {
        Vector6::from_column_slice(xi.as_slice())
    }

    fn v3(w: &DVector<f64>) -> Vector3<f64> {
        Vector3::from_column_slice(w.as_slice())
    }

    fn dm<const N: usize>(m: &nalgebra::SMatrix<f64, N, N>) -> DMatrix<f64> {
        DMatrix::from_column_slice(N, N, m.as_slice())
    }

    impl LieGroup for Pose3 {
        const DIM: usize = 6;
        fn identity() -> Self {
            Pose3::identity()
        }
        fn exp(xi: &DVector<f64>) -> Self {
            Pose3::exp(&v6(xi))
        }
        fn log(&self) -> DVector<f64> {
            DVector::from_column_slice(Pose3::log(self).as_slice())
        }
        fn compose(&self, other: &Self) -> Self {
            Pose3::compose(self, other)
        }
        fn inverse(&self) -> Self {
            Pose3::inverse(self)
        }
    }

    /// SO(3) as rotation matrices with core's `exp_so3` / `log_so3`.
    #[derive(Debug, Clone, Copy)]
    struct So3(Matrix3<f64>);

    impl LieGroup for So3 {
        const DIM: usize = 3;
        fn identity() -> Self {
            So3(Matrix3::identity())
        }
        fn exp(w: &DVector<f64>) -> Self {
            So3(exp_so3(&v3(w)))
        }
        fn log(&self) -> DVector<f64> {
            DVector::from_column_slice(log_so3(&self.0).as_slice())
        }
        fn compose(&self, other: &Self) -> Self {
            So3(self.0 * other.0)
        }
        fn inverse(&self) -> Self {
            So3(self.0.transpose())
        }
    }

    /// Generic, small-angle (series branches) and large-angle tangent vectors.
    fn pose3_samples() -> Vec<DVector<f64>> {
        [
            [0.3, -0.7, 1.1, 2.0, -1.0, 0.5],
            [1e-7, 2e-7, -1e-7, 1.0, 2.0, 3.0],
            [0.0, 3.0, 0.0, -1.0, 0.2, 0.1],
            [0.4, -0.3, 0.9, 1.0, -2.0, 0.7],
            [5e-4, -2e-4, 8e-4, -0.3, 0.4, 1.5],
            [0.0, 0.0, 0.0, 1.0, -1.0, 2.0],
        ]
        .iter()
        .map(|x| DVector::from_column_slice(x))
        .collect()
    }

    fn so3_samples() -> Vec<DVector<f64>> {
        [
            [0.3, -0.7, 1.1],
            [1e-7, 2e-7, -1e-7],
            [0.0, 3.0, 0.0],
            [5e-5, -2e-5, 8e-5],
            [-2.0, 1.0, 0.5],
        ]
        .iter()
        .map(|x| DVector::from_column_slice(x))
        .collect()
    }

    // SE(3): every law; its analytic Jacobians are the right Jacobian and its inverse (there
    // is no SE(3) left Jacobian in this crate).
    lie_group_laws! {
        pose3_laws: Pose3,
        samples: pose3_samples(),
        adjoint: |x: &Pose3| dm(&x.adjoint()),
        jacobians: {
            right: |xi: &DVector<f64>| dm(&se3_right_jacobian(&v6(xi))),
            right_inv: |xi: &DVector<f64>| dm(&se3_right_jacobian_inv(&v6(xi))),
        },
    }

    // SO(3): every law; `Ad(R) = R`; all four Jacobians.
    lie_group_laws! {
        so3_laws: So3,
        samples: so3_samples(),
        adjoint: |r: &So3| dm(&r.0),
        jacobians: {
            right: |w: &DVector<f64>| dm(&so3_right_jacobian(&v3(w))),
            right_inv: |w: &DVector<f64>| dm(&so3_right_jacobian_inv(&v3(w))),
            left: |w: &DVector<f64>| dm(&so3_left_jacobian(&v3(w))),
            left_inv: |w: &DVector<f64>| dm(&so3_left_jacobian_inv(&v3(w))),
        },
    }

    #[test]
    fn between_is_inverse_compose_and_retract_is_right_perturbation() {
        let p = sample();
        let q = Pose3::exp(&Vector6::new(-0.2, 0.1, 0.4, 0.0, 1.0, -2.0));
        let b = p.between(&q);
        assert!((p.compose(&b).log() - q.log()).norm() < 1e-12);
        let d = [0.01, -0.02, 0.03, 0.1, 0.2, -0.1];
        let r = p.retract(&d);
        let e = p.compose(&Pose3::exp(&Vector6::from_column_slice(&d)));
        assert!((r.log() - e.log()).norm() < 1e-15);
    }

    #[test]
    fn right_jacobian_times_its_inverse_is_identity() {
        let xi = Vector6::new(0.4, -0.3, 0.9, 1.0, -2.0, 0.7);
        assert!(
            (se3_right_jacobian(&xi) * se3_right_jacobian_inv(&xi) - Matrix6::identity()).norm()
                < 1e-10
        );
    }

    #[test]
    fn small_angle_series_continuous() {
        let a = Vector6::new(0.9e-3, 0.0, 0.0, 1.0, 2.0, 3.0);
        let b = Vector6::new(1.1e-3, 0.0, 0.0, 1.0, 2.0, 3.0);
        let ja = se3_right_jacobian_inv(&a);
        let jb = se3_right_jacobian_inv(&b);
        assert!((ja - jb).norm() < 1e-3);
    }

    #[test]
    fn projection_gives_rotation() {
        let m =
            sample().matrix_r() + Matrix3::new(0.01, 0.0, 0.02, 0.0, -0.01, 0.0, 0.0, 0.0, 0.01);
        let r = project_to_so3(&m);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }
}
