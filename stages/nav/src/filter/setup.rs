//! Sensor geometry and measurement noise from the bundle's metadata, and the process noise
//! from the parameters.
//!
//! A sensor's slowly varying error with correlation time `τ`, sampled every `Δt`, is entered as
//! white noise with its variance inflated by `max(1, 2τ/Δt)` (the equivalent white noise of a
//! first-order Gauss–Markov process). For the DVL that is its scale and heading-bias part
//! (`(σ_scale² + σ_heading²) |v|²`); for LBL the beacon-position error `σ_b²`, capped at the
//! number of ranges to that beacon (a correlated error is at worst constant). The LBL gate uses
//! the uninflated variance.

use crate::NavParams;
use crate::model::ProcessNoise;
use nalgebra::{Matrix3, Vector3};
use seachange_core::frames::rotation_from_rpy_deg;
use seachange_core::geodesy::LocalFrame;
use seachange_survey::{BeaconSpec, Bundle, Lbl, Noise};

/// Sensor geometry and noise used by the measurement models.
#[derive(Debug, Clone)]
pub struct SensorSetup {
    /// body_from_dvl.
    pub body_from_dvl: Matrix3<f64>,
    /// DVL lever arm, m.
    pub lever_dvl_m: Vector3<f64>,
    /// USBL lever arm, m.
    pub lever_usbl_m: Vector3<f64>,
    /// LBL lever arm, m.
    pub lever_lbl_m: Vector3<f64>,
    /// Beacon positions in the site frame (as given), by beacon index; `None` for ids not in
    /// session.toml.
    pub beacons_ned_m: Vec<Option<Vector3<f64>>>,
    /// Attitude noise (roll, pitch, heading) variance, rad².
    pub r_attitude: [f64; 3],
    /// DVL variance per axis, m²/s² (white part).
    pub r_dvl_white: f64,
    /// Coefficient of |v|² in the DVL variance (bias part).
    pub r_dvl_speed2: f64,
    /// Depth variance, m².
    pub r_depth: f64,
    /// USBL variance per axis, m².
    pub r_usbl: f64,
    /// LBL range variance by beacon index, m².
    pub r_lbl: Vec<f64>,
    /// LBL variance used by the gate (range noise + beacon σ², no correlation inflation), m².
    pub r_lbl_gate: Vec<f64>,
    /// Chi-square gates.
    pub gate_usbl: f64,
    /// Chi-square gate, LBL.
    pub gate_lbl: f64,
}

/// The median of `v` (sorted in place); 0 when empty.
pub(super) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The median of the positive intervals between consecutive times.
fn median_interval(t: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if d.is_empty() {
        None
    } else {
        Some(median(&mut d))
    }
}

/// Variance inflation `max(1, 2τ/Δt)` of an error with correlation time `tau` sampled every `dt`.
fn inflation(tau: f64, dt: f64) -> f64 {
    (2.0 * tau / dt.max(1e-6)).max(1.0)
}

/// Build the sensor setup from the bundle's metadata.
pub fn sensor_setup(bundle: &Bundle, frame: &LocalFrame, params: &NavParams) -> SensorSetup {
    let m = &bundle.meta;
    let nz = &m.noise;
    let rp = nz.roll_pitch_deg.to_radians();
    let hd = nz.heading_deg.to_radians();
    let dvl_dt = median_interval(&bundle.dvl.time_s).unwrap_or(0.2);
    let dvl_infl = inflation(params.dvl_bias_correlation_s, dvl_dt);
    let lbl = match &bundle.lbl {
        Some(l) => lbl_setup(l, &m.lbl.beacons, frame, nz, params.lbl_bias_correlation_s),
        None => LblSetup::default(),
    };
    SensorSetup {
        body_from_dvl: rotation_from_rpy_deg(m.sensors.dvl.mount_rpy_deg),
        lever_dvl_m: Vector3::from(m.sensors.dvl.lever_arm_m),
        lever_usbl_m: Vector3::from(m.sensors.usbl.lever_arm_m),
        lever_lbl_m: Vector3::from(m.sensors.lbl.lever_arm_m),
        beacons_ned_m: lbl.beacons_ned_m,
        r_attitude: [rp * rp, rp * rp, hd * hd],
        r_dvl_white: nz.dvl_mps * nz.dvl_mps,
        r_dvl_speed2: (nz.dvl_scale * nz.dvl_scale + hd * hd) * dvl_infl,
        r_depth: nz.depth_m * nz.depth_m,
        r_usbl: nz.usbl_m * nz.usbl_m,
        r_lbl: lbl.r,
        r_lbl_gate: lbl.r_gate,
        gate_usbl: params.gate_chi2_usbl,
        gate_lbl: params.gate_chi2_lbl,
    }
}

/// The LBL part of a [`SensorSetup`], by beacon index.
#[derive(Debug, Default, PartialEq)]
struct LblSetup {
    beacons_ned_m: Vec<Option<Vector3<f64>>>,
    r: Vec<f64>,
    r_gate: Vec<f64>,
}

/// Number of finite ranges to each beacon index of `l`.
fn finite_range_counts(l: &Lbl) -> Vec<usize> {
    let mut count = vec![0usize; l.beacon_ids.len()];
    for (b, range) in l.beacon.iter().zip(&l.range_m) {
        if let Some(c) = count.get_mut(*b as usize)
            && range.is_finite()
        {
            *c += 1;
        }
    }
    count
}

/// Beacon positions and range variances: beacons missing from `specs` get no position and
/// infinite variance.
fn lbl_setup(
    l: &Lbl,
    specs: &[BeaconSpec],
    frame: &LocalFrame,
    nz: &Noise,
    correlation_s: f64,
) -> LblSetup {
    let n_b = l.beacon_ids.len().max(1) as f64;
    let lbl_dt = median_interval(&l.time_s).unwrap_or(1.0) * n_b;
    let mut out = LblSetup::default();
    let count = finite_range_counts(l);
    for (bi, id) in l.beacon_ids.iter().enumerate() {
        // A correlated error is at worst constant: cap the inflation at the range count.
        let cap = count.get(bi).copied().unwrap_or(1).max(1) as f64;
        match specs.iter().find(|b| &b.id == id) {
            Some(b) => {
                let ned = frame.to_ned(b.lat_deg, b.lon_deg, b.depth_m);
                out.beacons_ned_m.push(Some(Vector3::from(ned)));
                out.r_gate.push(nz.lbl_m * nz.lbl_m + b.sigma_m * b.sigma_m);
                out.r.push(
                    nz.lbl_m * nz.lbl_m
                        + b.sigma_m * b.sigma_m * inflation(correlation_s, lbl_dt).min(cap),
                );
            }
            None => {
                out.beacons_ned_m.push(None);
                out.r.push(f64::INFINITY);
                out.r_gate.push(f64::INFINITY);
            }
        }
    }
    out
}

/// Process noise from the parameters.
pub fn process_noise(params: &NavParams) -> ProcessNoise {
    ProcessNoise::from_sigmas([
        params.accel_noise_horizontal_mps2,
        params.accel_noise_horizontal_mps2,
        params.accel_noise_vertical_mps2,
        params.angular_accel_noise_roll_pitch_radps2,
        params.angular_accel_noise_roll_pitch_radps2,
        params.angular_accel_noise_heading_radps2,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut []), 0.0);
    }

    #[test]
    fn median_interval_ignores_repeats_and_reversals() {
        assert_eq!(median_interval(&[0.0, 1.0, 1.0, 3.0, 2.0, 6.0]), Some(2.0));
        assert_eq!(median_interval(&[5.0, 5.0]), None);
        assert_eq!(median_interval(&[]), None);
    }

    #[test]
    fn inflation_is_two_tau_over_dt_at_least_one() {
        assert_eq!(inflation(10.0, 0.5), 40.0);
        assert_eq!(inflation(0.1, 1.0), 1.0);
        assert_eq!(inflation(1.0, 0.0), 2.0e6);
    }

    #[test]
    fn lbl_variances_are_inflated_up_to_the_range_count() {
        let frame = LocalFrame::new(0.0, 0.0);
        let l = Lbl {
            beacon_ids: vec!["A".into(), "X".into()],
            // ranges alternate between the beacons every 1 s: Δt per beacon = 2 s
            time_s: vec![0.0, 1.0, 2.0, 3.0, 4.0],
            beacon: vec![0, 1, 0, 1, 0],
            range_m: vec![10.0, 11.0, 10.0, 11.0, f64::NAN],
        };
        assert_eq!(finite_range_counts(&l), [2, 2]);
        let nz = Noise {
            lbl_m: 0.5,
            ..Noise::default()
        };
        // 2τ/Δt = 2·10/2 = 10, capped at the two finite ranges
        let s = lbl_setup(&l, &beacon_a(), &frame, &nz, 10.0);
        assert_eq!(s.r_gate, [0.25 + 4.0, f64::INFINITY]);
        assert_eq!(s.r, [0.25 + 4.0 * 2.0, f64::INFINITY]);
        assert_eq!(s.beacons_ned_m[1], None);
        let b = s.beacons_ned_m[0].unwrap();
        assert!((b.z - 50.0).abs() < 1e-6 && b.x.abs() < 1e-6, "{b:?}");
        // a short correlation time leaves the variance uninflated
        let s = lbl_setup(&l, &beacon_a(), &frame, &nz, 0.1);
        assert_eq!(s.r[0], 0.25 + 4.0);
    }

    fn beacon_a() -> [BeaconSpec; 1] {
        [BeaconSpec {
            id: "A".into(),
            lat_deg: 0.0,
            lon_deg: 0.0,
            depth_m: 50.0,
            sigma_m: 2.0,
            depth_sigma_m: None,
        }]
    }
}
