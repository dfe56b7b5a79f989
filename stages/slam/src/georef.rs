//! Georeferencing of soundings: sonar frame → body (mount rotation, lever arm) → world.
//!
//! A sounding with beam angle `a` (from sonar +z toward +y) and slant range `r` is
//! `s = (0, r·sin a, r·cos a)` in the sonar frame, `b = lever + R_mount·s` in the body frame
//! and `w = p + R(roll, pitch, heading)·b` in the site NED frame, with the pose taken at the
//! ping time (attitude from the navigation solution at the ping, i.e. interpolated on the
//! manifold by the navigation stage).

use nalgebra::{Matrix3, Vector3};
use seachange_core::frames::{rotation_from_rpy, rotation_from_rpy_deg};
use seachange_core::state;
use seachange_survey::{Pings, SensorMount};

/// The rigid transform `world_from_body` of a 12-D state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Body origin in the world, m.
    pub position: Vector3<f64>,
    /// `world_from_body`.
    pub rotation: Matrix3<f64>,
}

impl BodyPose {
    /// From a 12-D state.
    pub fn from_state(x: &[f64; 12]) -> BodyPose {
        BodyPose {
            position: Vector3::new(x[state::N], x[state::E], x[state::D]),
            rotation: rotation_from_rpy(x[state::ROLL], x[state::PITCH], x[state::HEADING]),
        }
    }

    /// `world ← body`.
    pub fn apply(&self, b: &Vector3<f64>) -> Vector3<f64> {
        self.position + self.rotation * b
    }
}

/// Sonar-to-body geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarGeometry {
    lever: Vector3<f64>,
    body_from_sonar: Matrix3<f64>,
}

impl SonarGeometry {
    /// From the sonar mount of session.toml.
    pub fn new(mount: &SensorMount) -> SonarGeometry {
        SonarGeometry {
            lever: Vector3::from(mount.lever_arm_m),
            body_from_sonar: rotation_from_rpy_deg(mount.mount_rpy_deg),
        }
    }

    /// A sounding in the body frame.
    #[inline]
    pub fn body_point(&self, angle_deg: f32, range_m: f32) -> Vector3<f64> {
        let (s, c) = (angle_deg as f64).to_radians().sin_cos();
        let r = range_m as f64;
        self.lever + self.body_from_sonar * Vector3::new(0.0, r * s, r * c)
    }

    /// The soundings of ping `p` in the body frame (non-finite soundings skipped).
    pub fn ping_body_points(&self, pings: &Pings, p: usize) -> Vec<Vector3<f64>> {
        let Some(range) = pings
            .ping_start
            .get(p)
            .zip(pings.ping_start.get(p + 1))
            .map(|(&a, &b)| a as usize..b as usize)
        else {
            return Vec::new();
        };
        range
            .filter_map(|i| {
                let (a, r) = (*pings.angle_deg.get(i)?, *pings.range_m.get(i)?);
                (a.is_finite() && r.is_finite() && r > 0.0).then(|| self.body_point(a, r))
            })
            .collect()
    }
}

/// World coordinates of every sounding, given one body pose per ping.
pub fn georeference(pings: &Pings, mount: &SensorMount, poses: &[BodyPose]) -> Vec<[f64; 3]> {
    let g = SonarGeometry::new(mount);
    let mut out = Vec::with_capacity(pings.soundings());
    for (p, pose) in poses.iter().enumerate().take(pings.len()) {
        for b in g.ping_body_points(pings, p) {
            let w = pose.apply(&b);
            out.push([w.x, w.y, w.z]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nadir_beam_of_a_level_vehicle_is_below_the_sonar() {
        let mount = SensorMount {
            lever_arm_m: [1.0, 0.0, 0.5],
            mount_rpy_deg: [0.0, 0.0, 0.0],
        };
        let pings = Pings {
            ping_time_s: vec![0.0],
            ping_start: vec![0, 2],
            beam: vec![0, 1],
            angle_deg: vec![0.0, 30.0],
            range_m: vec![4.0, 4.0],
        };
        let mut x = [0.0; 12];
        x[state::N] = 10.0;
        x[state::D] = 100.0;
        x[state::HEADING] = std::f64::consts::FRAC_PI_2; // facing east
        let w = georeference(&pings, &mount, &[BodyPose::from_state(&x)]);
        // Lever arm 1 m forward = 1 m east; nadir 4 m below the sonar.
        assert!((w[0][0] - 10.0).abs() < 1e-12 && (w[0][1] - 1.0).abs() < 1e-12);
        assert!((w[0][2] - 104.5).abs() < 1e-12);
        // 30° to starboard of an east-facing vehicle is toward the south (−north).
        assert!((w[1][0] - (10.0 - 2.0)).abs() < 1e-9, "{:?}", w[1]);
        assert!((w[1][2] - (100.5 + 4.0 * 30f64.to_radians().cos())).abs() < 1e-9);
    }
}
