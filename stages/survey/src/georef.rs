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

use crate::error::SurveyError;
use crate::types::{Pings, SensorMount};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use seachange_core::frames::{rotation_from_rpy, rotation_from_rpy_deg};

/// The vehicle pose (body origin) at one ping time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseAtPing {
    /// North of the site origin, m.
    pub north_m: f64,
    /// East of the site origin, m.
    pub east_m: f64,
    /// Down (depth below the vertical datum), m.
    pub down_m: f64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Heading (true, clockwise from north), rad.
    pub heading_rad: f64,
}

impl PoseAtPing {
    /// No pose (the ping is outside the navigation): its soundings georeference to NaN.
    pub const UNKNOWN: PoseAtPing = PoseAtPing {
        north_m: f64::NAN,
        east_m: f64::NAN,
        down_m: f64::NAN,
        roll_rad: 0.0,
        pitch_rad: 0.0,
        heading_rad: 0.0,
    };
}

impl From<seachange_core::navtable::NavPose> for PoseAtPing {
    fn from(q: seachange_core::navtable::NavPose) -> Self {
        PoseAtPing {
            north_m: q.north_m,
            east_m: q.east_m,
            down_m: q.down_m,
            roll_rad: q.roll_rad,
            pitch_rad: q.pitch_rad,
            heading_rad: q.heading_rad,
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
    let body_from_sonar = rotation_from_rpy_deg(sonar.mount_rpy_deg);
    let lever = Vector3::from(sonar.lever_arm_m);
    let world_from_body: Vec<Matrix3<f64>> = poses
        .par_iter()
        .map(|q| rotation_from_rpy(q.roll_rad, q.pitch_rad, q.heading_rad))
        .collect();
    let mut ping = Vec::with_capacity(pings.soundings());
    for p in 0..pings.len() {
        ping.extend(std::iter::repeat_n(p as u32, pings.range_of(p).len()));
    }
    let xyz: Vec<[f64; 3]> = ping
        .par_iter()
        .zip(pings.angle_deg.par_iter().zip(pings.range_m.par_iter()))
        .map(|(&p, (&a, &r))| {
            let p = p as usize;
            let (sa, ca) = f64::from(a).to_radians().sin_cos();
            let r = f64::from(r);
            let s = Vector3::new(0.0, r * sa, r * ca);
            let w = world_from_body[p] * (body_from_sonar * s + lever);
            let q = &poses[p];
            [q.north_m + w.x, q.east_m + w.y, q.down_m + w.z]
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
    fn pose_count_must_match() {
        let p = one_ping(&[0.0], &[1.0]);
        let e = georeference(&p, &SensorMount::default(), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 poses for 1 pings"), "{e}");
    }
}
