//! The true vehicle trajectory: a lawnmower path with filleted turns and cross lines, flown
//! with speed and cross-track wander, altitude following, crab into the current, and roll/pitch
//! oscillations.
//!
//! * Path: waypoints of main lines (alternating direction, `line_spacing_m` apart) followed by
//!   cross lines; every corner is replaced by a tangent circular arc of radius
//!   min(spacing/2, half the adjacent legs), so the track direction is continuous (180° turns
//!   between lines become semicircles).
//! * Along-track: ds/dt = v₀ (1 + 0.04 ξ₁) · k, k → 0.7 in turns (low-passed, τ = 3 s);
//!   ξ are unit Ornstein–Uhlenbeck processes (dξ = −ξ dt/τ + √(2/τ) dW).
//! * Cross-track offset: 0.08 m · ξ₂ (τ = 25 s) low-passed (τ = 5 s) so velocity stays smooth.
//! * Depth: first-order lag (τ = 6 s) toward (mean seafloor depth over a 1 m cross − altitude
//!   + 0.03 m · ξ₃ heave).
//! * Heading: the vehicle points along its velocity through the water, ψ* = atan2(v_e − c_e,
//!   v_n − c_n) with c the current (this gives the crab angle), low-passed (τ = 1.5 s) plus a
//!   0.3° OU wobble, itself low-passed (τ = 2 s) so the heading rate is smooth.
//! * Roll, pitch: trim + three sinusoids each (≈1° RMS roll, ≈0.7° RMS pitch, 1.5° pitch trim).
//!
//! States are integrated at 50 Hz; velocities and Euler rates are central differences of the
//! samples; between samples position is cubic Hermite (with those velocities) and the rest is
//! linear, so the DVL (which sees the velocity) and the position truth are consistent.

use crate::error::SimError;
use crate::features::Local;
use crate::scenario::{PatternSpec, Scenario};
use crate::terrain::Terrain;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use seachange_core::frames::wrap_pi;

/// Truth sample interval, s.
pub const TRUTH_DT_S: f64 = 0.02;

#[derive(Debug, Clone, Copy)]
enum Seg {
    Line {
        a: [f64; 2],
        dir: [f64; 2],
    },
    Arc {
        center: [f64; 2],
        radius: f64,
        alpha0: f64,
        sgn: f64,
    },
}

/// A continuous 2-D path parameterised by arc length.
#[derive(Debug, Clone)]
pub struct Path2 {
    segs: Vec<(f64, f64, Seg)>,
    total: f64,
}

/// A point of the path.
#[derive(Debug, Clone, Copy)]
pub struct PathPoint {
    /// North, m.
    pub north_m: f64,
    /// East, m.
    pub east_m: f64,
    /// Track direction, rad clockwise from north.
    pub track_rad: f64,
    /// True inside a turn.
    pub turning: bool,
}

impl Path2 {
    /// Fillet the polyline `wp` with arcs of radius up to `radius`.
    pub fn filleted(wp: &[[f64; 2]], radius: f64) -> Path2 {
        let mut segs = Vec::new();
        let mut s = 0.0;
        let mut cur = match wp.first() {
            Some(&p) => p,
            None => return Path2 { segs, total: 0.0 },
        };
        let norm = |v: [f64; 2]| {
            let l = (v[0] * v[0] + v[1] * v[1]).sqrt();
            if l > 0.0 {
                [v[0] / l, v[1] / l]
            } else {
                [1.0, 0.0]
            }
        };
        let dist =
            |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let push_line = |segs: &mut Vec<(f64, f64, Seg)>, s: &mut f64, a: [f64; 2], b: [f64; 2]| {
            let len = dist(a, b);
            if len > 1e-9 {
                segs.push((
                    *s,
                    len,
                    Seg::Line {
                        a,
                        dir: norm([b[0] - a[0], b[1] - a[1]]),
                    },
                ));
                *s += len;
            }
        };
        for i in 1..wp.len() {
            let w = wp[i];
            if i + 1 == wp.len() {
                push_line(&mut segs, &mut s, cur, w);
                break;
            }
            let (prev, next) = (wp[i - 1], wp[i + 1]);
            let din = norm([w[0] - prev[0], w[1] - prev[1]]);
            let dout = norm([next[0] - w[0], next[1] - w[1]]);
            let cos = (din[0] * dout[0] + din[1] * dout[1]).clamp(-1.0, 1.0);
            let theta = cos.acos();
            let cross = din[0] * dout[1] - din[1] * dout[0];
            if !(1e-6..=std::f64::consts::PI - 1e-6).contains(&theta) {
                push_line(&mut segs, &mut s, cur, w);
                cur = w;
                continue;
            }
            let tan = (0.5 * theta).tan();
            let r = radius
                .min(0.5 * dist(prev, w) / tan)
                .min(0.5 * dist(w, next) / tan)
                .min(dist(cur, w) / tan);
            let t = r * tan;
            let p1 = [w[0] - din[0] * t, w[1] - din[1] * t];
            let p2 = [w[0] + dout[0] * t, w[1] + dout[1] * t];
            push_line(&mut segs, &mut s, cur, p1);
            let sgn = if cross > 0.0 { 1.0 } else { -1.0 };
            let center = [p1[0] - sgn * r * din[1], p1[1] + sgn * r * din[0]];
            let alpha0 = (p1[1] - center[1]).atan2(p1[0] - center[0]);
            let len = r * theta;
            if len > 1e-9 {
                segs.push((
                    s,
                    len,
                    Seg::Arc {
                        center,
                        radius: r,
                        alpha0,
                        sgn,
                    },
                ));
                s += len;
            }
            cur = p2;
        }
        Path2 { segs, total: s }
    }

    /// Total length, m.
    pub fn length(&self) -> f64 {
        self.total
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> PathPoint {
        let i = self
            .segs
            .partition_point(|(s0, _, _)| *s0 <= s)
            .saturating_sub(1);
        let Some(&(s0, len, seg)) = self.segs.get(i) else {
            return PathPoint {
                north_m: 0.0,
                east_m: 0.0,
                track_rad: 0.0,
                turning: false,
            };
        };
        let u = (s - s0).clamp(0.0, len);
        match seg {
            Seg::Line { a, dir } => PathPoint {
                north_m: a[0] + u * dir[0],
                east_m: a[1] + u * dir[1],
                track_rad: dir[1].atan2(dir[0]),
                turning: false,
            },
            Seg::Arc {
                center,
                radius,
                alpha0,
                sgn,
            } => {
                let al = alpha0 + sgn * u / radius;
                PathPoint {
                    north_m: center[0] + radius * al.cos(),
                    east_m: center[1] + radius * al.sin(),
                    track_rad: wrap_pi(al + sgn * std::f64::consts::FRAC_PI_2),
                    turning: true,
                }
            }
        }
    }

    /// NE bounding box [n0, e0, n1, e1] of the path.
    pub fn bbox(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let n = (self.total / 0.25).ceil() as usize + 1;
        for k in 0..=n {
            let p = self.at(self.total * k as f64 / n as f64);
            b[0] = b[0].min(p.north_m);
            b[1] = b[1].min(p.east_m);
            b[2] = b[2].max(p.north_m);
            b[3] = b[3].max(p.east_m);
        }
        b
    }
}

/// Waypoints of the lawnmower + cross-line pattern in the site frame.
pub fn pattern_waypoints(p: &PatternSpec) -> Vec<[f64; 2]> {
    let l = Local::new(p.center_north_m, p.center_east_m, p.line_heading_deg);
    let half = 0.5 * p.line_length_m;
    let ys: Vec<f64> = (0..p.lines)
        .map(|i| (i as f64 - 0.5 * (p.lines as f64 - 1.0)) * p.line_spacing_m)
        .collect();
    let mut local: Vec<[f64; 2]> = Vec::new();
    let mut x_end = half;
    for (i, &y) in ys.iter().enumerate() {
        let (x0, x1) = if i % 2 == 0 {
            (-half, half)
        } else {
            (half, -half)
        };
        local.push([x0, y]);
        local.push([x1, y]);
        x_end = x1;
    }
    if p.cross_lines > 0 {
        let y_last = ys.last().copied().unwrap_or(0.0);
        let y_first = ys.first().copied().unwrap_or(0.0);
        let out = if y_last >= y_first { 1.0 } else { -1.0 };
        let s = p.line_spacing_m;
        let y_near = y_last + out * s;
        let y_far = y_first - out * s;
        // Step outward, come back along x to the first cross line, then run the cross lines.
        local.push([x_end, y_near]);
        let m = p.cross_lines;
        let mut xs: Vec<f64> = (0..m)
            .map(|j| -half + (j as f64 + 1.0) * p.line_length_m / (m as f64 + 1.0))
            .collect();
        if x_end < 0.0 {
            xs.reverse();
        } else {
            xs.sort_by(|a, b| b.total_cmp(a));
        }
        for (j, &x) in xs.iter().enumerate() {
            let (ya, yb) = if j % 2 == 0 {
                (y_near, y_far)
            } else {
                (y_far, y_near)
            };
            local.push([x, ya]);
            local.push([x, yb]);
        }
    }
    local
        .iter()
        .map(|&[u, v]| {
            let (n, e) = l.to_ne(u, v);
            [n, e]
        })
        .collect()
}

/// The path of a pattern.
pub fn pattern_path(p: &PatternSpec) -> Path2 {
    Path2::filleted(&pattern_waypoints(p), 0.5 * p.line_spacing_m)
}

/// True states at [`TRUTH_DT_S`] from the session start (relative time).
#[derive(Debug, Clone, Default)]
pub struct TruthTrajectory {
    /// Session start, UNIX s.
    pub start_time_s: f64,
    /// Sample interval, s.
    pub dt_s: f64,
    /// North, m.
    pub north_m: Vec<f64>,
    /// East, m.
    pub east_m: Vec<f64>,
    /// Down (depth of the body origin), m.
    pub down_m: Vec<f64>,
    /// Roll, rad.
    pub roll_rad: Vec<f64>,
    /// Pitch, rad.
    pub pitch_rad: Vec<f64>,
    /// Heading, rad, unwrapped (continuous).
    pub heading_rad: Vec<f64>,
    /// World velocity [n, e, d], m/s.
    pub vel_mps: Vec<[f64; 3]>,
    /// Euler rates [roll, pitch, heading], rad/s.
    pub rates_rps: Vec<[f64; 3]>,
}

/// The full state at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Position [n, e, d], m.
    pub pos_m: [f64; 3],
    /// [roll, pitch, heading], rad (heading wrapped to (−π, π]).
    pub rpy_rad: [f64; 3],
    /// World velocity, m/s.
    pub vel_mps: [f64; 3],
    /// Euler rates, rad/s.
    pub rates_rps: [f64; 3],
}

impl TruthTrajectory {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.north_m.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.north_m.is_empty()
    }

    /// Absolute end time, s.
    pub fn end_time_s(&self) -> f64 {
        self.start_time_s + self.dt_s * (self.len().saturating_sub(1)) as f64
    }

    /// State at absolute time `time_s` (clamped to the trajectory span).
    pub fn state(&self, time_s: f64) -> TruthState {
        let n = self.len();
        if n == 0 {
            return TruthState {
                pos_m: [0.0; 3],
                rpy_rad: [0.0; 3],
                vel_mps: [0.0; 3],
                rates_rps: [0.0; 3],
            };
        }
        let x = ((time_s - self.start_time_s) / self.dt_s).clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n.saturating_sub(2));
        let j = (i + 1).min(n - 1);
        let s = (x - i as f64).clamp(0.0, 1.0);
        let lin = |a: f64, b: f64| a + s * (b - a);
        let h = self.dt_s;
        let (h00, h10, h01, h11) = (
            2.0 * s.powi(3) - 3.0 * s * s + 1.0,
            s.powi(3) - 2.0 * s * s + s,
            -2.0 * s.powi(3) + 3.0 * s * s,
            s.powi(3) - s * s,
        );
        let (va, vb) = (self.vel_mps[i], self.vel_mps[j]);
        let herm =
            |pa: f64, pb: f64, k: usize| h00 * pa + h10 * h * va[k] + h01 * pb + h11 * h * vb[k];
        let (ra, rb) = (self.rates_rps[i], self.rates_rps[j]);
        TruthState {
            pos_m: [
                herm(self.north_m[i], self.north_m[j], 0),
                herm(self.east_m[i], self.east_m[j], 1),
                herm(self.down_m[i], self.down_m[j], 2),
            ],
            rpy_rad: [
                lin(self.roll_rad[i], self.roll_rad[j]),
                lin(self.pitch_rad[i], self.pitch_rad[j]),
                wrap_pi(lin(self.heading_rad[i], self.heading_rad[j])),
            ],
            vel_mps: [lin(va[0], vb[0]), lin(va[1], vb[1]), lin(va[2], vb[2])],
            rates_rps: [lin(ra[0], rb[0]), lin(ra[1], rb[1]), lin(ra[2], rb[2])],
        }
    }
}

struct Ou {
    x: f64,
    tau: f64,
}

impl Ou {
    fn step(&mut self, rng: &mut ChaCha8Rng, dt: f64) -> f64 {
        let w: f64 = rng.sample(StandardNormal);
        self.x += -self.x * dt / self.tau + (2.0 * dt / self.tau).sqrt() * w;
        self.x
    }
}

/// Simulate the true trajectory of `session` over `terrain` (for altitude following).
pub fn simulate_trajectory(
    scenario: &Scenario,
    session: &str,
    terrain: &Terrain,
    rng: &mut ChaCha8Rng,
) -> Result<TruthTrajectory, SimError> {
    let spec = scenario.session(session)?;
    let p = &spec.pattern;
    let path = pattern_path(p);
    if path.length() <= 0.0 {
        return Err(SimError::sim(session, "the survey pattern has zero length"));
    }
    let dt = TRUTH_DT_S;
    let env = &scenario.environment;
    let cur_dir = env.current_toward_deg.to_radians();
    let current = [
        env.current_mps * cur_dir.cos(),
        env.current_mps * cur_dir.sin(),
    ];

    let seafloor = |n: f64, e: f64| -> Option<f64> {
        let mut sum = 0.0;
        let mut k = 0;
        for (dn, de) in [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            let d = terrain.depth(n + dn, e + de);
            if d.is_finite() {
                sum += d;
                k += 1;
            }
        }
        (k > 0).then(|| sum / k as f64)
    };

    let mut ou_speed = Ou { x: 0.0, tau: 20.0 };
    let mut ou_lat = Ou { x: 0.0, tau: 25.0 };
    let mut ou_heave = Ou { x: 0.0, tau: 6.0 };
    let mut ou_yaw = Ou { x: 0.0, tau: 4.0 };
    let mut sines = |amps: [f64; 3], periods: [[f64; 2]; 3]| -> Vec<(f64, f64, f64)> {
        (0..3)
            .map(|k| {
                let t = rng.gen_range(periods[k][0]..periods[k][1]);
                let ph = rng.gen_range(0.0..std::f64::consts::TAU);
                (amps[k].to_radians(), std::f64::consts::TAU / t, ph)
            })
            .collect()
    };
    let roll_s = sines([1.2, 0.6, 0.4], [[7.0, 12.0], [15.0, 30.0], [3.0, 5.0]]);
    let pitch_s = sines([0.8, 0.5, 0.3], [[9.0, 14.0], [20.0, 40.0], [4.0, 6.0]]);
    let roll_trim = 0.3f64.to_radians();
    let pitch_trim = 1.5f64.to_radians();

    let mut tr = TruthTrajectory {
        start_time_s: spec.start_time_s,
        dt_s: dt,
        ..Default::default()
    };
    let p0 = path.at(0.0);
    let mut depth = seafloor(p0.north_m, p0.east_m)
        .ok_or_else(|| SimError::sim(session, "the survey start is outside the terrain raster"))?
        - p.altitude_m;
    let mut s = 0.0;
    let mut k_turn = 1.0;
    let mut lat_smooth = 0.0;
    let max_steps = ((path.length() / (0.3 * p.speed_mps)) / dt) as usize + 10;
    let mut step = 0usize;
    while s < path.length() {
        if step > max_steps {
            return Err(SimError::sim(
                session,
                "trajectory integration did not finish",
            ));
        }
        let t = step as f64 * dt;
        let pt = path.at(s);
        let lat = lat_smooth;
        let (sn, cn) = pt.track_rad.sin_cos();
        let n = pt.north_m - lat * sn;
        let e = pt.east_m + lat * cn;
        let target = seafloor(n, e).ok_or_else(|| {
            SimError::sim(
                session,
                format!("the track leaves the terrain raster at ({n:.1}, {e:.1})"),
            )
        })? - p.altitude_m
            + 0.03 * ou_heave.x;
        if step == 0 {
            depth = target;
        }
        depth += (target - depth) * dt / 6.0;
        tr.north_m.push(n);
        tr.east_m.push(e);
        tr.down_m.push(depth);
        let sum = |v: &[(f64, f64, f64)]| {
            v.iter()
                .map(|(a, w, ph)| a * (w * t + ph).sin())
                .sum::<f64>()
        };
        tr.roll_rad.push(roll_trim + sum(&roll_s));
        tr.pitch_rad.push(pitch_trim + sum(&pitch_s));
        // Advance.
        let k_target = if pt.turning { 0.7 } else { 1.0 };
        k_turn += (k_target - k_turn) * dt / 3.0;
        let v =
            (p.speed_mps * (1.0 + 0.04 * ou_speed.step(rng, dt)) * k_turn).max(0.2 * p.speed_mps);
        s += v * dt;
        lat_smooth += (0.08 * ou_lat.step(rng, dt) - lat_smooth) * dt / 5.0;
        ou_heave.step(rng, dt);
        step += 1;
    }
    let m = tr.north_m.len();
    if m < 3 {
        return Err(SimError::sim(session, "the survey is too short"));
    }
    let fd = |x: &[f64], i: usize| -> f64 {
        if i == 0 {
            (x[1] - x[0]) / dt
        } else if i + 1 == x.len() {
            (x[i] - x[i - 1]) / dt
        } else {
            (x[i + 1] - x[i - 1]) / (2.0 * dt)
        }
    };
    tr.vel_mps = (0..m)
        .map(|i| [fd(&tr.north_m, i), fd(&tr.east_m, i), fd(&tr.down_m, i)])
        .collect();
    // Heading: through-water velocity direction, low-passed, plus wobble.
    let mut heading = Vec::with_capacity(m);
    let mut psi = 0.0;
    let mut wobble = 0.0;
    for i in 0..m {
        let v = tr.vel_mps[i];
        let target = (v[1] - current[1]).atan2(v[0] - current[0]);
        if i == 0 {
            psi = target;
        } else {
            psi += wrap_pi(target - psi) * dt / 1.5;
        }
        wobble += (0.3f64.to_radians() * ou_yaw.step(rng, dt) - wobble) * dt / 2.0;
        heading.push(psi + wobble);
    }
    tr.heading_rad = heading;
    tr.rates_rps = (0..m)
        .map(|i| {
            [
                fd(&tr.roll_rad, i),
                fd(&tr.pitch_rad, i),
                fd(&tr.heading_rad, i),
            ]
        })
        .collect();
    Ok(tr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::TerrainModel;
    use rand::SeedableRng;
    use seachange_core::grid::GridSpec;

    #[test]
    fn fillet_makes_semicircles_and_continuous_track() {
        let p = PatternSpec {
            center_north_m: 0.0,
            center_east_m: 0.0,
            line_heading_deg: 0.0,
            line_length_m: 10.0,
            line_spacing_m: 2.0,
            lines: 3,
            cross_lines: 1,
            altitude_m: 4.0,
            speed_mps: 0.15,
        };
        let path = pattern_path(&p);
        // 3 lines of 10 m, 2 semicircles of r = 1 (the 2 m legs vanish), then the run-out.
        assert!(path.length() > 30.0 + 2.0 * std::f64::consts::PI - 4.0);
        let mut prev = path.at(0.0);
        let ds = 0.01;
        let mut s = ds;
        while s < path.length() {
            let q = path.at(s);
            let step =
                ((q.north_m - prev.north_m).powi(2) + (q.east_m - prev.east_m).powi(2)).sqrt();
            assert!((step - ds).abs() < 1e-6, "position jump {step} at s={s}");
            assert!(
                wrap_pi(q.track_rad - prev.track_rad).abs() < 0.02,
                "track jump at {s}"
            );
            prev = q;
            s += ds;
        }
        let b = path.bbox();
        assert!(b[0] < -4.9 && b[2] > 4.9 && b[1] < -1.9 && b[3] > 1.9);
    }

    #[test]
    fn trajectory_is_continuous_and_flies_at_altitude() {
        let mut sc = Scenario::builtin("demo").unwrap();
        sc.sessions[1].pattern.lines = 2;
        sc.sessions[1].pattern.line_length_m = 6.0;
        let name = sc.sessions[1].name.clone();
        let model = TerrainModel::new(&sc, 0);
        let terrain = model.rasterize(GridSpec::covering(-20.0, -20.0, 20.0, 20.0, 0.05));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let tr = simulate_trajectory(&sc, &name, &terrain, &mut rng).unwrap();
        assert!(tr.len() > 100);
        let alt = sc.sessions[1].pattern.altitude_m;
        for i in 1..tr.len() {
            let dp = ((tr.north_m[i] - tr.north_m[i - 1]).powi(2)
                + (tr.east_m[i] - tr.east_m[i - 1]).powi(2))
            .sqrt();
            assert!(dp < 0.5 * TRUTH_DT_S, "jump {dp}");
            assert!((tr.heading_rad[i] - tr.heading_rad[i - 1]).abs() < 0.02);
            assert!(
                tr.roll_rad[i].abs() < 4f64.to_radians()
                    && tr.pitch_rad[i].abs() < 5f64.to_radians()
            );
            let a = terrain.depth(tr.north_m[i], tr.east_m[i]) - tr.down_m[i];
            assert!((a - alt).abs() < 1.2, "altitude {a}");
        }
        // Hermite interpolation reproduces samples and its derivative matches the velocity.
        let t5 = tr.start_time_s + 5.0 * TRUTH_DT_S;
        let st = tr.state(t5);
        assert!((st.pos_m[0] - tr.north_m[5]).abs() < 1e-6);
        let h = 1e-4;
        let a = tr.state(t5 + 0.3 * TRUTH_DT_S);
        let b = tr.state(t5 + 0.3 * TRUTH_DT_S + h);
        let v = (b.pos_m[1] - a.pos_m[1]) / h;
        assert!((v - a.vel_mps[1]).abs() < 2e-3, "{v} vs {}", a.vel_mps[1]);
        // Crab: heading differs from the track direction by up to asin(c / v).
        let mut max_crab: f64 = 0.0;
        for i in 0..tr.len() {
            let track = tr.vel_mps[i][1].atan2(tr.vel_mps[i][0]);
            max_crab = max_crab.max(wrap_pi(tr.heading_rad[i] - track).abs());
        }
        assert!(max_crab.to_degrees() > 3.0, "{}", max_crab.to_degrees());
    }
}
