//! Navigation sensors and environment records, generated from the true trajectory.
//!
//! With R = world_from_body(roll, pitch, heading) (ZYX), ω = E(roll, pitch)·(roll̇, pitcḣ,
//! headinġ) the body angular velocity, and for each sensor its lever arm r and
//! body_from_sensor mount M:
//!
//! * attitude: (roll + n_rp, pitch + n_rp, heading + b_ψ + n_ψ), n ~ N(0, σ) from `[noise]`,
//!   b_ψ the constant heading bias (truth only).
//! * DVL: v_dvl = Mᵀ (Rᵀ ṗ + ω × r_dvl); measured (1 + k) · Rz(δ) · v_dvl + N(0, σ_dvl²I) with k
//!   the scale error and δ the yaw misalignment; bottom-lock dropout episodes arrive as a
//!   Poisson process and last a uniform time; no lock ⇒ NaN velocities.
//! * depth: absolute pressure at the sensor, p = p_TEOS10(z = −(d_sensor + tide)) +
//!   p_atm/100 + b_p + n_p with d_sensor = d + (R r_depth)_z, the sea pressure from the exact inverse of
//!   `gsw::conversions::z_from_p` (Newton on it, so the navigation's z_from_p recovers the
//!   depth to < 1e-9 m), b_p the per-session bias and n_p ~ N(0, (σ_depth · ∂p/∂z)²).
//! * USBL: the transponder position p + R r_usbl plus N(0, σ_usbl²) on north, east and depth;
//!   a fraction of fixes are outliers with an extra N(0, σ_out²) horizontal error; written as
//!   WGS84 through the exact local frame.
//! * LBL: each cycle, one slant range per beacon from the transducer p + R r_lbl to the true
//!   beacon, + N(0, σ_lbl²); a fraction are multipath outliers, too long by U(2, 20) m.
//! * tide h(t) = Σ A cos(2π t / T − φ); barometer p_atm(t) = B + A_b sin(2π t / T_b + 0.7).

use crate::error::SimError;
use crate::scenario::{EnvironmentSpec, Scenario};
use crate::trajectory::TruthTrajectory;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use seachange_core::frames::{
    euler_rates_to_body_omega, rot_z, rotation_from_rpy, rotation_from_rpy_deg, wrap_360_deg,
};
use seachange_core::geodesy::LocalFrame;
use seachange_survey::{Attitude, Barometer, Depth, Dvl, Lbl, Noise, SensorMount, Tide, Usbl};
use serde::{Deserialize, Serialize};

/// Sea-surface height above the vertical datum at UNIX time `t`, m.
pub fn tide_m(env: &EnvironmentSpec, t: f64) -> f64 {
    env.tide
        .iter()
        .map(|c| {
            c.amplitude_m
                * (std::f64::consts::TAU * t / (c.period_h * 3600.0) - c.phase_deg.to_radians())
                    .cos()
        })
        .sum()
}

/// Atmospheric pressure at the sea surface at UNIX time `t`, hPa.
pub fn barometer_hpa(env: &EnvironmentSpec, t: f64) -> f64 {
    env.barometer_hpa
        + env.barometer_amplitude_hpa
            * (std::f64::consts::TAU * t / (env.barometer_period_h.max(1e-3) * 3600.0) + 0.7).sin()
}

/// Sea pressure (dbar) at height `z_m` (negative below the sea surface): the exact inverse of
/// `gsw::conversions::z_from_p(p, lat, 0, 0)`.
pub fn sea_pressure_dbar(z_m: f64, lat_deg: f64) -> Result<f64, SimError> {
    let mut p = gsw::conversions::p_from_z(z_m, lat_deg, None, None).map_err(|e| {
        SimError::sim(
            "",
            format!("TEOS-10 p_from_z({z_m}, {lat_deg}) failed: {e:?}"),
        )
    })?;
    for _ in 0..4 {
        let z = gsw::conversions::z_from_p(p, lat_deg, 0.0, 0.0);
        let dz = (gsw::conversions::z_from_p(p + 0.01, lat_deg, 0.0, 0.0)
            - gsw::conversions::z_from_p(p - 0.01, lat_deg, 0.0, 0.0))
            / 0.02;
        if !(dz.abs() > 0.0) {
            break;
        }
        p -= (z - z_m) / dz;
    }
    Ok(p)
}

/// Deliberate errors and counts of injected faults of one session (written to truth).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Biases {
    /// Constant heading bias: measured − true, degrees (not in session.toml).
    pub heading_bias_deg: f64,
    /// DVL scale error k: measured = (1 + k) · true (σ in session.toml `noise.dvl_scale`).
    pub dvl_scale_error: f64,
    /// DVL yaw misalignment, degrees (not in session.toml).
    pub dvl_misalignment_deg: f64,
    /// Depth-sensor bias expressed in metres: positive reads deeper (not in session.toml).
    pub depth_bias_m: f64,
    /// The same bias in dbar as added to the pressure.
    pub pressure_bias_dbar: f64,
    /// Constant USBL bias of the session, NED m (added to every fix; not in session.toml).
    #[serde(default)]
    pub usbl_bias_ned_m: [f64; 3],
    /// Bottom-lock dropout episodes.
    pub dvl_dropouts: u64,
    /// DVL samples without bottom lock.
    pub dvl_samples_unlocked: u64,
    /// USBL outlier fixes.
    pub usbl_outliers: u64,
    /// LBL multipath outliers.
    pub lbl_outliers: u64,
    /// Multibeam spikes.
    pub range_spikes: u64,
}

impl Biases {
    /// The rotation of the session's dead-reckoned map against truth that terrain cannot
    /// observe, rad: the heading bias plus the DVL yaw misalignment (both turn the DR track;
    /// `seachange_slam::link_truth` explains why registered links share it).
    pub fn dr_frame_rotation_rad(&self) -> f64 {
        (self.heading_bias_deg + self.dvl_misalignment_deg).to_radians()
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

fn times(t0: f64, t1: f64, rate_hz: f64) -> Vec<f64> {
    let n = ((t1 - t0) * rate_hz).floor().max(0.0) as usize;
    (0..=n).map(|k| t0 + k as f64 / rate_hz).collect()
}

fn lever_world(
    tr: &TruthTrajectory,
    t: f64,
    m: &SensorMount,
) -> ([f64; 3], nalgebra::Matrix3<f64>) {
    let s = tr.state(t);
    let r = rotation_from_rpy(s.rpy_rad[0], s.rpy_rad[1], s.rpy_rad[2]);
    let l = r * Vector3::from(m.lever_arm_m);
    ([s.pos_m[0] + l.x, s.pos_m[1] + l.y, s.pos_m[2] + l.z], r)
}

/// Attitude at `attitude_hz`.
pub fn attitude(
    tr: &TruthTrajectory,
    rate_hz: f64,
    noise: &Noise,
    heading_bias_deg: f64,
    rng: &mut ChaCha8Rng,
) -> Attitude {
    let mut a = Attitude::default();
    for t in times(tr.start_time_s, tr.end_time_s(), rate_hz) {
        let s = tr.state(t);
        a.time_s.push(t);
        a.roll_deg
            .push(s.rpy_rad[0].to_degrees() + noise.roll_pitch_deg * normal(rng));
        a.pitch_deg
            .push(s.rpy_rad[1].to_degrees() + noise.roll_pitch_deg * normal(rng));
        a.heading_deg.push(wrap_360_deg(
            s.rpy_rad[2].to_degrees() + heading_bias_deg + noise.heading_deg * normal(rng),
        ));
    }
    a
}

/// True DVL-frame velocity at `t`: Mᵀ (Rᵀ ṗ + ω × r).
pub fn dvl_true_velocity(tr: &TruthTrajectory, t: f64, mount: &SensorMount) -> Vector3<f64> {
    let s = tr.state(t);
    let r = rotation_from_rpy(s.rpy_rad[0], s.rpy_rad[1], s.rpy_rad[2]);
    let omega = euler_rates_to_body_omega(s.rpy_rad[0], s.rpy_rad[1]) * Vector3::from(s.rates_rps);
    let v_body =
        r.transpose() * Vector3::from(s.vel_mps) + omega.cross(&Vector3::from(mount.lever_arm_m));
    rotation_from_rpy_deg(mount.mount_rpy_deg).transpose() * v_body
}

/// DVL settings for [`dvl`].
#[derive(Debug, Clone, Copy)]
pub struct DvlErrors {
    /// Scale error k.
    pub scale: f64,
    /// Yaw misalignment, degrees.
    pub misalignment_deg: f64,
    /// Dropout episodes per hour.
    pub dropouts_per_hour: f64,
    /// Dropout duration range, s.
    pub dropout_s: [f64; 2],
}

/// DVL at `rate_hz`; returns the series and (episodes, unlocked samples).
pub fn dvl(
    tr: &TruthTrajectory,
    rate_hz: f64,
    mount: &SensorMount,
    noise: &Noise,
    err: &DvlErrors,
    rng: &mut ChaCha8Rng,
) -> (Dvl, u64, u64) {
    let mut d = Dvl::default();
    let mis = rot_z(err.misalignment_deg.to_radians());
    let p_start = err.dropouts_per_hour / 3600.0 / rate_hz;
    let mut locked_until = f64::NEG_INFINITY;
    let (mut episodes, mut unlocked) = (0u64, 0u64);
    for t in times(tr.start_time_s, tr.end_time_s(), rate_hz) {
        if t >= locked_until && rng.gen_bool(p_start.clamp(0.0, 1.0)) {
            let lo = err.dropout_s[0].max(0.0);
            let hi = err.dropout_s[1].max(lo + 1e-6);
            locked_until = t + rng.gen_range(lo..hi);
            episodes += 1;
        }
        d.time_s.push(t);
        if t < locked_until {
            unlocked += 1;
            d.vx_mps.push(f64::NAN);
            d.vy_mps.push(f64::NAN);
            d.vz_mps.push(f64::NAN);
            d.bottom_lock.push(false);
            continue;
        }
        let v = mis * dvl_true_velocity(tr, t, mount) * (1.0 + err.scale);
        d.vx_mps.push(v.x + noise.dvl_mps * normal(rng));
        d.vy_mps.push(v.y + noise.dvl_mps * normal(rng));
        d.vz_mps.push(v.z + noise.dvl_mps * normal(rng));
        d.bottom_lock.push(true);
    }
    (d, episodes, unlocked)
}

/// Depth-sensor pressure at `rate_hz`.
#[allow(clippy::too_many_arguments)]
pub fn depth(
    tr: &TruthTrajectory,
    rate_hz: f64,
    mount: &SensorMount,
    noise: &Noise,
    env: &EnvironmentSpec,
    lat_deg: f64,
    bias_m: f64,
    rng: &mut ChaCha8Rng,
) -> Result<(Depth, f64), SimError> {
    let mut out = Depth::default();
    let mut bias_dbar = 0.0;
    for (k, t) in times(tr.start_time_s, tr.end_time_s(), rate_hz)
        .into_iter()
        .enumerate()
    {
        let (p, _) = lever_world(tr, t, mount);
        let z_surface = p[2] + tide_m(env, t);
        let sea = sea_pressure_dbar(-z_surface, lat_deg)?;
        let grad = sea_pressure_dbar(-(z_surface + 0.5), lat_deg)?
            - sea_pressure_dbar(-(z_surface - 0.5), lat_deg)?;
        if k == 0 {
            bias_dbar = bias_m * grad;
        }
        out.time_s.push(t);
        out.pressure_dbar.push(
            sea + barometer_hpa(env, t) / 100.0 + bias_dbar + noise.depth_m * grad * normal(rng),
        );
    }
    Ok((out, bias_dbar))
}

/// The USBL's unmodelled errors: a constant bias and outliers.
#[derive(Debug, Clone, Copy)]
pub struct UsblErrors {
    /// Constant bias added to every fix, NED m.
    pub bias_ned_m: [f64; 3],
    /// Fraction of fixes that are outliers.
    pub outlier_fraction: f64,
    /// σ of an outlier's extra horizontal error, m.
    pub outlier_m: f64,
}

/// USBL fixes at `rate_hz`; returns the series and the outlier count.
pub fn usbl(
    tr: &TruthTrajectory,
    rate_hz: f64,
    mount: &SensorMount,
    noise: &Noise,
    frame: &LocalFrame,
    errs: &UsblErrors,
    rng: &mut ChaCha8Rng,
) -> (Usbl, u64) {
    let (outlier_fraction, outlier_m, b) = (errs.outlier_fraction, errs.outlier_m, errs.bias_ned_m);
    let mut u = Usbl::default();
    let mut outliers = 0;
    for t in times(tr.start_time_s, tr.end_time_s(), rate_hz) {
        let (p, _) = lever_world(tr, t, mount);
        let mut n = p[0] + b[0] + noise.usbl_m * normal(rng);
        let mut e = p[1] + b[1] + noise.usbl_m * normal(rng);
        let d = p[2] + b[2] + noise.usbl_m * normal(rng);
        if rng.gen_bool(outlier_fraction.clamp(0.0, 1.0)) {
            n += outlier_m * normal(rng);
            e += outlier_m * normal(rng);
            outliers += 1;
        }
        let g = frame.to_geodetic([n, e, d]);
        u.time_s.push(t);
        u.lat_deg.push(g[0]);
        u.lon_deg.push(g[1]);
        u.depth_m.push(g[2]);
    }
    (u, outliers)
}

/// LBL ranges at `rate_hz` to `beacons` ((id, [n, e, d]) sorted by id); returns ranges and outliers.
pub fn lbl(
    tr: &TruthTrajectory,
    rate_hz: f64,
    mount: &SensorMount,
    noise: &Noise,
    beacons: &[(String, [f64; 3])],
    outlier_fraction: f64,
    rng: &mut ChaCha8Rng,
) -> (Lbl, u64) {
    let mut l = Lbl {
        beacon_ids: beacons.iter().map(|(id, _)| id.clone()).collect(),
        ..Default::default()
    };
    let mut outliers = 0;
    for t in times(tr.start_time_s, tr.end_time_s(), rate_hz) {
        let (p, _) = lever_world(tr, t, mount);
        for (i, (_, b)) in beacons.iter().enumerate() {
            let r = ((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2) + (p[2] - b[2]).powi(2)).sqrt();
            let mut m = r + noise.lbl_m * normal(rng);
            if rng.gen_bool(outlier_fraction.clamp(0.0, 1.0)) {
                m += rng.gen_range(2.0..20.0);
                outliers += 1;
            }
            l.time_s.push(t);
            l.beacon.push(i as u32);
            l.range_m.push(m);
        }
    }
    (l, outliers)
}

/// Tide and barometer records covering [t0 − 10 min, t1 + 10 min] at `rate_hz`.
pub fn environment(env: &EnvironmentSpec, t0: f64, t1: f64, rate_hz: f64) -> (Tide, Barometer) {
    let ts = times(t0 - 600.0, t1 + 600.0 + 1.0 / rate_hz, rate_hz);
    let tide = Tide {
        height_m: ts.iter().map(|&t| tide_m(env, t)).collect(),
        time_s: ts.clone(),
    };
    let baro = Barometer {
        pressure_hpa: ts.iter().map(|&t| barometer_hpa(env, t)).collect(),
        time_s: ts,
    };
    (tide, baro)
}

/// Seeded beacon truth and the given (surveyed, erroneous) positions, sorted by id:
/// (id, true [n, e, d], given [n, e, d]).
pub fn beacons(
    scenario: &Scenario,
    seafloor: &dyn Fn(f64, f64) -> f64,
) -> Vec<(String, [f64; 3], [f64; 3])> {
    use rand::SeedableRng;
    let err = scenario.sensors.errors.beacon_position_error_m;
    let mut out: Vec<(String, [f64; 3], [f64; 3])> = scenario
        .beacons
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let mut rng = ChaCha8Rng::seed_from_u64(scenario.site.terrain_seed ^ 0xBEAC_0000);
            rng.set_stream(i as u64);
            let d = seafloor(b.north_m, b.east_m) - b.height_m;
            let t = [b.north_m, b.east_m, d];
            let g = [
                t[0] + err * normal(&mut rng),
                t[1] + err * normal(&mut rng),
                t[2] + err / 3.0 * normal(&mut rng),
            ];
            (b.id.clone(), t, g)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_inverts_gsw_exactly() {
        for z in [-1.0, -300.0, -1300.0, -1301.7, -4000.0] {
            let p = sea_pressure_dbar(z, 27.5).unwrap();
            let back = gsw::conversions::z_from_p(p, 27.5, 0.0, 0.0);
            assert!((back - z).abs() < 1e-9, "{z}: {back}");
        }
        // ~1 dbar per metre at 1300 m.
        let g =
            sea_pressure_dbar(-1301.0, 27.5).unwrap() - sea_pressure_dbar(-1300.0, 27.5).unwrap();
        assert!(g > 1.0 && g < 1.03, "{g}");
    }

    #[test]
    fn tide_and_barometer_ranges() {
        let env = EnvironmentSpec::default();
        let (mut lo, mut hi, mut blo, mut bhi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for k in 0..(48 * 60) {
            let t = 1.7e9 + k as f64 * 60.0;
            let h = tide_m(&env, t);
            let b = barometer_hpa(&env, t);
            lo = lo.min(h);
            hi = hi.max(h);
            blo = blo.min(b);
            bhi = bhi.max(b);
        }
        assert!(hi - lo > 0.3 && hi - lo < 1.2, "tide range {}", hi - lo);
        assert!(
            bhi - blo > 2.0 && bhi - blo < 10.0,
            "baro range {}",
            bhi - blo
        );
    }
}
