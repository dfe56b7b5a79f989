//! The start of a run: depth series, sensor setup, start time, the initial state, and the
//! horizontal position from the USBL fixes of the first `init_window_s` with the pre-screen
//! of those fixes.
//!
//! In dead reckoning no measurement depends on north or east, so no gain depends on their mean
//! or initial variance: a DR pass from `(0, 0)` gives the relative track `r(t)`, and the track
//! from any start `c` is `c + r(t)`. Hence
//!
//! ```text
//! c = median_i(usbl_i − R_i r_usbl − r(t_i))   per axis,   σ_c = 1.2533 σ_usbl / √n
//! ```
//!
//! and a fix whose horizontal offset from the georeferenced track has
//! `m² = ‖Δ‖² / (σ_usbl² + σ_c² + σ_drift²(t_i)) > χ²_usbl` is screened out (the filter's own
//! gate cannot catch early outliers because it starts without horizontal information).

use super::setup::median;
use super::{
    CondAcc, Engine, Event, NavStats, Obs, SensorSetup, UsblInput, apply, build_events, forward,
    process_noise, sensor_setup, sort_events,
};
use crate::depth::{DepthSolution, attitude_at, depth_series};
use crate::engine::wrap_angles;
use crate::model::{Mat12, Vec12};
use crate::{Mode, NavError, NavParams};
use nalgebra::Vector3;
use seachange_core::frames::rotation_from_rpy;
use seachange_core::geodesy::LocalFrame;
use seachange_core::stage::Warning;
use seachange_core::state::{D, DIM, E, HEADING, N, PITCH, ROLL};
use seachange_survey::Bundle;

/// The initial state at `t0`: attitude and depth from their first samples, velocities and
/// rates zero, horizontal position `ne` with 1-σ `sigma_ne`.
pub fn initial_engine(
    bundle: &Bundle,
    depth: &DepthSolution,
    params: &NavParams,
    t0: f64,
    ne: [f64; 2],
    sigma_ne: f64,
) -> Engine {
    let att = attitude_at(&bundle.attitude, t0).unwrap_or([0.0; 3]);
    let nz = &bundle.meta.noise;
    let d0 = depth.depth_m.first().copied().unwrap_or(0.0);
    let mut x = Vec12::zeros();
    x[N] = ne[0];
    x[E] = ne[1];
    x[D] = d0;
    x[ROLL] = att[0];
    x[PITCH] = att[1];
    x[HEADING] = att[2];
    wrap_angles(&mut x);
    let rp = nz.roll_pitch_deg.to_radians().max(1e-6);
    let hd = nz.heading_deg.to_radians().max(1e-6);
    let dsig =
        nz.depth_m.max(1e-3) + 0.5 * (depth.time_s.first().copied().unwrap_or(t0) - t0).abs();
    let mut diag = [0.0; DIM];
    diag[N] = sigma_ne;
    diag[E] = sigma_ne;
    diag[D] = dsig;
    diag[ROLL] = rp * 3.0;
    diag[PITCH] = rp * 3.0;
    diag[HEADING] = hd * 3.0;
    for v in diag.iter_mut().skip(6).take(3) {
        *v = params.initial_velocity_sigma_mps;
    }
    for v in diag.iter_mut().skip(9) {
        *v = params.initial_rate_sigma_radps;
    }
    let p = Mat12::from_diagonal(&Vec12::from(diag.map(|s| s * s)));
    Engine {
        x,
        p,
        t: t0,
        noise: process_noise(params),
    }
}

/// Time span and initial horizontal position of a run (shared by navigation and factors).
pub struct Prepared {
    /// Depth series.
    pub depth: DepthSolution,
    /// Sensor setup.
    pub setup: SensorSetup,
    /// Start time, s.
    pub t0: f64,
    /// Initial north/east, m.
    pub ne0: [f64; 2],
    /// Initial horizontal 1-σ, m.
    pub sigma_ne0: f64,
    /// Warnings so far.
    pub warnings: Vec<Warning>,
    /// USBL fixes used for the initial position.
    pub init_fixes: u64,
    /// The georeferencing fixes: time and body-origin position (lever arm removed).
    pub fixes: Vec<(f64, Vector3<f64>)>,
    /// Per USBL record: `false` when the pre-screen against the georeferenced DR track
    /// rejected it (only filled by the georeferencing pass; empty = keep all).
    pub usbl_keep: Vec<bool>,
    /// USBL records rejected by that pre-screen.
    pub usbl_screened_out: u64,
}

/// Median offset between the georeferencing fixes and the DR track at their times, with its
/// 1-σ (`1.2533 σ_usbl / √n`).
pub fn georef_offset(
    fixes: &[(f64, Vector3<f64>)],
    rel: &[[f64; 2]],
    usbl_m: f64,
) -> ([f64; 2], f64) {
    let mut dn: Vec<f64> = fixes.iter().zip(rel).map(|(f, r)| f.1.x - r[0]).collect();
    let mut de: Vec<f64> = fixes.iter().zip(rel).map(|(f, r)| f.1.y - r[1]).collect();
    let s = 1.2533 * usbl_m / (fixes.len().max(1) as f64).sqrt();
    ([median(&mut dn), median(&mut de)], s.max(1e-3))
}

/// Shift a dead-reckoning estimate that was run from `(0, 0)` with horizontal 1-σ `s_run` to
/// the georeferenced start `(c, s0)`. Exact for the DR filter: no DR measurement depends on
/// north or east, so no gain depends on their mean or initial variance; the mean shifts by
/// `c` and the north/east covariance block by `(s0² − s_run²) I`.
pub fn shift_horizontal(x: &mut Vec12, p: Option<&mut Mat12>, c: [f64; 2], s_run: f64, s0: f64) {
    x[N] += c[0];
    x[E] += c[1];
    if let Some(p) = p {
        let d = s0 * s0 - s_run * s_run;
        p[(N, N)] += d;
        p[(E, E)] += d;
    }
}

/// Depth, sensor setup, start time and the initial horizontal position.
///
/// The horizontal position is initialised from the USBL fixes in the first `init_window_s`:
/// a dead-reckoning pass from (0, 0) gives the relative track `r(t)`; since in dead reckoning
/// no gain depends on the horizontal mean, the track from any start `c` is `c + r(t)`, so
/// `c = median(usbl_i − R_i r_usbl − r(t_i))` per axis, with 1-σ `1.2533 σ_usbl / √n`.
pub fn prepare(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    georef_pass: bool,
    usbl_shift_ne_m: [f64; 2],
) -> Result<Prepared, NavError> {
    let shifted = UsblInput {
        keep: &[],
        shift_ne_m: usbl_shift_ne_m,
    };
    params.validate()?;
    let session = bundle.meta.name.clone();
    if bundle.attitude.time_s.is_empty() {
        return Err(NavError::MissingSeries {
            session,
            series: "nav/attitude.csv",
            hint: "roll, pitch and heading are required",
        });
    }
    let depth = depth_series(bundle, frame.origin_lat_deg())?;
    let setup = sensor_setup(bundle, frame, params);
    let mut warnings = depth.warnings.clone();
    let t0 = start_time([
        &bundle.attitude.time_s,
        &bundle.dvl.time_s,
        &depth.time_s,
        &bundle.pings.ping_time_s,
    ]);
    if !t0.is_finite() {
        return Err(NavError::MissingSeries {
            session,
            series: "nav/attitude.csv",
            hint: "no finite time stamps in the navigation series",
        });
    }
    let mut usbl_keep: Vec<bool> = Vec::new();
    let mut usbl_screened_out = 0u64;
    // Initial position from USBL.
    let (fixes, fix_record) = initial_fixes(bundle, frame, params, shifted, &setup);
    let (ne0, sigma_ne0) = if fixes.is_empty() {
        warnings.push(no_initial_fix_warning(params));
        ([0.0, 0.0], params.initial_position_sigma_m)
    } else if !georef_pass {
        // The caller runs from (0, 0) with this σ and shifts afterwards (`shift_horizontal`).
        ([0.0, 0.0], params.initial_position_sigma_m)
    } else {
        let (rel, rel_var) = relative_track(bundle, frame, &depth, params, &setup, t0, &fixes);
        let (c, s0) = georef_offset(&fixes, &rel, bundle.meta.noise.usbl_m);
        if let Some(u) = &bundle.usbl {
            let screen = FixScreen {
                offset: c,
                sigma_offset: s0,
                usbl_var: bundle.meta.noise.usbl_m * bundle.meta.noise.usbl_m,
                gate_chi2: params.gate_chi2_usbl,
            };
            (usbl_keep, usbl_screened_out) =
                screen.apply(u.time_s.len(), &fixes, &fix_record, &rel, &rel_var);
        }
        (c, s0)
    };
    Ok(Prepared {
        depth,
        setup,
        t0,
        ne0,
        sigma_ne0,
        warnings,
        init_fixes: fixes.len() as u64,
        fixes,
        usbl_keep,
        usbl_screened_out,
    })
}

/// The earliest first time stamp of the given series (attitude, DVL, depth, pings); infinite
/// when all are empty.
fn start_time(series: [&[f64]; 4]) -> f64 {
    let mut t0 = f64::INFINITY;
    for s in series.map(|s| s.first()).into_iter().flatten() {
        t0 = t0.min(*s);
    }
    t0
}

/// The USBL fixes within `init_window_s` of the first one as body-origin positions (lever arm
/// removed with the interpolated attitude), with their record indices.
fn initial_fixes(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    shifted: UsblInput<'_>,
    setup: &SensorSetup,
) -> (Vec<(f64, Vector3<f64>)>, Vec<usize>) {
    let mut fixes: Vec<(f64, Vector3<f64>)> = Vec::new();
    let mut fix_record: Vec<usize> = Vec::new();
    let Some(u) = &bundle.usbl else {
        return (fixes, fix_record);
    };
    let Some(tf) = u.time_s.iter().copied().find(|t| t.is_finite()) else {
        return (fixes, fix_record);
    };
    let nu = u
        .time_s
        .len()
        .min(u.lat_deg.len())
        .min(u.lon_deg.len())
        .min(u.depth_m.len());
    for i in 0..nu {
        let t = u.time_s[i];
        if !(t.is_finite() && t <= tf + params.init_window_s) {
            continue;
        }
        let ned = shifted.fix_ned(frame, u, i);
        if ned.iter().all(|x| x.is_finite()) {
            let a = attitude_at(&bundle.attitude, t).unwrap_or([0.0; 3]);
            let body =
                Vector3::from(ned) - rotation_from_rpy(a[0], a[1], a[2]) * setup.lever_usbl_m;
            fixes.push((t, body));
            fix_record.push(i);
        }
    }
    (fixes, fix_record)
}

/// The warning when no USBL fix georeferences the start.
fn no_initial_fix_warning(params: &NavParams) -> Warning {
    Warning::new(
        "no_initial_fix",
        format!(
            "no USBL fix to georeference the start: dead reckoning starts at the site origin \
             with 1-σ {} m",
            params.initial_position_sigma_m
        ),
    )
}

/// The relative DR track `r(t_i)` at the fix times (a DR pass from `(0, 0)` with unit
/// horizontal variance, up to the last fix) and its drift variance since the start.
fn relative_track(
    bundle: &Bundle,
    frame: &LocalFrame,
    depth: &DepthSolution,
    params: &NavParams,
    setup: &SensorSetup,
    t0: f64,
    fixes: &[(f64, Vector3<f64>)],
) -> (Vec<[f64; 2]>, Vec<f64>) {
    let mut ev = build_events(
        bundle,
        frame,
        depth,
        params,
        Mode::Dr,
        UsblInput::default(),
        &mut NavStats::default(),
    );
    let t_end = fixes.iter().fold(t0, |a, f| a.max(f.0));
    ev.retain(|e| e.t <= t_end);
    for (k, f) in fixes.iter().enumerate() {
        ev.push(Event {
            t: f.0,
            obs: Obs::Ping(k as u32),
        });
    }
    sort_events(&mut ev);
    let mut eng = initial_engine(bundle, depth, params, t0, [0.0, 0.0], 1.0);
    let mut rel = vec![[0.0; 2]; fixes.len()];
    let mut rel_var = vec![0.0; fixes.len()];
    let mut st = NavStats::default();
    let upd = |e: &mut Engine, c: Option<&mut CondAcc>, o: &Obs| apply(e, c, o, setup, &mut st);
    forward(&mut eng, &ev, false, None, upd, |e, o, _, _| {
        if let Obs::Ping(k) = o
            && let Some(r) = rel.get_mut(*k as usize)
        {
            *r = [e.x[N], e.x[E]];
            if let Some(v) = rel_var.get_mut(*k as usize) {
                // drift variance since the start (the run started with unit variance)
                *v = (e.p[(N, N)].max(e.p[(E, E)]) - 1.0).max(0.0);
            }
        }
    });
    (rel, rel_var)
}

/// The pre-screen of the georeferencing fixes against the georeferenced DR track.
#[derive(Debug, Clone, Copy)]
struct FixScreen {
    /// Georeferencing offset `c` (north, east), m.
    offset: [f64; 2],
    /// Its 1-σ, m.
    sigma_offset: f64,
    /// USBL variance per axis, m².
    usbl_var: f64,
    /// Chi-square threshold.
    gate_chi2: f64,
}

impl FixScreen {
    /// Per USBL record (`n_records` of them) whether it is kept, and how many were screened
    /// out: fix `k` (record `fix_record[k]`) against the track `offset + rel[k]` with drift
    /// variance `rel_var[k]`.
    fn apply(
        &self,
        n_records: usize,
        fixes: &[(f64, Vector3<f64>)],
        fix_record: &[usize],
        rel: &[[f64; 2]],
        rel_var: &[f64],
    ) -> (Vec<bool>, u64) {
        let (c, s0, su2) = (self.offset, self.sigma_offset, self.usbl_var);
        let mut usbl_keep = vec![true; n_records];
        let mut usbl_screened_out = 0u64;
        for (k, f) in fixes.iter().enumerate() {
            let (Some(r), Some(v), Some(&rec)) = (rel.get(k), rel_var.get(k), fix_record.get(k))
            else {
                continue;
            };
            let dn = f.1.x - (c[0] + r[0]);
            let de = f.1.y - (c[1] + r[1]);
            let m2 = (dn * dn + de * de) / (su2 + s0 * s0 + v);
            if (m2 > self.gate_chi2 || m2.is_nan())
                && let Some(keep) = usbl_keep.get_mut(rec)
            {
                *keep = false;
                usbl_screened_out += 1;
            }
        }
        (usbl_keep, usbl_screened_out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn georef_offset_is_the_median_with_its_sigma() {
        let fixes = [
            (0.0, Vector3::new(10.0, 5.0, 0.0)),
            (1.0, Vector3::new(11.0, 6.0, 0.0)),
            (2.0, Vector3::new(50.0, 9.0, 0.0)),
            (3.0, Vector3::new(13.0, 8.0, 0.0)),
        ];
        let rel = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]];
        // north offsets 10, 10, 48, 10; east 5, 5, 7, 5: the outlier does not move the median
        let (c, s) = georef_offset(&fixes, &rel, 2.0);
        assert_eq!(c, [10.0, 5.0]);
        assert_eq!(s, 1.2533 * 2.0 / 2.0);
        assert_eq!(georef_offset(&[], &[], 0.0), ([0.0, 0.0], 1e-3));
    }

    #[test]
    fn shift_horizontal_moves_the_mean_and_replaces_the_variance() {
        let mut x = Vec12::zeros();
        x[D] = 7.0;
        let mut p = Mat12::identity() * 4.0;
        shift_horizontal(&mut x, Some(&mut p), [1.0, -2.0], 2.0, 3.0);
        assert_eq!((x[N], x[E], x[D]), (1.0, -2.0, 7.0));
        assert_eq!((p[(N, N)], p[(E, E)], p[(D, D)]), (9.0, 9.0, 4.0));
        assert_eq!(p[(N, E)], 0.0);
    }

    #[test]
    fn start_time_is_the_earliest_first_sample() {
        // first samples only: the later, earlier ping does not count
        assert_eq!(start_time([&[5.0, 6.0], &[4.0], &[4.2], &[4.5, 3.0]]), 4.0);
        assert_eq!(start_time([&[], &[], &[], &[]]), f64::INFINITY);
    }

    #[test]
    fn screen_drops_fixes_off_the_georeferenced_track() {
        let screen = FixScreen {
            offset: [100.0, 200.0],
            sigma_offset: 0.0,
            usbl_var: 1.0,
            gate_chi2: 9.0,
        };
        let fixes = [
            (0.0, Vector3::new(100.0, 200.0, 0.0)),
            (1.0, Vector3::new(105.0, 200.0, 0.0)),
            (2.0, Vector3::new(105.0, 200.0, 0.0)),
            (3.0, Vector3::new(f64::NAN, 200.0, 0.0)),
        ];
        let rel = [[0.0, 0.0]; 4];
        // fix 1: m² = 25 / 1 > 9; fix 2: m² = 25 / (1 + 4) ≤ 9 (more drift); fix 3: NaN
        let rel_var = [0.0, 0.0, 4.0, 0.0];
        let (keep, out) = screen.apply(6, &fixes, &[0, 2, 3, 5], &rel, &rel_var);
        assert_eq!(keep, [true, true, false, true, true, false]);
        assert_eq!(out, 2);
    }

    #[test]
    fn no_fix_warning_names_the_fallback_sigma() {
        let p = NavParams::default();
        let w = no_initial_fix_warning(&p);
        assert_eq!(w.code, "no_initial_fix");
        assert!(
            w.message
                .contains(&format!("1-σ {} m", p.initial_position_sigma_m)),
            "{}",
            w.message
        );
    }
}
