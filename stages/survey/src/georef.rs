//! Georeferencing multibeam soundings.
//!
//! A sounding with beam angle `a` (from sonar +z toward +y) and slant range `r` lies at
//! `s = (0, r·sin a, r·cos a)` in the sonar frame. With the sonar mount
//! `body_from_sonar = R(mount_rpy)` and lever arm `l` (body frame), and the vehicle pose at
//! the ping time (`world_from_body = Rz(heading)·Ry(pitch)·Rx(roll)`, body-origin position
//! `p` in local NED), the sounding in the world frame is
//!
//! ```text
//! x_world = p + world_from_body · (body_from_sonar · s + l)
//! ```
//!
//! This is the one implementation of that chain: [`SonarGeometry`] is the sonar → body step
//! (`l + body_from_sonar · s`), [`BodyPose`] the body → world step (`p + world_from_body · b`),
//! and [`georeference`] applies both to every sounding of a session. The SLAM stage builds its
//! submaps from the same two steps.

use crate::error::SurveyError;
use crate::types::{Pings, SensorMount};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use seachange_core::frames::{rotation_from_rpy, rotation_from_rpy_deg};
use seachange_core::state;

/// The rigid transform `world_from_body` of a vehicle pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Body origin in the world, m.
    pub position: Vector3<f64>,
    /// `world_from_body`.
    pub rotation: Matrix3<f64>,
}

impl BodyPose {
    /// From a 12-D navigation state (see [`seachange_core::state`]).
    pub fn from_state(x: &[f64; 12]) -> BodyPose {
        BodyPose {
            position: Vector3::new(x[state::N], x[state::E], x[state::D]),
            rotation: rotation_from_rpy(x[state::ROLL], x[state::PITCH], x[state::HEADING]),
        }
    }

    /// `world ← body`.
    #[inline]
    pub fn apply(&self, b: &Vector3<f64>) -> Vector3<f64> {
        self.position + self.rotation * b
    }
}

/// Sonar-to-body geometry of a sonar mount: lever arm and mount rotation.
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

    /// A sounding (beam angle, slant range) in the body frame: `body_from_sonar · s + l`.
    #[inline]
    ///
    /// # Examples
    ///
    /// ```
    /// use seachange_survey::georef::{BodyPose, SonarGeometry};
    /// use seachange_survey::SensorMount;
    /// // A sonar 0.5 m below the body origin; a beam 30° to starboard at 10 m slant range.
    /// let sonar = SonarGeometry::new(&SensorMount { lever_arm_m: [0.0, 0.0, 0.5], mount_rpy_deg: [0.0; 3] });
    /// let b = sonar.body_point(30.0, 10.0);
    /// assert!((b.y - 5.0).abs() < 1e-9 && (b.z - (0.5 + 10.0 * 30f64.to_radians().cos())).abs() < 1e-9);
    /// // The vehicle at 100 m depth heading east: starboard is south.
    /// let mut x = [0.0; 12];
    /// x[seachange_core::state::D] = 100.0;
    /// x[seachange_core::state::HEADING] = std::f64::consts::FRAC_PI_2;
    /// let w = BodyPose::from_state(&x).apply(&b);
    /// assert!((w.x + 5.0).abs() < 1e-9 && w.y.abs() < 1e-9 && (w.z - 100.0 - b.z).abs() < 1e-9);
    /// ```
    pub fn body_point(&self, angle_deg: f32, range_m: f32) -> Vector3<f64> {
        let (sa, ca) = f64::from(angle_deg).to_radians().sin_cos();
        let r = f64::from(range_m);
        self.body_from_sonar * Vector3::new(0.0, r * sa, r * ca) + self.lever
    }

    /// The soundings of ping `p` in the body frame; soundings with a non-finite angle or a
    /// non-finite or non-positive range are skipped (an out-of-range ping gives none).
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

/// The vehicle pose (body origin) at one ping time: the navigation table's interpolated pose,
/// one type for both ([`seachange_core::navtable::NavPose`]; `PoseAtPing::UNKNOWN` for a ping
/// outside the navigation, whose soundings georeference to NaN).
pub use seachange_core::navtable::NavPose as PoseAtPing;

impl BodyPose {
    /// The pose as a rigid transform: position `(north, east, down)` and
    /// `world_from_body = R(roll, pitch, heading)`.
    pub fn from_pose(p: &PoseAtPing) -> BodyPose {
        BodyPose {
            position: Vector3::new(p.north_m, p.east_m, p.down_m),
            rotation: rotation_from_rpy(p.roll_rad, p.pitch_rad, p.heading_rad),
        }
    }
}

/// Georeferenced soundings in the local NED world frame, in sounding order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Soundings {
    /// North, m.
    pub north_m: Vec<f64>,
    /// East, m.
    pub east_m: Vec<f64>,
    /// Down, m.
    pub down_m: Vec<f64>,
    /// Index of the ping each sounding belongs to.
    pub ping: Vec<u32>,
}

impl Soundings {
    /// Number of soundings.
    pub fn len(&self) -> usize {
        self.ping.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.ping.is_empty()
    }
}

/// Georeference every sounding of `pings` with one pose per ping (`poses[p]` at
/// `pings.ping_time_s[p]`). Runs in parallel over soundings with per-ping rotations computed
/// once.
pub fn georeference(
    pings: &Pings,
    sonar: &SensorMount,
    poses: &[PoseAtPing],
) -> Result<Soundings, SurveyError> {
    pings
        .check_layout()
        .map_err(|m| SurveyError::Invalid(format!("georeference: inconsistent pings: {m}")))?;
    if poses.len() != pings.len() {
        return Err(SurveyError::Invalid(format!(
            "georeference: {} poses for {} pings; give exactly one pose per ping",
            poses.len(),
            pings.len()
        )));
    }
    let geometry = SonarGeometry::new(sonar);
    let world_from_body: Vec<BodyPose> = poses.par_iter().map(BodyPose::from_pose).collect();
    let mut ping = Vec::with_capacity(pings.soundings());
    for p in 0..pings.len() {
        ping.extend(std::iter::repeat_n(p as u32, pings.range_of(p).len()));
    }
    let xyz: Vec<[f64; 3]> = ping
        .par_iter()
        .zip(pings.angle_deg.par_iter().zip(pings.range_m.par_iter()))
        .map(|(&p, (&a, &r))| {
            let w = world_from_body[p as usize].apply(&geometry.body_point(a, r));
            [w.x, w.y, w.z]
        })
        .collect();
    Ok(Soundings {
        north_m: xyz.iter().map(|v| v[0]).collect(),
        east_m: xyz.iter().map(|v| v[1]).collect(),
        down_m: xyz.iter().map(|v| v[2]).collect(),
        ping,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_ping(angle_deg: &[f32], range_m: &[f32]) -> Pings {
        Pings {
            ping_time_s: vec![0.0],
            ping_start: vec![0, angle_deg.len() as u32],
            beam: (0..angle_deg.len() as u32).collect(),
            angle_deg: angle_deg.to_vec(),
            range_m: range_m.to_vec(),
        }
    }

    #[test]
    fn heading_90_roll_10_by_hand() {
        // Nadir beam, 10 m; vehicle heading east, rolled 10° starboard-down, sonar at the
        // body origin. Body: (0, 0, 10) → Rx(10°): (0, −10 sin10°, 10 cos10°) → Rz(90°):
        // (x, y) ↦ (−y, x): north = 10 sin10° (toward port = north), east = 0.
        let p = one_ping(&[0.0], &[10.0]);
        let pose = PoseAtPing {
            north_m: 100.0,
            east_m: -50.0,
            down_m: 1300.0,
            roll_rad: 10f64.to_radians(),
            pitch_rad: 0.0,
            heading_rad: 90f64.to_radians(),
        };
        let s = georeference(&p, &SensorMount::default(), &[pose]).unwrap();
        let s10 = 10.0 * 10f64.to_radians().sin();
        let c10 = 10.0 * 10f64.to_radians().cos();
        assert!((s.north_m[0] - (100.0 + s10)).abs() < 1e-12);
        assert!((s.east_m[0] - -50.0).abs() < 1e-12);
        assert!((s.down_m[0] - (1300.0 + c10)).abs() < 1e-12);
        assert_eq!(s.ping, vec![0]);
    }

    #[test]
    fn lever_arm_and_mount_by_hand() {
        // Heading 0, level; sonar rolled 30° about its x (mount roll): Rx(30°) turns sonar
        // +z toward body −y, so a beam at +30° points straight down in the body frame.
        // Lever arm (1, 2, 3).
        let p = one_ping(&[30.0, 90.0], &[5.0, 2.0]);
        let mount = SensorMount {
            lever_arm_m: [1.0, 2.0, 3.0],
            mount_rpy_deg: [30.0, 0.0, 0.0],
        };
        let pose = PoseAtPing {
            north_m: 0.0,
            east_m: 0.0,
            down_m: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            heading_rad: 0.0,
        };
        let s = georeference(&p, &mount, &[pose]).unwrap();
        // Beam 1: sonar (0, 2.5, 4.330) → Rx(30°) → (0, 0, 5) → + lever.
        assert!((s.north_m[0] - 1.0).abs() < 1e-6);
        assert!((s.east_m[0] - 2.0).abs() < 1e-6);
        assert!((s.down_m[0] - 8.0).abs() < 1e-6);
        // Beam 2: sonar (0, 2, 0) → Rx(30°) → (0, 2 cos30°, 2 sin30°) → + lever.
        assert!((s.east_m[1] - (2.0 + 2.0 * 30f64.to_radians().cos())).abs() < 1e-6);
        assert!((s.down_m[1] - 4.0).abs() < 1e-6);
    }

    #[test]
    fn nadir_beam_of_a_level_vehicle_is_below_the_sonar() {
        // (Moved from the SLAM stage's former copy of georeferencing.)
        let mount = SensorMount {
            lever_arm_m: [1.0, 0.0, 0.5],
            mount_rpy_deg: [0.0, 0.0, 0.0],
        };
        let pings = one_ping(&[0.0, 30.0], &[4.0, 4.0]);
        let mut x = [0.0; 12];
        x[state::N] = 10.0;
        x[state::D] = 100.0;
        x[state::HEADING] = std::f64::consts::FRAC_PI_2; // facing east
        let pose = BodyPose::from_state(&x);
        let g = SonarGeometry::new(&mount);
        let w: Vec<_> = g
            .ping_body_points(&pings, 0)
            .iter()
            .map(|b| pose.apply(b))
            .collect();
        // Lever arm 1 m forward = 1 m east; nadir 4 m below the sonar.
        assert!((w[0].x - 10.0).abs() < 1e-12 && (w[0].y - 1.0).abs() < 1e-12);
        assert!((w[0].z - 104.5).abs() < 1e-12);
        // 30° to starboard of an east-facing vehicle is toward the south (−north).
        assert!((w[1].x - (10.0 - 2.0)).abs() < 1e-9, "{:?}", w[1]);
        assert!((w[1].z - (100.5 + 4.0 * 30f64.to_radians().cos())).abs() < 1e-9);
    }

    #[test]
    fn ping_body_points_skips_invalid_soundings_and_missing_pings() {
        let pings = one_ping(
            &[0.0, f32::NAN, 10.0, 20.0],
            &[1.0, 2.0, 0.0, f32::INFINITY],
        );
        let g = SonarGeometry::new(&SensorMount::default());
        let b = g.ping_body_points(&pings, 0);
        assert_eq!(b, vec![nalgebra::Vector3::new(0.0, 0.0, 1.0)]);
        assert!(g.ping_body_points(&pings, 1).is_empty());
    }

    #[test]
    fn georeference_is_the_body_pose_of_the_body_point_bit_for_bit() {
        let p = one_ping(
            &[-60.0, -1.5, 0.0, 33.3, 71.0],
            &[12.5, 9.0, 8.25, 10.0, 30.0],
        );
        let mount = SensorMount {
            lever_arm_m: [0.3, -0.2, 1.1],
            mount_rpy_deg: [1.5, -0.7, 2.0],
        };
        let pose = PoseAtPing {
            north_m: 1234.5,
            east_m: -98.25,
            down_m: 1500.125,
            roll_rad: 0.03,
            pitch_rad: -0.02,
            heading_rad: 2.9,
        };
        let s = georeference(&p, &mount, &[pose]).unwrap();
        // The pre-unification arithmetic: x_world = p + R · (R_mount · s + l), per axis.
        let r_mount = rotation_from_rpy_deg(mount.mount_rpy_deg);
        let r_body = rotation_from_rpy(pose.roll_rad, pose.pitch_rad, pose.heading_rad);
        for i in 0..p.soundings() {
            let (sa, ca) = f64::from(p.angle_deg[i]).to_radians().sin_cos();
            let r = f64::from(p.range_m[i]);
            let w = r_body
                * (r_mount * Vector3::new(0.0, r * sa, r * ca) + Vector3::from(mount.lever_arm_m));
            assert_eq!(s.north_m[i].to_bits(), (pose.north_m + w.x).to_bits());
            assert_eq!(s.east_m[i].to_bits(), (pose.east_m + w.y).to_bits());
            assert_eq!(s.down_m[i].to_bits(), (pose.down_m + w.z).to_bits());
        }
    }

    #[test]
    fn unknown_pose_georeferences_to_nan() {
        let p = one_ping(&[0.0], &[5.0]);
        let s = georeference(&p, &SensorMount::default(), &[PoseAtPing::UNKNOWN]).unwrap();
        assert!(s.north_m[0].is_nan() && s.east_m[0].is_nan() && s.down_m[0].is_nan());
    }

    #[test]
    fn pose_count_must_match() {
        let p = one_ping(&[0.0], &[1.0]);
        let e = georeference(&p, &SensorMount::default(), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 poses for 1 pings"), "{e}");
    }
}
