//! A small synthetic survey generator (lawnmower with turns, crab, attitude motion, the sensor
//! errors of the bundle contract) with ground truth — for tests and benchmarks of navigation,
//! independent of the project's simulator.
//!
//! The track is a lawnmower: lines of `line_length_m` north and back, joined by half circles of
//! radius `line_spacing_m / 2`, at `speed_mps`, with a slow crab (3° at 200 s), roll (1.5° at
//! 8 s), pitch (1° at 11 s, 0.5° offset) and a 0.5-m depth oscillation (300 s). Each sensor
//! samples the true state at its rate with a phase, adds its white noise (and, for DVL, heading
//! and depth, the configured systematic errors), USBL and LBL with a fraction of outliers. The
//! random draws happen in a fixed order (attitude, DVL, depth, USBL, beacons, LBL), so a seed
//! gives one bundle.

use crate::Vec12;
use nalgebra::Vector3;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seachange_core::frames::{
    euler_rates_to_body_omega, rotation_from_rpy, rotation_from_rpy_deg, wrap_360_deg,
};
use seachange_core::geodesy::LocalFrame;
use seachange_survey::{
    Attitude, Barometer, BeaconSpec, Bundle, Depth, Dvl, Lbl, LblSection, Noise, Pings, Sensors,
    SessionMeta, SonarInfo, Tide, Usbl,
};

/// Generator settings.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    /// Dive length, s.
    pub duration_s: f64,
    /// Speed along track, m/s.
    pub speed_mps: f64,
    /// Survey line length, m.
    pub line_length_m: f64,
    /// Line spacing, m (turn radius is half of it).
    pub line_spacing_m: f64,
    /// Mean depth, m.
    pub depth_m: f64,
    /// Sensor noise (1-σ).
    pub noise: Noise,
    /// Constant heading bias, degrees.
    pub heading_bias_deg: f64,
    /// DVL scale error (fraction).
    pub dvl_scale_error: f64,
    /// DVL yaw misalignment, degrees.
    pub dvl_misalignment_deg: f64,
    /// Constant pressure-sensor bias, m of water.
    pub depth_bias_m: f64,
    /// Fraction of USBL fixes that are outliers.
    pub usbl_outlier_fraction: f64,
    /// Fraction of LBL ranges that are outliers.
    pub lbl_outlier_fraction: f64,
    /// 1-σ error of the given LBL beacon positions, m.
    pub beacon_error_m: f64,
    /// Bottom-lock dropouts: (start offset, length) in s.
    pub dropouts_s: Vec<(f64, f64)>,
    /// Rates, Hz: attitude, DVL, depth, USBL, LBL, pings.
    pub rates_hz: [f64; 6],
    /// Site origin (lat, lon) in degrees.
    pub origin_deg: (f64, f64),
    /// Start of the track in the site frame (north, east), m.
    pub start_ne_m: [f64; 2],
    /// Seed.
    pub seed: u64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            duration_s: 600.0,
            speed_mps: 0.15,
            line_length_m: 30.0,
            line_spacing_m: 2.0,
            depth_m: 1300.0,
            // The synthetic USBL has white noise only, and says so.
            noise: Noise {
                usbl_bias_m: Some(0.0),
                ..Noise::default()
            },
            heading_bias_deg: 0.05,
            dvl_scale_error: 0.002,
            dvl_misalignment_deg: 0.05,
            depth_bias_m: 0.04,
            usbl_outlier_fraction: 0.05,
            lbl_outlier_fraction: 0.02,
            beacon_error_m: 1.0,
            dropouts_s: vec![(200.0, 15.0)],
            rates_hz: [10.0, 5.0, 2.0, 0.1, 1.0, 5.0],
            origin_deg: (27.52, -93.47),
            start_ne_m: [-10.0, -5.0],
            seed: 1,
        }
    }
}

/// Ground truth of a synthetic dive.
#[derive(Debug, Clone)]
pub struct SynthTruth {
    /// Ping times, s.
    pub time_s: Vec<f64>,
    /// True state at the ping times.
    pub state: Vec<[f64; 12]>,
    /// True beacon positions (site frame), m.
    pub beacons_ned_m: Vec<[f64; 3]>,
    /// Distance travelled, m.
    pub distance_m: f64,
}

/// Start time of synthetic dives (UTC s).
pub const T_START: f64 = 1_700_000_000.0;

/// The true pose (position, rpy in rad) at dive time `tau` (s from the start).
fn pose(c: &SynthConfig, tau: f64) -> ([f64; 3], [f64; 3]) {
    let r = 0.5 * c.line_spacing_m;
    let l = c.line_length_m;
    let per = l + std::f64::consts::PI * r;
    let s = c.speed_mps * tau;
    let k = (s / per).floor();
    let sp = s - k * per;
    let even = (k as i64) % 2 == 0;
    let e0 = k * c.line_spacing_m;
    let (n, e, track) = if sp < l {
        if even {
            (sp, e0, 0.0)
        } else {
            (l - sp, e0, std::f64::consts::PI)
        }
    } else {
        let ph = (sp - l) / r;
        if even {
            (l + r * ph.sin(), e0 + r - r * ph.cos(), ph)
        } else {
            (
                -r * ph.sin(),
                e0 + r - r * ph.cos(),
                std::f64::consts::PI - ph,
            )
        }
    };
    let two_pi = 2.0 * std::f64::consts::PI;
    let crab = 3f64.to_radians() * (two_pi * tau / 200.0).sin();
    let roll = 1.5f64.to_radians() * (two_pi * tau / 8.0).sin();
    let pitch = 1.0f64.to_radians() * (two_pi * tau / 11.0).sin() + 0.5f64.to_radians();
    let d = c.depth_m + 0.5 * (two_pi * tau / 300.0).sin();
    (
        [n + c.start_ne_m[0], e + c.start_ne_m[1], d],
        [roll, pitch, track + crab],
    )
}

/// The full 12-D true state (rates by central differences of the smooth pose).
pub fn true_state(c: &SynthConfig, tau: f64) -> [f64; 12] {
    let h = 1e-4;
    let (p, a) = pose(c, tau);
    let (pa, aa) = pose(c, tau - h);
    let (pb, ab) = pose(c, tau + h);
    let mut x = [0.0; 12];
    for i in 0..3 {
        x[i] = p[i];
        x[3 + i] = a[i];
        x[6 + i] = (pb[i] - pa[i]) / (2.0 * h);
        x[9 + i] = seachange_core::frames::wrap_pi(ab[i] - aa[i]) / (2.0 * h);
    }
    x[5] = seachange_core::frames::wrap_pi(x[5]);
    x
}

fn times(rate_hz: f64, duration_s: f64, phase: f64) -> Vec<f64> {
    let n = (duration_s * rate_hz).floor() as usize;
    (0..=n)
        .map(|i| (i as f64 + phase) / rate_hz)
        .filter(|t| *t <= duration_s)
        .collect()
}

fn gauss(rng: &mut ChaCha8Rng, s: f64) -> f64 {
    match Normal::new(0.0, s.max(0.0)) {
        Ok(n) => n.sample(rng),
        Err(_) => 0.0,
    }
}

/// Generate a bundle and its truth.
pub fn generate(c: &SynthConfig) -> (Bundle, SynthTruth) {
    let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
    let frame = LocalFrame::new(c.origin_deg.0, c.origin_deg.1);
    let sensors = Sensors::example_rov();
    let attitude = attitude_series(c, &mut rng);
    let dvl = dvl_series(c, &sensors, &mut rng);
    let depth = depth_series(c, &sensors, &mut rng);
    let usbl = usbl_series(c, &sensors, &frame, &mut rng);
    let beacons = beacon_positions(c);
    let specs = beacon_specs(c, &frame, &beacons, &mut rng);
    let lbl = lbl_series(c, &sensors, &beacons, &mut rng);
    let (tide, baro) = environment(c);
    let (pings, truth) = pings_and_truth(c, &beacons);
    let meta = SessionMeta {
        name: format!("synth-{}", c.seed),
        vehicle: Some("synthetic".into()),
        sensors,
        sonar: SonarInfo::default(),
        noise: c.noise,
        lbl: LblSection { beacons: specs },
    };
    let bundle = Bundle {
        meta,
        attitude,
        dvl,
        depth,
        usbl: Some(usbl),
        lbl: Some(lbl),
        pings,
        tide: Some(tide),
        barometer: Some(baro),
        ctd: None,
        warnings: Vec::new(),
    };
    (bundle, truth)
}

/// Tide height at `t` (UTC s), m: a 12.42-h wave of 0.3 m around 0.05 m.
fn tide_at(t: f64) -> f64 {
    let t0 = T_START;
    0.3 * (2.0 * std::f64::consts::PI * (t - t0) / 44_712.0).sin() + 0.05
}

/// Atmospheric pressure at `t` (UTC s), hPa.
fn baro_at(t: f64) -> f64 {
    let t0 = T_START;
    1009.0 + 2.5 * (2.0 * std::f64::consts::PI * (t - t0) / 20_000.0).cos()
}

/// Roll, pitch and (biased) heading with white noise.
fn attitude_series(c: &SynthConfig, rng: &mut ChaCha8Rng) -> Attitude {
    let nz = c.noise;
    let t0 = T_START;
    let mut att = Attitude::default();
    for tau in times(c.rates_hz[0], c.duration_s, 0.0) {
        let x = true_state(c, tau);
        att.time_s.push(t0 + tau);
        att.roll_deg
            .push(x[3].to_degrees() + gauss(rng, nz.roll_pitch_deg));
        att.pitch_deg
            .push(x[4].to_degrees() + gauss(rng, nz.roll_pitch_deg));
        att.heading_deg.push(wrap_360_deg(
            x[5].to_degrees() + c.heading_bias_deg + gauss(rng, nz.heading_deg),
        ));
    }
    att
}

/// DVL-frame velocities (mount, misalignment, scale error, lever-arm rotation term, white
/// noise); NaN without bottom lock in the dropouts.
fn dvl_series(c: &SynthConfig, sensors: &Sensors, rng: &mut ChaCha8Rng) -> Dvl {
    let nz = c.noise;
    let t0 = T_START;
    let m = rotation_from_rpy_deg(sensors.dvl.mount_rpy_deg);
    let mis = rotation_from_rpy(0.0, 0.0, c.dvl_misalignment_deg.to_radians());
    let lever = Vector3::from(sensors.dvl.lever_arm_m);
    let mut dvl = Dvl::default();
    for tau in times(c.rates_hz[1], c.duration_s, 0.25) {
        let x = true_state(c, tau);
        let r = rotation_from_rpy(x[3], x[4], x[5]);
        let w = euler_rates_to_body_omega(x[3], x[4]) * Vector3::new(x[9], x[10], x[11]);
        let v = m.transpose() * (r.transpose() * Vector3::new(x[6], x[7], x[8]) + w.cross(&lever));
        let v = mis * v * (1.0 + c.dvl_scale_error);
        let lock = !c.dropouts_s.iter().any(|(s, l)| tau >= *s && tau < s + l);
        dvl.time_s.push(t0 + tau);
        if lock {
            dvl.vx_mps.push(v.x + gauss(rng, nz.dvl_mps));
            dvl.vy_mps.push(v.y + gauss(rng, nz.dvl_mps));
            dvl.vz_mps.push(v.z + gauss(rng, nz.dvl_mps));
        } else {
            dvl.vx_mps.push(f64::NAN);
            dvl.vy_mps.push(f64::NAN);
            dvl.vz_mps.push(f64::NAN);
        }
        dvl.bottom_lock.push(lock);
    }
    dvl
}

/// Absolute pressure of the depth sensor (lever arm, bias, noise, tide and atmosphere).
fn depth_series(c: &SynthConfig, sensors: &Sensors, rng: &mut ChaCha8Rng) -> Depth {
    let nz = c.noise;
    let t0 = T_START;
    let r_dep = Vector3::from(sensors.depth.lever_arm_m);
    let mut depth = Depth::default();
    for tau in times(c.rates_hz[2], c.duration_s, 0.1) {
        let x = true_state(c, tau);
        let t = t0 + tau;
        let r = rotation_from_rpy(x[3], x[4], x[5]);
        let d_sensor = x[2] + (r * r_dep).z + c.depth_bias_m + gauss(rng, nz.depth_m);
        let below_surface = d_sensor + tide_at(t);
        let p_sea = gsw::conversions::p_from_z(-below_surface, c.origin_deg.0, None, None)
            .unwrap_or(f64::NAN);
        depth.time_s.push(t);
        depth.pressure_dbar.push(p_sea + baro_at(t) * 0.01);
    }
    depth
}

/// USBL transponder positions (geodetic) with white noise, 8-σ horizontal outliers.
fn usbl_series(
    c: &SynthConfig,
    sensors: &Sensors,
    frame: &LocalFrame,
    rng: &mut ChaCha8Rng,
) -> Usbl {
    let nz = c.noise;
    let t0 = T_START;
    let r_us = Vector3::from(sensors.usbl.lever_arm_m);
    let mut usbl = Usbl::default();
    for tau in times(c.rates_hz[3], c.duration_s, 0.3) {
        let x = true_state(c, tau);
        let r = rotation_from_rpy(x[3], x[4], x[5]);
        let q = Vector3::new(x[0], x[1], x[2]) + r * r_us;
        let out = rng.r#gen::<f64>() < c.usbl_outlier_fraction;
        let s = if out { 8.0 * nz.usbl_m } else { nz.usbl_m };
        let ned = [
            q.x + gauss(rng, s),
            q.y + gauss(rng, s),
            q.z + gauss(rng, nz.usbl_m),
        ];
        let g = frame.to_geodetic(ned);
        usbl.time_s.push(t0 + tau);
        usbl.lat_deg.push(g[0]);
        usbl.lon_deg.push(g[1]);
        usbl.depth_m.push(g[2]);
    }
    usbl
}

/// Ids of the three LBL beacons.
const BEACON_IDS: [&str; 3] = ["A", "B", "C"];

/// True positions of the three LBL beacons around the site (site frame), m.
fn beacon_positions(c: &SynthConfig) -> [[f64; 3]; 3] {
    [
        [-20.0, -20.0, c.depth_m + 5.0],
        [40.0, -10.0, c.depth_m + 4.0],
        [5.0, 45.0, c.depth_m + 6.0],
    ]
}

/// The beacons as given in session.toml: true positions perturbed by `beacon_error_m`.
fn beacon_specs(
    c: &SynthConfig,
    frame: &LocalFrame,
    beacons: &[[f64; 3]; 3],
    rng: &mut ChaCha8Rng,
) -> Vec<BeaconSpec> {
    let mut specs = Vec::new();
    for (b, id) in beacons.iter().zip(BEACON_IDS) {
        let given = [
            b[0] + gauss(rng, c.beacon_error_m),
            b[1] + gauss(rng, c.beacon_error_m),
            b[2] + gauss(rng, c.beacon_error_m),
        ];
        let g = frame.to_geodetic(given);
        specs.push(BeaconSpec {
            id: id.to_string(),
            lat_deg: g[0],
            lon_deg: g[1],
            depth_m: g[2],
            sigma_m: c.beacon_error_m.max(0.01),
            depth_sigma_m: None,
        });
    }
    specs
}

/// LBL ranges to the beacons in turn, white noise and 5–30 m long outliers.
fn lbl_series(
    c: &SynthConfig,
    sensors: &Sensors,
    beacons: &[[f64; 3]; 3],
    rng: &mut ChaCha8Rng,
) -> Lbl {
    let nz = c.noise;
    let t0 = T_START;
    let r_lbl = Vector3::from(sensors.lbl.lever_arm_m);
    let mut lbl = Lbl {
        beacon_ids: BEACON_IDS.iter().map(|s| s.to_string()).collect(),
        ..Lbl::default()
    };
    for (k, tau) in times(c.rates_hz[4], c.duration_s, 0.6)
        .into_iter()
        .enumerate()
    {
        let x = true_state(c, tau);
        let r = rotation_from_rpy(x[3], x[4], x[5]);
        let q = Vector3::new(x[0], x[1], x[2]) + r * r_lbl;
        let b = k % beacons.len();
        let range = (q - Vector3::from(beacons[b])).norm();
        let out = rng.r#gen::<f64>() < c.lbl_outlier_fraction;
        let extra = if out { rng.gen_range(5.0..30.0) } else { 0.0 };
        lbl.time_s.push(t0 + tau);
        lbl.beacon.push(b as u32);
        lbl.range_m.push(range + extra + gauss(rng, nz.lbl_m));
    }
    lbl
}

/// Tide and barometer every minute, to a minute past the dive.
fn environment(c: &SynthConfig) -> (Tide, Barometer) {
    let t0 = T_START;
    let mut tide = Tide::default();
    let mut baro = Barometer::default();
    for tau in times(1.0 / 60.0, c.duration_s + 60.0, 0.0) {
        let t = t0 + tau;
        tide.time_s.push(t);
        tide.height_m.push(tide_at(t));
        baro.time_s.push(t);
        baro.pressure_hpa.push(baro_at(t));
    }
    (tide, baro)
}

/// Ping times (no soundings) and the truth at them.
fn pings_and_truth(c: &SynthConfig, beacons: &[[f64; 3]; 3]) -> (Pings, SynthTruth) {
    let t0 = T_START;
    let mut pings = Pings::default();
    let mut truth = SynthTruth {
        time_s: Vec::new(),
        state: Vec::new(),
        beacons_ned_m: beacons.to_vec(),
        distance_m: 0.0,
    };
    pings.ping_start.push(0);
    for tau in times(c.rates_hz[5], c.duration_s, 0.05) {
        pings.ping_time_s.push(t0 + tau);
        pings.ping_start.push(0);
        truth.time_s.push(t0 + tau);
        truth.state.push(true_state(c, tau));
    }
    truth.distance_m = truth
        .state
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum();
    (pings, truth)
}

/// Convert a truth state into the filter's vector type.
pub fn to_vec(x: &[f64; 12]) -> Vec12 {
    Vec12::from_column_slice(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_keep_the_phase_and_end_at_the_duration() {
        assert_eq!(times(2.0, 2.0, 0.0), [0.0, 0.5, 1.0, 1.5, 2.0]);
        assert_eq!(times(1.0, 2.0, 0.5), [0.5, 1.5]);
        assert!(
            times(0.0, 10.0, 0.0)
                .iter()
                .all(|t| *t == 0.0 || !t.is_finite())
        );
    }

    #[test]
    fn the_track_runs_north_turns_and_comes_back() {
        let c = SynthConfig::default();
        let (p, a) = pose(&c, 0.0);
        assert_eq!([p[0], p[1]], c.start_ne_m);
        assert!(
            (a[2]).abs() < 1e-12,
            "heading north at the start (no crab at 0)"
        );
        // end of the first line, then half a turn later on the next line heading south
        let line_s = c.line_length_m / c.speed_mps;
        let (p, _) = pose(&c, line_s);
        assert!((p[0] - (c.start_ne_m[0] + c.line_length_m)).abs() < 1e-9);
        let turn_s = std::f64::consts::PI * 0.5 * c.line_spacing_m / c.speed_mps;
        let (p, a) = pose(&c, line_s + turn_s + 1.0);
        assert!(
            (p[1] - (c.start_ne_m[1] + c.line_spacing_m)).abs() < 1e-9,
            "{p:?}"
        );
        let crab = 3f64.to_radians();
        assert!((a[2] - std::f64::consts::PI).abs() < crab + 1e-9, "{a:?}");
    }

    #[test]
    fn true_state_rates_are_the_pose_derivatives() {
        let c = SynthConfig::default();
        // on the first line: north velocity is the speed, east velocity zero
        let x = true_state(&c, 50.0);
        assert!(
            (x[6] - c.speed_mps).abs() < 1e-6 && x[7].abs() < 1e-6,
            "{x:?}"
        );
        // the roll rate of a 1.5° · sin(2π τ / 8) roll at τ = 0
        let x = true_state(&c, 0.0);
        let expected = 1.5f64.to_radians() * 2.0 * std::f64::consts::PI / 8.0;
        assert!((x[9] - expected).abs() < 1e-6, "{} vs {expected}", x[9]);
    }

    #[test]
    fn generate_is_reproducible_and_follows_the_rates() {
        let c = SynthConfig {
            duration_s: 60.0,
            dropouts_s: vec![(10.0, 5.0)],
            ..SynthConfig::default()
        };
        let (a, ta) = generate(&c);
        let (b, tb) = generate(&c);
        // (NaN velocities in the dropout: compare the printed form, bit for bit)
        assert!(
            format!("{a:?}") == format!("{b:?}"),
            "same seed, different bundle"
        );
        assert_eq!(ta.state, tb.state);
        assert_eq!(a.attitude.time_s.len(), 601);
        assert_eq!(a.dvl.time_s.len(), 300);
        assert_eq!(a.pings.ping_time_s.len(), ta.time_s.len());
        assert_eq!(a.pings.ping_start.len(), a.pings.ping_time_s.len() + 1);
        // 5 s without bottom lock at 5 Hz, with NaN velocities
        let lost = a.dvl.bottom_lock.iter().filter(|l| !**l).count();
        assert_eq!(lost, 25);
        let nan = a.dvl.vx_mps.iter().filter(|v| v.is_nan()).count();
        assert_eq!(nan, lost);
        assert_eq!(a.lbl.as_ref().map(|l| l.beacon_ids.len()), Some(3));
        assert!(
            (ta.distance_m - c.speed_mps * 60.0).abs() < 0.5,
            "{}",
            ta.distance_m
        );
        let (other, _) = generate(&SynthConfig { seed: 2, ..c });
        assert_ne!(other.attitude.roll_deg, a.attitude.roll_deg);
    }

    #[test]
    fn environment_is_sampled_every_minute_past_the_dive() {
        let c = SynthConfig {
            duration_s: 120.0,
            ..SynthConfig::default()
        };
        let (tide, baro) = environment(&c);
        assert_eq!(tide.time_s.len(), 4);
        assert_eq!(tide.time_s, baro.time_s);
        assert_eq!(tide.height_m[0], 0.05);
        assert_eq!(baro.pressure_hpa[0], 1011.5);
    }
}
