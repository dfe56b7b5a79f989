//! Soundings of one navigation solution: georeferencing and the per-sounding 1-σ.
//!
//! Vertical 1-σ of a sounding with slant range r at the across-track angle θ from the vertical
//! (beam angle + sonar mount roll + vehicle roll):
//!
//! ```text
//! σ_v² = σ_down²                 navigation depth 1-σ at the ping time
//!      + (σ_r · cos θ)²          range noise (meta.noise.range_m) projected on the vertical
//!      + (r · sin θ · σ_roll)²   roll noise (meta.noise.roll_pitch_deg) tilting the beam
//!      + g_n² σ_n'² + g_e² σ_e'² horizontal error times the seafloor slope (g = ∇depth)
//! σ_n'² = σ_north² + σ_att²,  σ_e'² = σ_east² + σ_att²,
//! σ_att² = (r cos θ · σ_roll)² + (r sin θ · σ_heading)²   (footprint displacement by attitude)
//! ```
//!
//! The slope g comes from a first mean-depth grid (central differences of neighbouring cells);
//! the final grid is then computed with the full σ_v.

use crate::GridError;
use crate::bathy::{BathyGrid, GridParams, grid_soundings};
use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use seachange_core::navtable::NavTable;
use seachange_core::series::interp_linear;
use seachange_survey::georef::{PoseAtPing, georeference};
use seachange_survey::types::{Pings, SensorMount};

/// The sensor noise entering the sounding σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaModel {
    /// Range noise 1-σ, m.
    pub range_m: f64,
    /// Roll/pitch noise 1-σ, degrees.
    pub roll_pitch_deg: f64,
    /// Heading noise 1-σ, degrees.
    pub heading_deg: f64,
}

/// Soundings of `pings` under navigation `nav`, with submap ids per ping, and the horizontal
/// 1-σ (north, east) of each sounding. Pings outside the navigation time span become NaN
/// soundings (never gridded); their count is returned.
pub fn soundings_for(
    pings: &Pings,
    sonar: &SensorMount,
    nav: &NavTable,
    noise: &SigmaModel,
    ping_submap: &[u32],
) -> Result<(Soundings, Vec<[f32; 2]>, usize), GridError> {
    let np = pings.len();
    if ping_submap.len() != np {
        return Err(GridError::Input(format!(
            "{} submap ids for {np} pings",
            ping_submap.len()
        )));
    }
    let (poses, sig, outside) = nav_at_pings(&pings.ping_time_s, nav);
    let geo = georeference(pings, sonar, &poses)
        .map_err(|e| GridError::Input(format!("georeferencing: {e}")))?;
    let terms = SigmaTerms::new(noise, sonar);
    let n = geo.len();
    let mut sigma_m = Vec::with_capacity(n);
    let mut sigma_h = Vec::with_capacity(n);
    let mut submap = Vec::with_capacity(n);
    for (i, &p) in geo.ping.iter().enumerate() {
        let p = p as usize;
        let (Some(q), Some(s), Some(&a), Some(&r)) = (
            poses.get(p),
            sig.get(p),
            pings.angle_deg.get(i),
            pings.range_m.get(i),
        ) else {
            sigma_m.push(f32::NAN);
            sigma_h.push([f32::NAN; 2]);
            submap.push(0);
            continue;
        };
        let (v, h) = terms.sounding_sigma(*s, a, q.roll_rad, r);
        sigma_m.push(v);
        sigma_h.push(h);
        submap.push(ping_submap.get(p).copied().unwrap_or(0));
    }
    Ok((
        Soundings {
            north_m: geo.north_m,
            east_m: geo.east_m,
            down_m: geo.down_m,
            sigma_m,
            submap,
        },
        sigma_h,
        outside,
    ))
}

/// The pose and the navigation 1-σ (north, east, down) at each ping time, and how many pings
/// fall outside the navigation's time span (those get [`PoseAtPing::UNKNOWN`] and NaN σ).
fn nav_at_pings(ping_time_s: &[f64], nav: &NavTable) -> (Vec<PoseAtPing>, Vec<[f64; 3]>, usize) {
    let mut outside = 0usize;
    let mut poses = Vec::with_capacity(ping_time_s.len());
    let mut sig = Vec::with_capacity(ping_time_s.len());
    for &t in ping_time_s {
        match nav.pose_at(t) {
            Some(q) => {
                poses.push(q);
                let s = |v: &[f64]| interp_linear(&nav.time_s, v, t).unwrap_or(f64::NAN);
                sig.push([
                    s(&nav.sigma_north_m),
                    s(&nav.sigma_east_m),
                    s(&nav.sigma_down_m),
                ]);
            }
            None => {
                outside += 1;
                poses.push(PoseAtPing::UNKNOWN);
                sig.push([f64::NAN; 3]);
            }
        }
    }
    (poses, sig, outside)
}

/// The sensor noise of a [`SigmaModel`] in radians, with the sonar's mount roll: the inputs of
/// one sounding's σ besides its navigation σ, beam angle, vehicle roll and range.
#[derive(Debug, Clone, Copy)]
struct SigmaTerms {
    /// Range noise 1-σ, m.
    range_m: f64,
    /// Roll/pitch noise 1-σ, rad.
    roll_pitch_rad: f64,
    /// Heading noise 1-σ, rad.
    heading_rad: f64,
    /// Roll of the sonar mount, rad.
    mount_roll_rad: f64,
}

impl SigmaTerms {
    fn new(noise: &SigmaModel, sonar: &SensorMount) -> Self {
        SigmaTerms {
            range_m: noise.range_m,
            roll_pitch_rad: noise.roll_pitch_deg.to_radians(),
            heading_rad: noise.heading_deg.to_radians(),
            mount_roll_rad: sonar.mount_rpy_deg[0].to_radians(),
        }
    }

    /// The vertical 1-σ (without the slope term) and horizontal 1-σ (north, east) of a sounding
    /// at beam angle `angle_deg` and slant range `range_m`, from a ping with navigation 1-σ
    /// `nav_sigma_m` (north, east, down) and vehicle roll `roll_rad` (module docs' formulas).
    fn sounding_sigma(
        &self,
        nav_sigma_m: [f64; 3],
        angle_deg: f32,
        roll_rad: f64,
        range_m: f32,
    ) -> (f32, [f32; 2]) {
        let s = nav_sigma_m;
        let th = f64::from(angle_deg).to_radians() + self.mount_roll_rad + roll_rad;
        let r = f64::from(range_m);
        let (st, ct) = th.sin_cos();
        let (sr, srp, shd) = (self.range_m, self.roll_pitch_rad, self.heading_rad);
        let v2 = s[2] * s[2] + (sr * ct).powi(2) + (r * st * srp).powi(2);
        let att2 = (r * ct * srp).powi(2) + (r * st * shd).powi(2);
        (
            v2.sqrt() as f32,
            [
                (s[0] * s[0] + att2).sqrt() as f32,
                (s[1] * s[1] + att2).sqrt() as f32,
            ],
        )
    }
}

/// Add the slope term `g_n² σ_n² + g_e² σ_e²` to each sounding's vertical σ, with the slope from
/// a mean-depth grid of the soundings at `cell_m`.
pub fn add_slope_term(
    pts: &mut Soundings,
    sigma_h: &[[f32; 2]],
    frame: &ProjectedFrame,
    cell_m: f64,
    max_cells: usize,
) -> Result<(), GridError> {
    let g = grid_soundings(
        pts,
        frame,
        &GridParams {
            cell_m,
            median: false,
            trim_sigma: 0.0,
            max_cells,
        },
    )?;
    let (gn, ge) = slope(&g);
    // The slope is per grid (projected) axis; the NED axes differ by the meridian convergence
    // (< 1° in UTM), which we neglect for this error term.
    for i in 0..pts.len() {
        let (x, y) = frame.to_projected(pts.north_m[i], pts.east_m[i]);
        let Some(k) = g.spec.index(y, x) else {
            continue;
        };
        let (Some(&a), Some(&b), Some(h), Some(s)) =
            (gn.get(k), ge.get(k), sigma_h.get(i), pts.sigma_m.get_mut(i))
        else {
            continue;
        };
        let add = (a * h[0]).powi(2) + (b * h[1]).powi(2);
        if add.is_finite() {
            *s = (*s * *s + add).sqrt();
        }
    }
    Ok(())
}

/// Depth gradient per cell (d depth / d northing, d depth / d easting) by central differences
/// (one-sided at gaps, 0 where a cell has no occupied neighbour along an axis).
pub fn slope(g: &BathyGrid) -> (Vec<f32>, Vec<f32>) {
    slope_of(&g.spec, &g.mean_depth_m)
}

/// Gradient (d z / d row axis, d z / d column axis) per cell of any south-first raster `z` on
/// `s` (NaN = empty), by the rule of [`slope`].
pub fn slope_of(s: &seachange_core::grid::GridSpec, z: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let s = *s;
    let at = |r: isize, c: isize| -> Option<f32> {
        if r < 0 || c < 0 || r as usize >= s.rows || c as usize >= s.cols {
            return None;
        }
        z.get(r as usize * s.cols + c as usize)
            .copied()
            .filter(|v| v.is_finite())
    };
    let h = s.cell_m as f32;
    let d = |lo: Option<f32>, mid: Option<f32>, hi: Option<f32>| -> f32 {
        match (lo, mid, hi) {
            (Some(a), _, Some(b)) => (b - a) / (2.0 * h),
            (Some(a), Some(m), None) => (m - a) / h,
            (None, Some(m), Some(b)) => (b - m) / h,
            _ => 0.0,
        }
    };
    let mut gn = vec![0.0f32; s.len()];
    let mut ge = vec![0.0f32; s.len()];
    for r in 0..s.rows as isize {
        for c in 0..s.cols as isize {
            let k = r as usize * s.cols + c as usize;
            let m = at(r, c);
            if m.is_none() {
                continue;
            }
            gn[k] = d(at(r - 1, c), m, at(r + 1, c));
            ge[k] = d(at(r, c - 1), m, at(r, c + 1));
        }
    }
    (gn, ge)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pings_over_flat(n_pings: usize, beams: usize, alt: f64) -> Pings {
        let mut p = Pings::default();
        p.ping_start.push(0);
        for k in 0..n_pings {
            p.ping_time_s.push(k as f64 * 0.1);
            for b in 0..beams {
                let a = -60.0 + 120.0 * b as f64 / (beams - 1) as f64;
                p.beam.push(b as u32);
                p.angle_deg.push(a as f32);
                p.range_m.push((alt / a.to_radians().cos()) as f32);
            }
            p.ping_start.push(p.beam.len() as u32);
        }
        p
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn flat_seabed_sigma_by_hand() {
        let pings = pings_over_flat(50, 11, 10.0);
        let mut nav = NavTable::default();
        for k in 0..60 {
            let t = k as f64 * 0.1;
            nav.push(t, [0.5 * t, 0.0, 90.0], [0.0, 0.0, 0.0], [0.3, 0.4, 0.05]);
        }
        let noise = SigmaModel {
            range_m: 0.02,
            roll_pitch_deg: 0.1,
            heading_deg: 0.5,
        };
        let ids = vec![3u32; pings.len()];
        let (pts, sh, outside) =
            soundings_for(&pings, &SensorMount::default(), &nav, &noise, &ids).unwrap();
        assert_eq!(outside, 0);
        assert_eq!(pts.len(), 550);
        for i in 0..pts.len() {
            assert!((pts.down_m[i] - 100.0).abs() < 1e-4, "{}", pts.down_m[i]);
            let a = f64::from(pings.angle_deg[i]).to_radians();
            let r = f64::from(pings.range_m[i]);
            let want = (0.05f64.powi(2)
                + (0.02 * a.cos()).powi(2)
                + (r * a.sin() * 0.1f64.to_radians()).powi(2))
            .sqrt();
            assert!((f64::from(pts.sigma_m[i]) - want).abs() < 1e-6);
            assert!(sh[i][0] >= 0.3 && sh[i][1] >= 0.4);
            assert_eq!(pts.submap[i], 3);
        }
        // A flat seabed has no slope: the slope term adds nothing.
        let mut p2 = pts.clone();
        let frame = ProjectedFrame::from_affine("ned", "", [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
        add_slope_term(&mut p2, &sh, &frame, 0.5, 1 << 20).unwrap();
        for (a, b) in p2.sigma_m.iter().zip(&pts.sigma_m) {
            assert!((a - b).abs() < 1e-4 * b);
        }
        // Pings after the navigation end are NaN soundings.
        nav.time_s.truncate(30);
        for v in [
            &mut nav.north_m,
            &mut nav.east_m,
            &mut nav.down_m,
            &mut nav.roll_deg,
            &mut nav.pitch_deg,
            &mut nav.heading_deg,
            &mut nav.sigma_north_m,
            &mut nav.sigma_east_m,
            &mut nav.sigma_down_m,
        ] {
            v.truncate(30);
        }
        let (pts, _, outside) =
            soundings_for(&pings, &SensorMount::default(), &nav, &noise, &ids).unwrap();
        let want = pings
            .ping_time_s
            .iter()
            .filter(|&&t| nav.pose_at(t).is_none())
            .count();
        assert!(want >= 20);
        assert_eq!(outside, want);
        assert_eq!(pts.down_m.iter().filter(|d| d.is_nan()).count(), want * 11);
    }

    #[test]
    fn slope_of_a_plane() {
        let mut pts = Soundings::default();
        for i in 0..40 {
            for j in 0..40 {
                let (n, e) = (i as f64 * 0.1 + 0.05, j as f64 * 0.1 + 0.05);
                pts.push([n, e, 10.0 + 0.2 * n - 0.1 * e], 0.01, 0);
            }
        }
        let frame = ProjectedFrame::from_affine("ned", "", [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
        let g = grid_soundings(
            &pts,
            &frame,
            &GridParams {
                cell_m: 0.1,
                median: false,
                trim_sigma: 0.0,
                max_cells: 1 << 20,
            },
        )
        .unwrap();
        let (gn, ge) = slope(&g);
        let k = 20 * g.spec.cols + 20;
        assert!(
            (gn[k] - 0.2).abs() < 1e-3 && (ge[k] + 0.1).abs() < 1e-3,
            "{} {}",
            gn[k],
            ge[k]
        );
        let sh = vec![[0.5f32, 0.5]; pts.len()];
        let before = pts.sigma_m[k];
        add_slope_term(&mut pts, &sh, &frame, 0.1, 1 << 20).unwrap();
        let want = (0.01f32.powi(2) + (0.2f32 * 0.5).powi(2) + (0.1f32 * 0.5).powi(2)).sqrt();
        let i = 20 * 40 + 20;
        assert!(
            (pts.sigma_m[i] - want).abs() < 1e-3,
            "{} {want} {before}",
            pts.sigma_m[i]
        );
    }

    #[test]
    fn nav_at_pings_interpolates_sigma_and_counts_pings_outside() {
        let mut nav = NavTable::default();
        nav.push(10.0, [0.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0.1, 0.2, 0.3]);
        nav.push(12.0, [2.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0.3, 0.4, 0.5]);
        let (poses, sig, outside) = nav_at_pings(&[9.0, 11.0, 11.5, 13.0], &nav);
        assert_eq!(outside, 2);
        assert_eq!(poses.len(), 4);
        assert!((poses[1].north_m - 1.0).abs() < 1e-12, "{:?}", poses[1]);
        assert!(poses[0].north_m.is_nan() && poses[3].north_m.is_nan());
        for (got, want) in sig[1].iter().zip([0.2, 0.3, 0.4]) {
            assert!((got - want).abs() < 1e-12, "{:?}", sig[1]);
        }
        for (got, want) in sig[2].iter().zip([0.25, 0.35, 0.45]) {
            assert!((got - want).abs() < 1e-12, "{:?}", sig[2]);
        }
        assert!(sig[0].iter().chain(&sig[3]).all(|v| v.is_nan()));
    }

    #[test]
    fn sounding_sigma_by_hand() {
        let terms = SigmaTerms {
            range_m: 0.02,
            roll_pitch_rad: 0.001,
            heading_rad: 0.002,
            mount_roll_rad: 0.0,
        };
        // Nadir beam (θ = 0), r = 10 m: σ_v² = 0.05² + 0.02², σ_att = r σ_roll = 0.01.
        let (v, h) = terms.sounding_sigma([0.3, 0.4, 0.05], 0.0, 0.0, 10.0);
        assert!((f64::from(v) - (0.05f64.powi(2) + 0.02f64.powi(2)).sqrt()).abs() < 1e-7);
        assert!(
            (f64::from(h[0]) - (0.09f64 + 1e-4).sqrt()).abs() < 1e-7,
            "{h:?}"
        );
        assert!(
            (f64::from(h[1]) - (0.16f64 + 1e-4).sqrt()).abs() < 1e-7,
            "{h:?}"
        );
        // θ = 90° from a 60° beam, a 20° mount roll and 10° of vehicle roll: only the roll term
        // remains vertically (r σ_roll = 0.01), the heading term horizontally (r σ_hdg = 0.02).
        let tilted = SigmaTerms {
            mount_roll_rad: 20f64.to_radians(),
            ..terms
        };
        let (v, h) = tilted.sounding_sigma([0.0; 3], 60.0, 10f64.to_radians(), 10.0);
        assert!((f64::from(v) - 0.01).abs() < 1e-7, "{v}");
        assert!((f64::from(h[0]) - 0.02).abs() < 1e-7, "{h:?}");
        assert!((f64::from(h[1]) - 0.02).abs() < 1e-7, "{h:?}");
    }
}
