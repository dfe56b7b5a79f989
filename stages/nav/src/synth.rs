//! A small synthetic survey generator (lawnmower with turns, crab, attitude motion, the sensor
//! errors of the bundle contract) with ground truth — for tests and benchmarks of this crate,
//! independent of the project's simulator.

use crate::model::Vec12;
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
    let nz = c.noise;
    let t0 = T_START;
    let tide_at = |t: f64| 0.3 * (2.0 * std::f64::consts::PI * (t - t0) / 44_712.0).sin() + 0.05;
    let baro_at = |t: f64| 1009.0 + 2.5 * (2.0 * std::f64::consts::PI * (t - t0) / 20_000.0).cos();
    // attitude
    let mut att = Attitude::default();
    for tau in times(c.rates_hz[0], c.duration_s, 0.0) {
        let x = true_state(c, tau);
        att.time_s.push(t0 + tau);
        att.roll_deg
            .push(x[3].to_degrees() + gauss(&mut rng, nz.roll_pitch_deg));
        att.pitch_deg
            .push(x[4].to_degrees() + gauss(&mut rng, nz.roll_pitch_deg));
        att.heading_deg.push(wrap_360_deg(
            x[5].to_degrees() + c.heading_bias_deg + gauss(&mut rng, nz.heading_deg),
        ));
    }
    // DVL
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
            dvl.vx_mps.push(v.x + gauss(&mut rng, nz.dvl_mps));
            dvl.vy_mps.push(v.y + gauss(&mut rng, nz.dvl_mps));
            dvl.vz_mps.push(v.z + gauss(&mut rng, nz.dvl_mps));
        } else {
            dvl.vx_mps.push(f64::NAN);
            dvl.vy_mps.push(f64::NAN);
            dvl.vz_mps.push(f64::NAN);
        }
        dvl.bottom_lock.push(lock);
    }
    // depth
    let r_dep = Vector3::from(sensors.depth.lever_arm_m);
    let mut depth = Depth::default();
    for tau in times(c.rates_hz[2], c.duration_s, 0.1) {
        let x = true_state(c, tau);
        let t = t0 + tau;
        let r = rotation_from_rpy(x[3], x[4], x[5]);
        let d_sensor = x[2] + (r * r_dep).z + c.depth_bias_m + gauss(&mut rng, nz.depth_m);
        let below_surface = d_sensor + tide_at(t);
        let p_sea = gsw::conversions::p_from_z(-below_surface, c.origin_deg.0, None, None)
            .unwrap_or(f64::NAN);
        depth.time_s.push(t);
        depth.pressure_dbar.push(p_sea + baro_at(t) * 0.01);
    }
    // USBL
    let r_us = Vector3::from(sensors.usbl.lever_arm_m);
    let mut usbl = Usbl::default();
    for tau in times(c.rates_hz[3], c.duration_s, 0.3) {
        let x = true_state(c, tau);
        let r = rotation_from_rpy(x[3], x[4], x[5]);
        let q = Vector3::new(x[0], x[1], x[2]) + r * r_us;
        let out = rng.r#gen::<f64>() < c.usbl_outlier_fraction;
        let s = if out { 8.0 * nz.usbl_m } else { nz.usbl_m };
        let ned = [
            q.x + gauss(&mut rng, s),
            q.y + gauss(&mut rng, s),
            q.z + gauss(&mut rng, nz.usbl_m),
        ];
        let g = frame.to_geodetic(ned);
        usbl.time_s.push(t0 + tau);
        usbl.lat_deg.push(g[0]);
        usbl.lon_deg.push(g[1]);
        usbl.depth_m.push(g[2]);
    }
    // LBL: three beacons around the site, given positions perturbed.
    let beacons = [
        [-20.0, -20.0, c.depth_m + 5.0],
        [40.0, -10.0, c.depth_m + 4.0],
        [5.0, 45.0, c.depth_m + 6.0],
    ];
    let ids = ["A", "B", "C"];
    let mut specs = Vec::new();
    for (b, id) in beacons.iter().zip(ids) {
        let given = [
            b[0] + gauss(&mut rng, c.beacon_error_m),
            b[1] + gauss(&mut rng, c.beacon_error_m),
            b[2] + gauss(&mut rng, c.beacon_error_m),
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
    let r_lbl = Vector3::from(sensors.lbl.lever_arm_m);
    let mut lbl = Lbl {
        beacon_ids: ids.iter().map(|s| s.to_string()).collect(),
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
        lbl.range_m.push(range + extra + gauss(&mut rng, nz.lbl_m));
    }
    // environment
    let mut tide = Tide::default();
    let mut baro = Barometer::default();
    for tau in times(1.0 / 60.0, c.duration_s + 60.0, 0.0) {
        let t = t0 + tau;
        tide.time_s.push(t);
        tide.height_m.push(tide_at(t));
        baro.time_s.push(t);
        baro.pressure_hpa.push(baro_at(t));
    }
    // pings and truth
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
    let meta = SessionMeta {
        name: format!("synth-{}", c.seed),
        vehicle: Some("synthetic".into()),
        sensors,
        sonar: SonarInfo::default(),
        noise: nz,
        lbl: LblSection { beacons: specs },
    };
    let bundle = Bundle {
        meta,
        attitude: att,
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

/// Convert a truth state into the filter's vector type.
pub fn to_vec(x: &[f64; 12]) -> Vec12 {
    Vec12::from_column_slice(x)
}
