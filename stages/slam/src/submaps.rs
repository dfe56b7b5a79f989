//! Submaps: runs of consecutive pings short enough that dead-reckoning error inside them
//! stays below the sonar's resolution, each a rigid point cloud in the frame of its origin
//! state (the DR pose at its first ping) plus a gridded pyramid for registration.
//!
//! A submap ends when the next ping would exceed any rule: duration, distance travelled,
//! heading change from the origin (turns), horizontal DR σ growth
//! `sqrt(max(0, σ²_h(t) − σ²_h(t₀)))`, or a gap between pings. Submaps with fewer than
//! `min_soundings` soundings are kept (their pings still need corrected navigation; they are
//! graph states) but have no surface and are never registered.
//!
//! Points are stored in the origin body frame, `p_o = R_oᵀ (p_w − p_o)`; the surface is built
//! in the *level frame* of the origin, `p_L = R_o p_o` (axes parallel to the site NED frame,
//! origin at the submap origin), where the seafloor is a height field `z(x, y)`.

use crate::heightfield::HeightField;
use crate::registration::Surface;
use rayon::prelude::*;
use seachange_core::frames::wrap_pi;
use seachange_core::state;
use seachange_survey::georef::{BodyPose, SonarGeometry};
use seachange_survey::{Pings, SensorMount};
use serde::{Deserialize, Serialize};

/// Submap rules (`[slam.submaps]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubmapParams {
    /// Maximum submap duration, s.
    pub max_duration_s: f64,
    /// Maximum distance travelled inside a submap, m.
    pub max_distance_m: f64,
    /// Maximum heading change from the submap origin, degrees.
    pub max_heading_change_deg: f64,
    /// Maximum growth of the horizontal DR 1-σ inside a submap, m.
    pub max_sigma_growth_m: f64,
    /// A gap between pings longer than this ends the submap, s.
    pub max_gap_s: f64,
    /// A gap in the DVL records longer than this counts as a bottom-lock dropout, s.
    pub max_dvl_gap_s: f64,
    /// End submaps at DVL dropouts and bridge the dropouts' navigation (false: the rules
    /// above only, as before dropouts were handled; for comparisons).
    pub split_at_dvl_dropouts: bool,
    /// Submaps with fewer soundings are not registered.
    pub min_soundings: usize,
    /// Finest grid cell of the surface, m.
    pub cell_m: f64,
    /// Pyramid levels (each twice coarser).
    pub levels: usize,
}

impl Default for SubmapParams {
    fn default() -> Self {
        SubmapParams {
            max_duration_s: 60.0,
            max_distance_m: 3.0,
            max_heading_change_deg: 15.0,
            max_sigma_growth_m: 0.2,
            max_gap_s: 2.0,
            max_dvl_gap_s: 1.0,
            split_at_dvl_dropouts: true,
            min_soundings: 5000,
            cell_m: 0.1,
            levels: 3,
        }
    }
}

/// Why a submap ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubmapEnd {
    /// Duration limit.
    Duration,
    /// Distance limit.
    Distance,
    /// Heading change (a turn).
    Turn,
    /// DR σ growth limit.
    SigmaGrowth,
    /// A gap in the pings.
    Gap,
    /// The DVL lost bottom lock (the next submap holds the dropout's pings).
    DvlLoss,
    /// The DVL regained bottom lock (this submap held a dropout's pings).
    DvlRegain,
    /// End of the session.
    End,
}

impl SubmapEnd {
    /// As written in submaps.csv.
    pub fn as_str(&self) -> &'static str {
        match self {
            SubmapEnd::Duration => "duration",
            SubmapEnd::Distance => "distance",
            SubmapEnd::Turn => "turn",
            SubmapEnd::SigmaGrowth => "sigma_growth",
            SubmapEnd::Gap => "gap",
            SubmapEnd::DvlLoss => "dvl_loss",
            SubmapEnd::DvlRegain => "dvl_regain",
            SubmapEnd::End => "end",
        }
    }
}

/// One submap.
#[derive(Debug, Clone, PartialEq)]
pub struct Submap {
    /// Index in the session.
    pub id: usize,
    /// First ping index.
    pub first_ping: usize,
    /// One past the last ping index.
    pub end_ping: usize,
    /// Time of the first ping, s.
    pub first_time_s: f64,
    /// Time of the last ping, s.
    pub last_time_s: f64,
    /// DR state at the first ping (the origin).
    pub origin: [f64; 12],
    /// Soundings in the origin body frame.
    pub points_origin: Vec<[f32; 3]>,
    /// Surface in the origin's level frame; `None` when too few soundings.
    pub surface: Option<Surface>,
    /// Per finest surface cell (row-major, empty without a surface): the mean horizontal
    /// vector from the vehicle to the cell's soundings at their ping times (level frame), m.
    /// A yaw misalignment `m` of the DVL displaces each sounding by `−m·perp(s)` relative to
    /// its own (DR) track, which is what [`crate::misalignment`] estimates.
    pub swath_m: Vec<[f32; 2]>,
    /// Why it ended.
    pub end: SubmapEnd,
    /// Its pings fall inside a DVL dropout (never registered; navigation bridged).
    pub dropout: bool,
}

impl Submap {
    /// Number of soundings.
    pub fn soundings(&self) -> usize {
        self.points_origin.len()
    }
}

/// Split pings into runs by the rules: `(first, end, why)`.
///
/// `states` and `sigma_h2_m2` (horizontal DR variance, σ²_N + σ²_E) and `in_dropout` are per
/// ping. A run ends where a DVL dropout starts or ends, so no run mixes pings inside and
/// outside one; inside a dropout only the gap and duration rules apply (one run per dropout:
/// many short runs would each be a weakly tied graph state).
pub fn split(
    ping_time_s: &[f64],
    states: &[[f64; 12]],
    sigma_h2_m2: &[f64],
    in_dropout: &[bool],
    p: &SubmapParams,
) -> Vec<(usize, usize, SubmapEnd)> {
    let n = ping_time_s.len().min(states.len()).min(sigma_h2_m2.len());
    let dropout = |k: usize| in_dropout.get(k).copied().unwrap_or(false);
    let mut out = Vec::new();
    let mut start = 0;
    let mut dist = 0.0;
    let max_turn = p.max_heading_change_deg.to_radians();
    let growth2 = p.max_sigma_growth_m * p.max_sigma_growth_m;
    for k in 1..n {
        let (a, b) = (&states[k - 1], &states[k]);
        let step = (b[state::N] - a[state::N]).hypot(b[state::E] - a[state::E]);
        let o = &states[start];
        let why = if dropout(k) != dropout(k - 1) {
            Some(if dropout(k) {
                SubmapEnd::DvlLoss
            } else {
                SubmapEnd::DvlRegain
            })
        } else if ping_time_s[k] - ping_time_s[k - 1] > p.max_gap_s {
            Some(SubmapEnd::Gap)
        } else if ping_time_s[k] - ping_time_s[start] > p.max_duration_s {
            Some(SubmapEnd::Duration)
        } else if dropout(k) {
            None
        } else if dist + step > p.max_distance_m {
            Some(SubmapEnd::Distance)
        } else if wrap_pi(b[state::HEADING] - o[state::HEADING]).abs() > max_turn {
            Some(SubmapEnd::Turn)
        } else if sigma_h2_m2[k] - sigma_h2_m2[start] > growth2 {
            Some(SubmapEnd::SigmaGrowth)
        } else {
            None
        };
        match why {
            Some(w) => {
                out.push((start, k, w));
                start = k;
                dist = 0.0;
            }
            None => dist += step,
        }
    }
    if n > 0 {
        out.push((start, n, SubmapEnd::End));
    }
    out
}

/// Build the submaps of a session from DR states at the pings.
pub fn build(
    pings: &Pings,
    mount: &SensorMount,
    states: &[[f64; 12]],
    sigma_h2_m2: &[f64],
    in_dropout: &[bool],
    p: &SubmapParams,
) -> Vec<Submap> {
    let runs = split(&pings.ping_time_s, states, sigma_h2_m2, in_dropout, p);
    let geo = SonarGeometry::new(mount);
    runs.par_iter()
        .enumerate()
        .map(|(id, &(first, end, why))| {
            let origin = states[first];
            let o = BodyPose::from_state(&origin);
            let ro_t = o.rotation.transpose();
            let mut pts: Vec<[f32; 3]> = Vec::new();
            let mut level: Vec<[f32; 3]> = Vec::new();
            let mut swath: Vec<[f64; 2]> = Vec::new();
            for (k, st) in states.iter().enumerate().take(end).skip(first) {
                let pose = BodyPose::from_state(st);
                for b in geo.ping_body_points(pings, k) {
                    let w = pose.apply(&b);
                    swath.push([w.x - pose.position.x, w.y - pose.position.y]);
                    let d = w - o.position;
                    let po = ro_t * d;
                    pts.push([po.x as f32, po.y as f32, po.z as f32]);
                    level.push([d.x as f32, d.y as f32, d.z as f32]);
                }
            }
            let dropout = in_dropout.get(first).copied().unwrap_or(false);
            let surface = if pts.len() >= p.min_soundings && !dropout {
                HeightField::from_points(level.iter(), p.cell_m)
                    .map(|h| Surface::from_finest(h, p.levels))
            } else {
                None
            };
            let swath_m = surface
                .as_ref()
                .and_then(|s| s.finest())
                .map(|h| cell_means(h, &level, &swath))
                .unwrap_or_default();
            Submap {
                id,
                first_ping: first,
                end_ping: end,
                first_time_s: pings.ping_time_s[first],
                last_time_s: pings.ping_time_s[end - 1],
                origin,
                points_origin: pts,
                surface,
                swath_m,
                end: why,
                dropout,
            }
        })
        .collect()
}

/// Mean of `values` per cell of `h` (the cell of each level-frame point), row-major.
fn cell_means(h: &HeightField, level: &[[f32; 3]], values: &[[f64; 2]]) -> Vec<[f32; 2]> {
    let n = h.rows * h.cols;
    let mut sum = vec![[0.0f64; 3]; n];
    for (p, v) in level.iter().zip(values) {
        if let Some(i) = h.cell_index(p[0] as f64, p[1] as f64) {
            sum[i][0] += v[0];
            sum[i][1] += v[1];
            sum[i][2] += 1.0;
        }
    }
    sum.iter()
        .map(|s| {
            if s[2] > 0.0 {
                [(s[0] / s[2]) as f32, (s[1] / s[2]) as f32]
            } else {
                [f32::NAN, f32::NAN]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, speed: f64, heading: impl Fn(usize) -> f64) -> (Vec<f64>, Vec<[f64; 12]>) {
        let mut t = Vec::new();
        let mut s = Vec::new();
        let mut pos = [0.0f64, 0.0];
        for k in 0..n {
            let h = heading(k);
            let mut x = [0.0; 12];
            x[state::N] = pos[0];
            x[state::E] = pos[1];
            x[state::D] = 100.0;
            x[state::HEADING] = h;
            t.push(k as f64 * 0.5);
            s.push(x);
            pos[0] += speed * 0.5 * h.cos();
            pos[1] += speed * 0.5 * h.sin();
        }
        (t, s)
    }

    #[test]
    fn rules_split_at_distance_turns_and_gaps() {
        let p = SubmapParams {
            max_duration_s: 1000.0,
            max_distance_m: 10.0,
            ..SubmapParams::default()
        };
        // 200 pings at 0.2 m/s every 0.5 s = 19.9 m: two distance splits at 10 m.
        let (t, s) = line(200, 0.2, |_| 0.0);
        let runs = split(&t, &s, &[0.0; 200], &[], &p);
        assert_eq!(runs.len(), 2, "{runs:?}");
        assert_eq!(runs[0].2, SubmapEnd::Distance);
        assert_eq!(runs[0].1, 101); // pings 0..=100 span 100 steps of 0.1 m = 10 m.
        // A 90° turn half way.
        let (t, s) = line(60, 0.2, |k| if k < 30 { 0.0 } else { 1.6 });
        let runs = split(&t, &s, &[0.0; 60], &[], &p);
        assert_eq!(runs[0], (0, 30, SubmapEnd::Turn));
        // A gap.
        let (mut t, s) = line(20, 0.2, |_| 0.0);
        for x in t.iter_mut().skip(10) {
            *x += 5.0;
        }
        let runs = split(&t, &s, &[0.0; 20], &[], &p);
        assert_eq!(runs[0], (0, 10, SubmapEnd::Gap));
        // σ growth: variance grows 1e-4 m² per ping → (0.05 m)² after 25 pings.
        let (t, s) = line(60, 0.01, |_| 0.0);
        let var: Vec<f64> = (0..60).map(|k| k as f64 * 1e-4).collect();
        let p = SubmapParams {
            max_sigma_growth_m: 0.05,
            ..p
        };
        let runs = split(&t, &s, &var, &[], &p);
        assert_eq!(runs[0], (0, 26, SubmapEnd::SigmaGrowth));
        // Every ping belongs to exactly one run.
        let runs = split(&t, &s, &var, &[], &p);
        assert_eq!(runs.first().map(|r| r.0), Some(0));
        assert!(runs.windows(2).all(|w| w[0].1 == w[1].0));
        assert_eq!(runs.last().map(|r| r.1), Some(60));
        // A dropout over pings 20..35: runs end where it starts and ends, and inside it the
        // σ-growth rule does not fragment it.
        let drop: Vec<bool> = (0..60).map(|k| (20..35).contains(&k)).collect();
        let runs = split(&t, &s, &var, &drop, &p);
        assert!(runs.contains(&(20, 35, SubmapEnd::DvlRegain)), "{runs:?}");
        assert!(
            runs.iter().any(|r| r.1 == 20 && r.2 == SubmapEnd::DvlLoss),
            "{runs:?}"
        );
    }

    #[test]
    fn submap_points_are_rigid_in_the_origin_frame() {
        // A vehicle moving north over a flat floor 104 m deep; heading 0, so origin frame
        // points are world points minus the origin position.
        let (t, mut s) = line(40, 0.2, |_| 0.0);
        for x in s.iter_mut() {
            x[state::ROLL] = 0.02;
        }
        let beams = 64;
        let mut pings = Pings::default();
        pings.ping_start.push(0);
        for &ti in &t {
            pings.ping_time_s.push(ti);
            for b in 0..beams {
                let a = -45.0 + 90.0 * b as f32 / (beams - 1) as f32;
                pings.beam.push(b);
                pings.angle_deg.push(a);
                // flat floor 4 m below the sonar when level (roll is small here)
                pings
                    .range_m
                    .push(4.0 / (a as f64).to_radians().cos() as f32);
            }
            pings.ping_start.push(pings.beam.len() as u32);
        }
        let p = SubmapParams {
            max_distance_m: 3.0,
            min_soundings: 100,
            ..SubmapParams::default()
        };
        let maps = build(&pings, &SensorMount::default(), &s, &[0.0; 40], &[], &p);
        assert!(maps.len() >= 2);
        let total: usize = maps.iter().map(|m| m.soundings()).sum();
        assert_eq!(total, 40 * beams as usize);
        // Reconstruct world points from origin frame and compare with direct georeferencing.
        let m = &maps[1];
        let o = BodyPose::from_state(&m.origin);
        let geo = SonarGeometry::new(&SensorMount::default());
        let direct: Vec<[f64; 3]> = s
            .iter()
            .enumerate()
            .flat_map(|(k, st)| {
                let pose = BodyPose::from_state(st);
                geo.ping_body_points(&pings, k)
                    .into_iter()
                    .map(move |b| pose.apply(&b).into())
            })
            .collect();
        let first = m.first_ping * beams as usize;
        for (k, po) in m.points_origin.iter().enumerate().take(50) {
            let w = o.apply(&nalgebra::Vector3::new(
                po[0] as f64,
                po[1] as f64,
                po[2] as f64,
            ));
            let d = direct[first + k];
            assert!((w.x - d[0]).abs() < 1e-4 && (w.z - d[2]).abs() < 1e-4);
        }
        assert!(m.surface.is_some());
    }
}
