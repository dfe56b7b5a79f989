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
}
