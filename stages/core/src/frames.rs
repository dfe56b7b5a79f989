//! Rotations in seachange's conventions.
//!
//! World frame: local NED (north, east, down) at the site origin. Body frame: x forward,
//! y starboard, z down. Attitude is the ZYX Euler triple (roll φ, pitch θ, heading ψ) with
//!
//! ```text
//! world_from_body = Rz(ψ) · Ry(θ) · Rx(φ)
//! ```
//!
//! Sensor mounts use the same convention: `body_from_sensor = R(mount_rpy)`, so a vector in the
//! sensor frame maps to the body frame as `v_body = body_from_sensor · v_sensor`.
//!
//! Body angular velocity from Euler rates (ZYX):
//!
//! ```text
//! ω_body = | 1    0        −sin θ      | · [φ̇, θ̇, ψ̇]ᵀ
//!          | 0    cos φ    sin φ cos θ |
//!          | 0   −sin φ    cos φ cos θ |
//! ```

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Wrap an angle in radians to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut x = (a + PI).rem_euclid(2.0 * PI) - PI;
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// Wrap an angle in degrees to [0, 360).
pub fn wrap_360_deg(a: f64) -> f64 {
    let x = a.rem_euclid(360.0);
    if x >= 360.0 { 0.0 } else { x }
}

/// Rotation about x by `a` radians.
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `a` radians.
pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `a` radians.
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `world_from_body` (or `body_from_sensor`) from ZYX Euler angles in radians.
pub fn rotation_from_rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    rot_z(yaw) * rot_y(pitch) * rot_x(roll)
}

/// Same as [`rotation_from_rpy`] with angles in degrees.
///
/// # Examples
///
/// ```
/// use nalgebra::Vector3;
/// use seachange_core::frames::{rotation_from_rpy_deg, rpy_from_rotation};
/// // Heading 90°: the body's forward axis points east (world frame NED).
/// let world_from_body = rotation_from_rpy_deg([0.0, 0.0, 90.0]);
/// let forward = world_from_body * Vector3::new(1.0, 0.0, 0.0);
/// assert!((forward - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
/// let rpy = rpy_from_rotation(&rotation_from_rpy_deg([10.0, -5.0, 200.0]));
/// assert!((rpy[0].to_degrees() - 10.0).abs() < 1e-9 && (rpy[1].to_degrees() + 5.0).abs() < 1e-9);
/// ```
pub fn rotation_from_rpy_deg(rpy_deg: [f64; 3]) -> Matrix3<f64> {
    rotation_from_rpy(
        rpy_deg[0].to_radians(),
        rpy_deg[1].to_radians(),
        rpy_deg[2].to_radians(),
    )
}

/// ZYX Euler angles (roll, pitch, yaw) in radians of a rotation matrix; yaw in (−π, π].
pub fn rpy_from_rotation(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    [roll, pitch, yaw]
}

/// Matrix mapping ZYX Euler rates [φ̇, θ̇, ψ̇] to body angular velocity.
pub fn euler_rates_to_body_omega(roll: f64, pitch: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    Matrix3::new(1.0, 0.0, -sp, 0.0, cr, sr * cp, 0.0, -sr, cr * cp)
}

/// Skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Spherical interpolation between two attitudes given as ZYX Euler angles (radians),
/// `s` in [0, 1]. Returns ZYX Euler angles with yaw in (−π, π].
pub fn slerp_rpy(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    let qa = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        rotation_from_rpy(a[0], a[1], a[2]),
    ));
    let qb = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        rotation_from_rpy(b[0], b[1], b[2]),
    ));
    let q = qa.try_slerp(&qb, s, 1e-12).unwrap_or(qa);
    rpy_from_rotation(q.to_rotation_matrix().matrix())
}

/// Rotation matrix → rotation vector (axis·angle), angle in [0, π].
///
/// Uses `atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2)`, accurate for small angles (where the usual
/// `acos` form loses half the digits), with the symmetric-part branch near π.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let s = v.norm();
    let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let angle = s.atan2(c);
    if angle < 1e-8 {
        // first order: R ≈ I + [w]×
        return v;
    }
    if c > -0.99 {
        return v * (angle / s);
    }
    // Near π: axis from the symmetric part, sign from v.
    let b = (r + r.transpose()) * 0.5 - Matrix3::identity() * c;
    let mut best = 0;
    for i in 1..3 {
        if b[(i, i)] > b[(best, best)] {
            best = i;
        }
    }
    let mut axis = Vector3::new(b[(0, best)], b[(1, best)], b[(2, best)]);
    let n = axis.norm();
    if n < 1e-300 {
        return v;
    }
    axis /= n;
    if axis.dot(&v) < 0.0 {
        axis = -axis;
    }
    axis * angle
}

/// Rotation vector (axis·angle) → rotation matrix.
pub fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    *Rotation3::from_scaled_axis(*w).matrix()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_round_trip() {
        for &(r, p, y) in &[(0.1, -0.2, 2.5), (-0.4, 0.3, -3.0), (0.0, 0.0, 0.0)] {
            let m = rotation_from_rpy(r, p, y);
            let [r2, p2, y2] = rpy_from_rotation(&m);
            assert!((r - r2).abs() < 1e-12 && (p - p2).abs() < 1e-12);
            assert!(wrap_pi(y - y2).abs() < 1e-12);
        }
    }

    #[test]
    fn heading_rotates_forward_to_east() {
        // Heading 90°: body x (forward) points east.
        let m = rotation_from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let fwd = m * Vector3::new(1.0, 0.0, 0.0);
        assert!((fwd - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn euler_rate_map_matches_numeric_derivative() {
        let (r, p, y) = (0.2, -0.3, 1.0);
        let rates = Vector3::new(0.05, -0.02, 0.1);
        let dt = 1e-5;
        let ra = rotation_from_rpy(r - rates.x * dt, p - rates.y * dt, y - rates.z * dt);
        let rb = rotation_from_rpy(r + rates.x * dt, p + rates.y * dt, y + rates.z * dt);
        // body omega: Rᵀ Ṙ = [ω]×, central difference
        let w = log_so3(&(ra.transpose() * rb)) / (2.0 * dt);
        let w_ref = euler_rates_to_body_omega(r, p) * rates;
        assert!((w - w_ref).norm() < 1e-6, "{w} vs {w_ref}");
    }

    #[test]
    fn log_exp_round_trip() {
        for w in [
            Vector3::new(1e-9, -2e-9, 3e-9),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(0.0, 3.1, 0.0),
            Vector3::new(1.8, 1.8, -1.0),
        ] {
            let r = exp_so3(&w);
            let back = log_so3(&r);
            assert!((back - w).norm() < 1e-9 * (1.0 + w.norm()), "{w} -> {back}");
        }
    }

    #[test]
    fn wrap_ranges() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert_eq!(wrap_360_deg(-10.0), 350.0);
        assert_eq!(wrap_360_deg(360.0), 0.0);
    }

    #[test]
    fn slerp_crosses_north() {
        let a = [0.0, 0.0, 359f64.to_radians()];
        let b = [0.0, 0.0, 1f64.to_radians()];
        let m = slerp_rpy(a, b, 0.5);
        assert!(wrap_pi(m[2]).abs() < 1e-9);
    }
}
