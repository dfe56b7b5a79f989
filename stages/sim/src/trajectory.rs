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

mod path;

pub use path::{Path2, PathPoint, pattern_path, pattern_waypoints};

use crate::error::SimError;
use crate::scenario::{EnvironmentSpec, PatternSpec, Scenario};
use crate::terrain::Terrain;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use seachange_core::frames::wrap_pi;

/// Truth sample interval, s.
pub const TRUTH_DT_S: f64 = 0.02;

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
///
/// Draws from `rng` in a fixed order: the roll and pitch sinusoids, then per step the speed,
/// cross-track and heave processes, then per sample the yaw wobble.
pub fn simulate_trajectory(
    scenario: &Scenario,
    session: &str,
    terrain: &Terrain,
    rng: &mut ChaCha8Rng,
) -> Result<TruthTrajectory, SimError> {
    let spec = scenario.session(session)?;
    let path = pattern_path(&spec.pattern);
    if path.length() <= 0.0 {
        return Err(SimError::sim(session, "the survey pattern has zero length"));
    }
    let dt = TRUTH_DT_S;
    let current = water_current(&scenario.environment);
    let sway = Sway::draw(rng);
    let mut tr = TruthTrajectory {
        start_time_s: spec.start_time_s,
        dt_s: dt,
        ..Default::default()
    };
    fly_path(&mut tr, &path, &spec.pattern, terrain, &sway, rng)
        .map_err(|m| SimError::sim(session, m))?;
    let m = tr.north_m.len();
    if m < 3 {
        return Err(SimError::sim(session, "the survey is too short"));
    }
    tr.vel_mps = (0..m)
        .map(|i| {
            [
                finite_difference(&tr.north_m, i, dt),
                finite_difference(&tr.east_m, i, dt),
                finite_difference(&tr.down_m, i, dt),
            ]
        })
        .collect();
    tr.heading_rad = headings(&tr.vel_mps, current, dt, rng);
    tr.rates_rps = (0..m)
        .map(|i| {
            [
                finite_difference(&tr.roll_rad, i, dt),
                finite_difference(&tr.pitch_rad, i, dt),
                finite_difference(&tr.heading_rad, i, dt),
            ]
        })
        .collect();
    Ok(tr)
}

/// The water current as a (north, east) velocity, m/s.
fn water_current(env: &EnvironmentSpec) -> [f64; 2] {
    let cur_dir = env.current_toward_deg.to_radians();
    [
        env.current_mps * cur_dir.cos(),
        env.current_mps * cur_dir.sin(),
    ]
}

/// Mean seafloor depth over a 1 m cross centred at `(n, e)` (the finite samples of the
/// centre and its four neighbours 1 m north, south, east and west); `None` off the raster.
fn seafloor_below(terrain: &Terrain, n: f64, e: f64) -> Option<f64> {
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
}

/// A sum of sinusoids, each `(amplitude rad, angular frequency rad/s, phase rad)`.
type Sines = Vec<(f64, f64, f64)>;

/// Roll and pitch oscillations about their trims.
struct Sway {
    roll: Sines,
    pitch: Sines,
}

impl Sway {
    /// Roll trim, degrees.
    const ROLL_TRIM_DEG: f64 = 0.3;
    /// Pitch trim, degrees.
    const PITCH_TRIM_DEG: f64 = 1.5;

    /// Periods and phases of three roll then three pitch sinusoids (period then phase each).
    fn draw(rng: &mut ChaCha8Rng) -> Sway {
        let mut sines = |amps: [f64; 3], periods: [[f64; 2]; 3]| -> Sines {
            (0..3)
                .map(|k| {
                    let t = rng.gen_range(periods[k][0]..periods[k][1]);
                    let ph = rng.gen_range(0.0..std::f64::consts::TAU);
                    (amps[k].to_radians(), std::f64::consts::TAU / t, ph)
                })
                .collect()
        };
        let roll = sines([1.2, 0.6, 0.4], [[7.0, 12.0], [15.0, 30.0], [3.0, 5.0]]);
        let pitch = sines([0.8, 0.5, 0.3], [[9.0, 14.0], [20.0, 40.0], [4.0, 6.0]]);
        Sway { roll, pitch }
    }

    /// Roll and pitch at relative time `t`, rad.
    fn at(&self, t: f64) -> (f64, f64) {
        (
            Self::ROLL_TRIM_DEG.to_radians() + sum_of_sines(&self.roll, t),
            Self::PITCH_TRIM_DEG.to_radians() + sum_of_sines(&self.pitch, t),
        )
    }
}

/// `Σ a sin(w t + φ)`.
fn sum_of_sines(v: &[(f64, f64, f64)], t: f64) -> f64 {
    v.iter()
        .map(|(a, w, ph)| a * (w * t + ph).sin())
        .sum::<f64>()
}

/// Fly `path` at the pattern's speed and altitude over `terrain`: push north, east, down,
/// roll and pitch of every [`TRUTH_DT_S`] step into `tr`. The message of an error names what
/// went wrong (off the raster, or no progress).
fn fly_path(
    tr: &mut TruthTrajectory,
    path: &Path2,
    p: &PatternSpec,
    terrain: &Terrain,
    sway: &Sway,
    rng: &mut ChaCha8Rng,
) -> Result<(), String> {
    let dt = TRUTH_DT_S;
    let mut ou_speed = Ou { x: 0.0, tau: 20.0 };
    let mut ou_lat = Ou { x: 0.0, tau: 25.0 };
    let mut ou_heave = Ou { x: 0.0, tau: 6.0 };
    let p0 = path.at(0.0);
    let mut depth = seafloor_below(terrain, p0.north_m, p0.east_m)
        .ok_or("the survey start is outside the terrain raster")?
        - p.altitude_m;
    let mut s = 0.0;
    let mut k_turn = 1.0;
    let mut lat_smooth = 0.0;
    let max_steps = ((path.length() / (0.3 * p.speed_mps)) / dt) as usize + 10;
    let mut step = 0usize;
    while s < path.length() {
        if step > max_steps {
            return Err("trajectory integration did not finish".into());
        }
        let t = step as f64 * dt;
        let pt = path.at(s);
        let lat = lat_smooth;
        let (sn, cn) = pt.track_rad.sin_cos();
        let n = pt.north_m - lat * sn;
        let e = pt.east_m + lat * cn;
        let target = seafloor_below(terrain, n, e)
            .ok_or_else(|| format!("the track leaves the terrain raster at ({n:.1}, {e:.1})"))?
            - p.altitude_m
            + 0.03 * ou_heave.x;
        if step == 0 {
            depth = target;
        }
        depth += (target - depth) * dt / 6.0;
        tr.north_m.push(n);
        tr.east_m.push(e);
        tr.down_m.push(depth);
        let (roll, pitch) = sway.at(t);
        tr.roll_rad.push(roll);
        tr.pitch_rad.push(pitch);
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
    Ok(())
}

/// Derivative of samples `x` (interval `dt`) at `i`: central difference inside, one-sided at
/// the ends. Needs at least two samples.
fn finite_difference(x: &[f64], i: usize, dt: f64) -> f64 {
    if i == 0 {
        (x[1] - x[0]) / dt
    } else if i + 1 == x.len() {
        (x[i] - x[i - 1]) / dt
    } else {
        (x[i + 1] - x[i - 1]) / (2.0 * dt)
    }
}

/// Heading of each sample: the direction of the velocity through the water (velocity less
/// `current`), low-passed (τ = 1.5 s) from the first sample's, plus a low-passed 0.3° wobble.
fn headings(vel_mps: &[[f64; 3]], current: [f64; 2], dt: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut ou_yaw = Ou { x: 0.0, tau: 4.0 };
    let mut heading = Vec::with_capacity(vel_mps.len());
    let mut psi = 0.0;
    let mut wobble = 0.0;
    for (i, v) in vel_mps.iter().enumerate() {
        let target = (v[1] - current[1]).atan2(v[0] - current[0]);
        if i == 0 {
            psi = target;
        } else {
            psi += wrap_pi(target - psi) * dt / 1.5;
        }
        wobble += (0.3f64.to_radians() * ou_yaw.step(rng, dt) - wobble) * dt / 2.0;
        heading.push(psi + wobble);
    }
    heading
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::TerrainModel;
    use rand::SeedableRng;
    use seachange_core::grid::GridSpec;

    #[test]
    fn finite_differences_are_one_sided_at_the_ends() {
        let x = [0.0, 1.0, 4.0, 9.0];
        assert_eq!(finite_difference(&x, 0, 0.5), 2.0);
        assert_eq!(finite_difference(&x, 1, 0.5), 4.0);
        assert_eq!(finite_difference(&x, 2, 0.5), 8.0);
        assert_eq!(finite_difference(&x, 3, 0.5), 10.0);
    }

    #[test]
    fn sines_and_sway_are_trim_plus_the_sum() {
        let v = vec![(2.0, 1.0, 0.0), (1.0, 0.0, std::f64::consts::FRAC_PI_2)];
        assert!((sum_of_sines(&v, std::f64::consts::FRAC_PI_2) - 3.0).abs() < 1e-15);
        let sway = Sway {
            roll: v.clone(),
            pitch: Vec::new(),
        };
        let (r, p) = sway.at(0.0);
        assert!((r - (0.3f64.to_radians() + 1.0)).abs() < 1e-15);
        assert_eq!(p, 1.5f64.to_radians());
        // Drawn periods lie in their ranges; the draws are deterministic in the seed.
        let a = Sway::draw(&mut ChaCha8Rng::seed_from_u64(5));
        let b = Sway::draw(&mut ChaCha8Rng::seed_from_u64(5));
        assert_eq!((a.roll.clone(), a.pitch.clone()), (b.roll, b.pitch));
        let period = |w: f64| std::f64::consts::TAU / w;
        assert!((7.0..12.0).contains(&period(a.roll[0].1)));
        assert!((20.0..40.0).contains(&period(a.pitch[1].1)));
        assert_eq!(a.pitch[2].0, 0.3f64.to_radians());
    }

    #[test]
    fn water_current_points_toward_its_direction() {
        let mut env = Scenario::builtin("demo").unwrap().environment;
        env.current_mps = 0.2;
        env.current_toward_deg = 90.0;
        let c = water_current(&env);
        assert!(c[0].abs() < 1e-15 && (c[1] - 0.2).abs() < 1e-15);
    }

    #[test]
    fn seafloor_below_averages_the_finite_samples_of_a_cross() {
        let spec = GridSpec::covering(0.0, 0.0, 10.0, 10.0, 0.5);
        let data = (0..spec.len())
            .map(|i| 40.0 + (i / spec.cols) as f64 * 0.5) // depth grows 1 m per metre north
            .collect();
        let terrain = Terrain {
            grid: seachange_core::grid::Grid { spec, data },
        };
        let d = seafloor_below(&terrain, 5.0, 5.0).unwrap();
        assert!((d - terrain.depth(5.0, 5.0)).abs() < 1e-12, "{d}");
        // At the south edge the southern neighbour is off the raster: four samples remain.
        let edge = seafloor_below(&terrain, 0.5, 5.0).unwrap();
        let four = (terrain.depth(0.5, 5.0) * 3.0 + terrain.depth(1.5, 5.0)) / 4.0;
        assert!((edge - four).abs() < 1e-9, "{edge} vs {four}");
        assert_eq!(seafloor_below(&terrain, -5.0, -5.0), None);
    }

    #[test]
    fn headings_follow_the_velocity_through_the_water() {
        // Moving north at 0.5 m/s in a 0.5 m/s westward current: through the water it moves
        // north-east, so it points 45° (the crab), within the 0.3° wobble.
        let vel = vec![[0.5, 0.0, 0.0]; 200];
        let h = headings(&vel, [0.0, -0.5], 0.02, &mut ChaCha8Rng::seed_from_u64(2));
        assert_eq!(h.len(), 200);
        for v in &h {
            assert!(
                (v - std::f64::consts::FRAC_PI_4).abs() < 1f64.to_radians(),
                "{v}"
            );
        }
        assert!(h.windows(2).any(|w| w[0] != w[1]), "the wobble moves");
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
