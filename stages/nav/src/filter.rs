//! The navigation run: measurement events from a bundle, initialisation, the forward EKF,
//! the RTS smoother and the solution at ping times.

use crate::depth::{DepthSolution, attitude_at, depth_series};
use crate::engine::{CondAcc, Engine, UpdateOutcome, symmetrize, wrap_angles};
use crate::model::{
    Mat12, ProcessNoise, Vec12, dvl_model, lever_point_model, process_cov, propagate_cov,
    propagate_state, range_model, transition,
};
use crate::{Mode, NavError, NavParams};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use seachange_core::frames::{rotation_from_rpy, rotation_from_rpy_deg, wrap_pi};
use seachange_core::geodesy::LocalFrame;
use seachange_core::stage::Warning;
use seachange_core::state::{D, DIM, E, HEADING, N, PITCH, ROLL};
use seachange_survey::Bundle;
use seachange_survey::types::Usbl;
use serde::Serialize;

/// One measurement (or output mark) of the merged, time-sorted stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obs {
    /// Roll, pitch, heading, rad.
    Attitude([f64; 3]),
    /// DVL-frame velocity, m/s.
    Dvl([f64; 3]),
    /// Body-origin depth, m.
    Depth(f64),
    /// USBL transponder position in the site frame, m.
    Usbl([f64; 3]),
    /// Range to LBL beacon (index into the beacon table), m.
    Lbl {
        /// Beacon index.
        beacon: u32,
        /// Range, m.
        range_m: f64,
    },
    /// A measurement supplied by the caller's update function (tests, other models).
    Custom(u32),
    /// Output the state at this time (ping index).
    Ping(u32),
    /// A SLAM time (index into the SLAM times).
    Slam(u32),
    /// A USBL fix time used to georeference the DR track (index into the fixes).
    Fix(u32),
}

impl Obs {
    fn rank(&self) -> u8 {
        match self {
            Obs::Ping(_) | Obs::Slam(_) | Obs::Fix(_) => 1,
            _ => 0,
        }
    }
}

/// A time-stamped [`Obs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Time, s.
    pub t: f64,
    /// What.
    pub obs: Obs,
}

/// Sort events by time; measurements before marks at equal times; otherwise stable.
pub fn sort_events(ev: &mut [Event]) {
    ev.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.obs.rank().cmp(&b.obs.rank())));
}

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

/// Counts of what the filter used and rejected.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct NavStats {
    /// Attitude samples used.
    pub attitude_used: u64,
    /// Attitude samples dropped (non-finite).
    pub attitude_dropped: u64,
    /// DVL samples used.
    pub dvl_used: u64,
    /// DVL samples without bottom lock (or NaN).
    pub dvl_no_bottom_lock: u64,
    /// DVL samples above `dvl_max_speed_mps`.
    pub dvl_too_fast: u64,
    /// Depth samples used.
    pub depth_used: u64,
    /// USBL fixes used.
    pub usbl_used: u64,
    /// USBL fixes rejected by the gate.
    pub usbl_rejected: u64,
    /// LBL ranges used.
    pub lbl_used: u64,
    /// LBL ranges rejected by the gate.
    pub lbl_rejected: u64,
    /// LBL ranges to beacons missing from session.toml.
    pub lbl_unknown_beacon: u64,
    /// Measurement updates skipped because S was not positive definite.
    pub singular_updates: u64,
    /// Longest interval without a DVL velocity, s.
    pub longest_dvl_gap_s: f64,
    /// USBL fixes used to initialise the horizontal position.
    pub init_usbl_fixes: u64,
}

/// The navigation solution at ping times.
#[derive(Debug, Clone)]
pub struct NavSolution {
    /// Which mode produced it.
    pub mode: Mode,
    /// Ping times, s.
    pub time_s: Vec<f64>,
    /// State at each ping time (layout of `seachange_core::state`).
    pub state: Vec<[f64; DIM]>,
    /// Covariance at each ping time.
    pub covariance: Vec<Mat12>,
    /// Counts.
    pub stats: NavStats,
    /// The depth series used (with its corrections).
    pub depth: DepthSolution,
    /// Warnings (fallbacks, dropouts, rejections).
    pub warnings: Vec<Warning>,
}

fn median(v: &mut [f64]) -> f64 {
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

/// Build the sensor setup from the bundle's metadata.
pub fn sensor_setup(bundle: &Bundle, frame: &LocalFrame, params: &NavParams) -> SensorSetup {
    let m = &bundle.meta;
    let nz = &m.noise;
    let rp = nz.roll_pitch_deg.to_radians();
    let hd = nz.heading_deg.to_radians();
    let dvl_dt = median_interval(&bundle.dvl.time_s).unwrap_or(0.2);
    let infl = |tau: f64, dt: f64| (2.0 * tau / dt.max(1e-6)).max(1.0);
    let dvl_infl = infl(params.dvl_bias_correlation_s, dvl_dt);
    let (beacons_ned_m, r_lbl, r_lbl_gate) = match &bundle.lbl {
        Some(l) => {
            let n_b = l.beacon_ids.len().max(1) as f64;
            let lbl_dt = median_interval(&l.time_s).unwrap_or(1.0) * n_b;
            let mut pos = Vec::new();
            let mut r = Vec::new();
            let mut rg = Vec::new();
            let mut count = vec![0usize; l.beacon_ids.len()];
            for (b, range) in l.beacon.iter().zip(&l.range_m) {
                if let Some(c) = count.get_mut(*b as usize)
                    && range.is_finite()
                {
                    *c += 1;
                }
            }
            for (bi, id) in l.beacon_ids.iter().enumerate() {
                // A correlated error is at worst constant: cap the inflation at the range count.
                let cap = count.get(bi).copied().unwrap_or(1).max(1) as f64;
                match m.lbl.beacons.iter().find(|b| &b.id == id) {
                    Some(b) => {
                        let ned = frame.to_ned(b.lat_deg, b.lon_deg, b.depth_m);
                        pos.push(Some(Vector3::from(ned)));
                        rg.push(nz.lbl_m * nz.lbl_m + b.sigma_m * b.sigma_m);
                        r.push(
                            nz.lbl_m * nz.lbl_m
                                + b.sigma_m
                                    * b.sigma_m
                                    * infl(params.lbl_bias_correlation_s, lbl_dt).min(cap),
                        );
                    }
                    None => {
                        pos.push(None);
                        r.push(f64::INFINITY);
                        rg.push(f64::INFINITY);
                    }
                }
            }
            (pos, r, rg)
        }
        None => (Vec::new(), Vec::new(), Vec::new()),
    };
    SensorSetup {
        body_from_dvl: rotation_from_rpy_deg(m.sensors.dvl.mount_rpy_deg),
        lever_dvl_m: Vector3::from(m.sensors.dvl.lever_arm_m),
        lever_usbl_m: Vector3::from(m.sensors.usbl.lever_arm_m),
        lever_lbl_m: Vector3::from(m.sensors.lbl.lever_arm_m),
        beacons_ned_m,
        r_attitude: [rp * rp, rp * rp, hd * hd],
        r_dvl_white: nz.dvl_mps * nz.dvl_mps,
        r_dvl_speed2: (nz.dvl_scale * nz.dvl_scale + hd * hd) * dvl_infl,
        r_depth: nz.depth_m * nz.depth_m,
        r_usbl: nz.usbl_m * nz.usbl_m,
        r_lbl,
        r_lbl_gate,
        gate_usbl: params.gate_chi2_usbl,
        gate_lbl: params.gate_chi2_lbl,
    }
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

/// How the USBL fixes enter the event stream.
#[derive(Debug, Clone, Copy, Default)]
pub struct UsblInput<'a> {
    /// Per USBL record: `false` to leave it out (pre-screened); missing entries count as kept.
    pub keep: &'a [bool],
    /// Horizontal shift added to every fix, m (north, east): zero except when measuring the
    /// solution's sensitivity to a common USBL bias.
    pub shift_ne_m: [f64; 2],
}

impl UsblInput<'_> {
    /// Fix `i` in the site frame, shifted.
    pub fn fix_ned(&self, frame: &LocalFrame, u: &Usbl, i: usize) -> [f64; 3] {
        let mut ned = frame.to_ned(u.lat_deg[i], u.lon_deg[i], u.depth_m[i]);
        ned[0] += self.shift_ne_m[0];
        ned[1] += self.shift_ne_m[1];
        ned
    }
}

/// The merged event stream of a bundle (dead-reckoning sensors, plus USBL/LBL in aided mode).
pub fn build_events(
    bundle: &Bundle,
    frame: &LocalFrame,
    depth: &DepthSolution,
    params: &NavParams,
    mode: Mode,
    usbl: UsblInput<'_>,
    stats: &mut NavStats,
) -> Vec<Event> {
    let usbl_keep = usbl.keep;
    let a = &bundle.attitude;
    let d = &bundle.dvl;
    let mut ev = Vec::with_capacity(a.time_s.len() + d.time_s.len() + depth.time_s.len() + 16);
    let na = a
        .time_s
        .len()
        .min(a.roll_deg.len())
        .min(a.pitch_deg.len())
        .min(a.heading_deg.len());
    for i in 0..na {
        let v = [a.roll_deg[i], a.pitch_deg[i], a.heading_deg[i]];
        if a.time_s[i].is_finite() && v.iter().all(|x| x.is_finite()) {
            ev.push(Event {
                t: a.time_s[i],
                obs: Obs::Attitude(v.map(f64::to_radians)),
            });
        } else {
            stats.attitude_dropped += 1;
        }
    }
    let mut last_dvl: Option<f64> = None;
    let nd = d
        .time_s
        .len()
        .min(d.vx_mps.len())
        .min(d.vy_mps.len())
        .min(d.vz_mps.len());
    for i in 0..nd {
        let v = [d.vx_mps[i], d.vy_mps[i], d.vz_mps[i]];
        let t = d.time_s[i];
        let lock = d.bottom_lock.get(i).copied().unwrap_or(false);
        if !lock || !t.is_finite() || v.iter().any(|x| !x.is_finite()) {
            stats.dvl_no_bottom_lock += 1;
            continue;
        }
        if v.iter().any(|x| x.abs() > params.dvl_max_speed_mps) {
            stats.dvl_too_fast += 1;
            continue;
        }
        if let Some(l) = last_dvl {
            stats.longest_dvl_gap_s = stats.longest_dvl_gap_s.max(t - l);
        }
        last_dvl = Some(t);
        ev.push(Event {
            t,
            obs: Obs::Dvl(v),
        });
    }
    for (t, z) in depth.time_s.iter().zip(&depth.depth_m) {
        ev.push(Event {
            t: *t,
            obs: Obs::Depth(*z),
        });
    }
    if mode == Mode::Aided {
        if let Some(u) = &bundle.usbl {
            let nu = u
                .time_s
                .len()
                .min(u.lat_deg.len())
                .min(u.lon_deg.len())
                .min(u.depth_m.len());
            for i in 0..nu {
                if !usbl_keep.get(i).copied().unwrap_or(true) {
                    continue;
                }
                let ned = usbl.fix_ned(frame, u, i);
                if u.time_s[i].is_finite() && ned.iter().all(|x| x.is_finite()) {
                    ev.push(Event {
                        t: u.time_s[i],
                        obs: Obs::Usbl(ned),
                    });
                }
            }
        }
        if let Some(l) = &bundle.lbl {
            let nl = l.time_s.len().min(l.beacon.len()).min(l.range_m.len());
            for i in 0..nl {
                let b = l.beacon[i];
                let known = l.beacon_ids.get(b as usize).is_some()
                    && bundle
                        .meta
                        .lbl
                        .beacons
                        .iter()
                        .any(|s| Some(&s.id) == l.beacon_ids.get(b as usize));
                if !known {
                    stats.lbl_unknown_beacon += 1;
                    continue;
                }
                if l.time_s[i].is_finite() && l.range_m[i].is_finite() {
                    ev.push(Event {
                        t: l.time_s[i],
                        obs: Obs::Lbl {
                            beacon: b,
                            range_m: l.range_m[i],
                        },
                    });
                }
            }
        }
    }
    ev
}

/// Update the filter and, when the update is applied, the conditional accumulator (linearised
/// at the filter's pre-update state).
pub fn update_both<const M: usize>(
    eng: &mut Engine,
    cond: Option<&mut CondAcc>,
    nu: SVector<f64, M>,
    h: SMatrix<f64, M, DIM>,
    r: SMatrix<f64, M, M>,
    gate: Option<(f64, SMatrix<f64, M, M>)>,
) -> UpdateOutcome {
    let x_lin = eng.x;
    let o = eng.update(&nu, &h, &r, gate);
    if let (Some(c), UpdateOutcome::Applied(_)) = (cond, o) {
        c.update(&nu, &h, &r, &x_lin);
        c.follow(&eng.x);
    }
    o
}

/// Apply one measurement to the filter (and to the conditional accumulator when given).
pub fn apply(
    eng: &mut Engine,
    cond: Option<&mut CondAcc>,
    obs: &Obs,
    s: &SensorSetup,
    stats: &mut NavStats,
) {
    match *obs {
        Obs::Attitude(z) => {
            let mut h = SMatrix::<f64, 3, DIM>::zeros();
            h[(0, ROLL)] = 1.0;
            h[(1, PITCH)] = 1.0;
            h[(2, HEADING)] = 1.0;
            let nu = SVector::<f64, 3>::new(
                wrap_pi(z[0] - eng.x[ROLL]),
                wrap_pi(z[1] - eng.x[PITCH]),
                wrap_pi(z[2] - eng.x[HEADING]),
            );
            let r = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::<f64, 3>::from(s.r_attitude));
            let t = tally(update_both(eng, cond, nu, h, r, None));
            stats.attitude_used += t.0;
            stats.singular_updates += t.2;
        }
        Obs::Dvl(z) => {
            let (pred, h) = dvl_model(&eng.x, &s.body_from_dvl, &s.lever_dvl_m);
            let zv = Vector3::from(z);
            let var = s.r_dvl_white + s.r_dvl_speed2 * zv.norm_squared();
            let r = SMatrix::<f64, 3, 3>::identity() * var;
            let t = tally(update_both(eng, cond, zv - pred, h, r, None));
            stats.dvl_used += t.0;
            stats.singular_updates += t.2;
        }
        Obs::Depth(z) => {
            let mut h = SMatrix::<f64, 1, DIM>::zeros();
            h[(0, D)] = 1.0;
            let nu = SVector::<f64, 1>::new(z - eng.x[D]);
            let r = SMatrix::<f64, 1, 1>::new(s.r_depth);
            let t = tally(update_both(eng, cond, nu, h, r, None));
            stats.depth_used += t.0;
            stats.singular_updates += t.2;
        }
        Obs::Usbl(z) => {
            let (pred, h) = lever_point_model(&eng.x, &s.lever_usbl_m);
            let r = SMatrix::<f64, 3, 3>::identity() * s.r_usbl;
            let o = update_both(
                eng,
                cond,
                Vector3::from(z) - pred,
                h,
                r,
                Some((s.gate_usbl, r)),
            );
            let t = tally(o);
            stats.usbl_used += t.0;
            stats.usbl_rejected += t.1;
            stats.singular_updates += t.2;
        }
        Obs::Lbl { beacon, range_m } => {
            let (Some(Some(b)), Some(&var), Some(&var_gate)) = (
                s.beacons_ned_m.get(beacon as usize),
                s.r_lbl.get(beacon as usize),
                s.r_lbl_gate.get(beacon as usize),
            ) else {
                stats.lbl_unknown_beacon += 1;
                return;
            };
            let Some((pred, h)) = range_model(&eng.x, &s.lever_lbl_m, b) else {
                stats.singular_updates += 1;
                return;
            };
            let r = SMatrix::<f64, 1, 1>::new(var);
            let gate = Some((s.gate_lbl, SMatrix::<f64, 1, 1>::new(var_gate)));
            let o = update_both(
                eng,
                cond,
                SVector::<f64, 1>::new(range_m - pred),
                h,
                r,
                gate,
            );
            let t = tally(o);
            stats.lbl_used += t.0;
            stats.lbl_rejected += t.1;
            stats.singular_updates += t.2;
        }
        Obs::Custom(_) | Obs::Ping(_) | Obs::Slam(_) | Obs::Fix(_) => {}
    }
}

/// (applied, gated, singular) as counts.
fn tally(o: UpdateOutcome) -> (u64, u64, u64) {
    match o {
        UpdateOutcome::Applied(_) => (1, 0, 0),
        UpdateOutcome::Gated(_) => (0, 1, 0),
        UpdateOutcome::Singular => (0, 0, 1),
    }
}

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

/// A node of the forward pass kept for the smoother.
#[derive(Debug, Clone)]
pub struct Node {
    /// Time, s.
    pub t: f64,
    /// Filtered mean.
    pub x: Vec12,
    /// Filtered covariance.
    pub p: Mat12,
}

/// Forward pass over sorted events. Calls `on_mark(engine, obs, node_index)` at ping and
/// SLAM marks (after all measurements at that time). Returns the node history when asked.
pub fn forward(
    eng: &mut Engine,
    events: &[Event],
    keep_history: bool,
    mut cond: Option<&mut CondAcc>,
    mut update: impl FnMut(&mut Engine, Option<&mut CondAcc>, &Obs),
    mut on_mark: impl FnMut(&Engine, &Obs, usize, &mut Option<&mut CondAcc>),
) -> Vec<Node> {
    let mut nodes = Vec::new();
    let mut have_current = false;
    for ev in events {
        if ev.t > eng.t {
            if keep_history && have_current {
                nodes.push(Node {
                    t: eng.t,
                    x: eng.x,
                    p: eng.p,
                });
            }
            let dt = eng.predict_to(ev.t);
            if let Some(c) = cond.as_deref_mut() {
                c.predict(&eng.noise, dt);
                c.follow(&eng.x);
            }
        }
        have_current = true;
        match ev.obs {
            Obs::Ping(_) | Obs::Slam(_) | Obs::Fix(_) => {
                on_mark(eng, &ev.obs, nodes.len(), &mut cond)
            }
            _ => update(eng, cond.as_deref_mut(), &ev.obs),
        }
    }
    if keep_history && have_current {
        nodes.push(Node {
            t: eng.t,
            x: eng.x,
            p: eng.p,
        });
    }
    nodes
}

/// Rauch–Tung–Striebel smoother over the forward nodes, in place.
pub fn rts_smooth(nodes: &mut [Node], noise: &ProcessNoise) -> Result<(), String> {
    let n = nodes.len();
    if n < 2 {
        return Ok(());
    }
    for k in (0..n - 1).rev() {
        let dt = nodes[k + 1].t - nodes[k].t;
        let f = transition(dt);
        let mut xp = nodes[k].x;
        propagate_state(&mut xp, dt);
        let mut pp = propagate_cov(&nodes[k].p, dt) + process_cov(noise, dt);
        symmetrize(&mut pp);
        let pft = nodes[k].p * f.transpose();
        // C = P_f Fᵀ P_pred⁻¹  ⇒  Cᵀ = P_pred⁻¹ F P_f
        let ct = match pp.cholesky() {
            Some(ch) => ch.solve(&pft.transpose()),
            None => pp
                .lu()
                .solve(&pft.transpose())
                .ok_or_else(|| format!("singular predicted covariance at t = {}", nodes[k].t))?,
        };
        let c = ct.transpose();
        let mut dx = nodes[k + 1].x - xp;
        wrap_angles(&mut dx);
        let mut xs = nodes[k].x + c * dx;
        wrap_angles(&mut xs);
        let mut ps = nodes[k].p + c * (nodes[k + 1].p - pp) * c.transpose();
        symmetrize(&mut ps);
        nodes[k].x = xs;
        nodes[k].p = ps;
    }
    Ok(())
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
    let mut t0 = f64::INFINITY;
    for s in [
        bundle.attitude.time_s.first(),
        bundle.dvl.time_s.first(),
        depth.time_s.first(),
        bundle.pings.ping_time_s.first(),
    ]
    .into_iter()
    .flatten()
    {
        t0 = t0.min(*s);
    }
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
    let mut fixes: Vec<(f64, Vector3<f64>)> = Vec::new();
    let mut fix_record: Vec<usize> = Vec::new();
    if let Some(u) = &bundle.usbl {
        let first = u.time_s.iter().copied().find(|t| t.is_finite());
        if let Some(tf) = first {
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
                    let body = Vector3::from(ned)
                        - rotation_from_rpy(a[0], a[1], a[2]) * setup.lever_usbl_m;
                    fixes.push((t, body));
                    fix_record.push(i);
                }
            }
        }
    }
    let (ne0, sigma_ne0) = if fixes.is_empty() {
        warnings.push(Warning::new(
            "no_initial_fix",
            format!(
                "no USBL fix to georeference the start: dead reckoning starts at the site origin \
                 with 1-σ {} m",
                params.initial_position_sigma_m
            ),
        ));
        ([0.0, 0.0], params.initial_position_sigma_m)
    } else if !georef_pass {
        // The caller runs from (0, 0) with this σ and shifts afterwards (`shift_horizontal`).
        ([0.0, 0.0], params.initial_position_sigma_m)
    } else {
        let mut ev = build_events(
            bundle,
            frame,
            &depth,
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
        let mut eng = initial_engine(bundle, &depth, params, t0, [0.0, 0.0], 1.0);
        let mut rel = vec![[0.0; 2]; fixes.len()];
        let mut rel_var = vec![0.0; fixes.len()];
        let mut st = NavStats::default();
        let upd =
            |e: &mut Engine, c: Option<&mut CondAcc>, o: &Obs| apply(e, c, o, &setup, &mut st);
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
        let (c, s0) = georef_offset(&fixes, &rel, bundle.meta.noise.usbl_m);
        // Pre-screen: a fix far from the georeferenced DR track is an outlier. The filter's own
        // gate cannot catch early outliers because it starts without horizontal information.
        let su2 = bundle.meta.noise.usbl_m * bundle.meta.noise.usbl_m;
        if let Some(u) = &bundle.usbl {
            usbl_keep = vec![true; u.time_s.len()];
            for (k, f) in fixes.iter().enumerate() {
                let (Some(r), Some(v), Some(&rec)) =
                    (rel.get(k), rel_var.get(k), fix_record.get(k))
                else {
                    continue;
                };
                let dn = f.1.x - (c[0] + r[0]);
                let de = f.1.y - (c[1] + r[1]);
                let m2 = (dn * dn + de * de) / (su2 + s0 * s0 + v);
                if (m2 > params.gate_chi2_usbl || m2.is_nan())
                    && let Some(keep) = usbl_keep.get_mut(rec)
                {
                    *keep = false;
                    usbl_screened_out += 1;
                }
            }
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

/// Run the filter (DR) or the filter and RTS smoother (aided) and sample at ping times.
pub fn run_navigation(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    mode: Mode,
) -> Result<NavSolution, NavError> {
    run_filter(bundle, frame, params, mode, mode == Mode::Aided)
}

/// The filter with the measurement set of `mode`, smoothed (RTS) or not, sampled at ping
/// times; the horizontal covariance includes the session's constant USBL bias
/// ([`add_usbl_bias`]).
pub fn run_filter(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    mode: Mode,
    smooth: bool,
) -> Result<NavSolution, NavError> {
    let mut sol = filter_solution(bundle, frame, params, mode, smooth, [0.0; 2])?;
    add_usbl_bias(&mut sol, bundle, frame, params, smooth)?;
    Ok(sol)
}

/// Add the constant per-session USBL bias `b ~ N(0, σ_b² I₂)` (north, east) to the
/// solution's horizontal covariance: the estimator ignores `b`, so its error is
/// `e₀ + G b` with `e₀` independent of `b` and `G = ∂x̂/∂b`, and the covariance grows by
/// `σ_b² G Gᵀ`. Without LBL every horizontal constraint is a USBL fix or relative, and a
/// common shift of all fixes shifts the whole track: `G = I` exactly (the DR georeferencing
/// median and the aided smoother alike). With LBL ranges used the beacons hold part of the
/// frame and `G` is measured by two more runs with every fix shifted by 1 mm north / east.
pub fn add_usbl_bias(
    sol: &mut NavSolution,
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    smooth: bool,
) -> Result<(), NavError> {
    let Some(sigma_b) = bundle.usbl_bias_sigma_m() else {
        return Ok(());
    };
    let used = sol.stats.init_usbl_fixes > 0 || sol.stats.usbl_used > 0;
    if !used || sigma_b <= 0.0 {
        return Ok(());
    }
    let s2 = sigma_b * sigma_b;
    if sol.mode == Mode::Dr || sol.stats.lbl_used == 0 {
        for p in &mut sol.covariance {
            p[(N, N)] += s2;
            p[(E, E)] += s2;
        }
        return Ok(());
    }
    const STEP_M: f64 = 1e-3;
    let runs = [[STEP_M, 0.0], [0.0, STEP_M]]
        .map(|d| filter_solution(bundle, frame, params, sol.mode, smooth, d));
    let [Ok(sn), Ok(se)] = runs else {
        let [a, b] = runs;
        a?;
        b?;
        return Ok(());
    };
    for (i, p) in sol.covariance.iter_mut().enumerate() {
        let (Some(x), Some(xn), Some(xe)) = (sol.state.get(i), sn.state.get(i), se.state.get(i))
        else {
            continue;
        };
        // G = [[∂n/∂b_n, ∂n/∂b_e], [∂e/∂b_n, ∂e/∂b_e]]
        let g = nalgebra::Matrix2::new(
            (xn[N] - x[N]) / STEP_M,
            (xe[N] - x[N]) / STEP_M,
            (xn[E] - x[E]) / STEP_M,
            (xe[E] - x[E]) / STEP_M,
        );
        let add = g * g.transpose() * s2;
        p[(N, N)] += add[(0, 0)];
        p[(N, E)] += add[(0, 1)];
        p[(E, N)] += add[(1, 0)];
        p[(E, E)] += add[(1, 1)];
    }
    Ok(())
}

/// [`run_filter`] without the USBL bias, with every USBL fix shifted by `usbl_shift_ne_m`.
fn filter_solution(
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    mode: Mode,
    smooth: bool,
    usbl_shift_ne_m: [f64; 2],
) -> Result<NavSolution, NavError> {
    // Plain DR: one pass from (0, 0), georeferenced afterwards by an exact shift. Otherwise
    // (aided, or smoothed) a georeferencing pre-pass gives the start.
    let shift = mode == Mode::Dr && !smooth;
    let prep = prepare(bundle, frame, params, !shift, usbl_shift_ne_m)?;
    let mut stats = NavStats {
        init_usbl_fixes: prep.init_fixes,
        ..NavStats::default()
    };
    let usbl = UsblInput {
        keep: &prep.usbl_keep,
        shift_ne_m: usbl_shift_ne_m,
    };
    let mut ev = build_events(bundle, frame, &prep.depth, params, mode, usbl, &mut stats);
    if mode == Mode::Aided {
        stats.usbl_rejected += prep.usbl_screened_out;
    }
    let pings = &bundle.pings.ping_time_s;
    for (i, t) in pings.iter().enumerate() {
        ev.push(Event {
            t: *t,
            obs: Obs::Ping(i as u32),
        });
    }
    let mut rel = vec![[0.0; 2]; if shift { prep.fixes.len() } else { 0 }];
    if shift {
        for (k, f) in prep.fixes.iter().enumerate() {
            ev.push(Event {
                t: f.0,
                obs: Obs::Fix(k as u32),
            });
        }
    }
    sort_events(&mut ev);
    // In aided mode the same USBL fixes enter as measurements, so the georeferenced start
    // only sets the linearisation point: its horizontal prior is the uninformative one
    // (using the georeferencing σ too would count every fix twice).
    let sigma_start = if mode == Mode::Aided && !prep.fixes.is_empty() {
        params.initial_position_sigma_m
    } else {
        prep.sigma_ne0
    };
    let mut eng = initial_engine(bundle, &prep.depth, params, prep.t0, prep.ne0, sigma_start);
    let n = pings.len();
    let mut state = vec![[0.0; DIM]; n];
    let mut covariance = vec![Mat12::zeros(); n];
    let mut node_of = vec![0usize; n];
    let setup = &prep.setup;
    let upd = |e: &mut Engine, c: Option<&mut CondAcc>, o: &Obs| apply(e, c, o, setup, &mut stats);
    let mut nodes = forward(&mut eng, &ev, smooth, None, upd, |e, o, node, _| match o {
        Obs::Ping(i) => {
            let i = *i as usize;
            if i < n {
                state[i] = e.x.into();
                covariance[i] = e.p;
                node_of[i] = node;
            }
        }
        Obs::Fix(k) => {
            if let Some(r) = rel.get_mut(*k as usize) {
                *r = [e.x[N], e.x[E]];
            }
        }
        _ => {}
    });
    if shift && !prep.fixes.is_empty() {
        let (c, s0) = georef_offset(&prep.fixes, &rel, bundle.meta.noise.usbl_m);
        for (x, p) in state.iter_mut().zip(covariance.iter_mut()) {
            let mut v = Vec12::from_column_slice(x);
            shift_horizontal(&mut v, Some(p), c, prep.sigma_ne0, s0);
            *x = v.into();
        }
    }
    if smooth {
        rts_smooth(&mut nodes, &eng.noise).map_err(|m| NavError::Numeric {
            session: bundle.meta.name.clone(),
            time_s: eng.t,
            message: m,
        })?;
        for i in 0..n {
            if let Some(nd) = nodes.get(node_of[i]) {
                state[i] = nd.x.into();
                covariance[i] = nd.p;
            }
        }
    }
    let mut warnings = prep.warnings;
    let counted = [
        (
            stats.dvl_no_bottom_lock,
            "dvl_no_bottom_lock",
            "nav/dvl.csv",
            format!(
                "{} DVL samples without bottom lock were skipped (longest DVL gap {:.1} s); the \
                 covariance grows through the gaps",
                stats.dvl_no_bottom_lock, stats.longest_dvl_gap_s
            ),
        ),
        (
            stats.usbl_rejected,
            "usbl_outliers",
            "nav/usbl.csv",
            format!(
                "{} USBL fixes rejected by the chi-square gate",
                stats.usbl_rejected
            ),
        ),
        (
            stats.lbl_rejected,
            "lbl_outliers",
            "nav/lbl.csv",
            format!(
                "{} LBL ranges rejected by the chi-square gate",
                stats.lbl_rejected
            ),
        ),
        (
            stats.lbl_unknown_beacon,
            "lbl_unknown_beacon",
            "nav/lbl.csv",
            format!(
                "{} LBL ranges to beacons not listed in session.toml [[lbl.beacons]] were skipped",
                stats.lbl_unknown_beacon
            ),
        ),
    ];
    for (count, code, file, message) in counted {
        if count > 0 {
            warnings.push(
                Warning::new(code, message)
                    .in_file(file)
                    .with_lines(count, Vec::new()),
            );
        }
    }
    Ok(NavSolution {
        mode,
        time_s: pings.clone(),
        state,
        covariance,
        stats,
        depth: prep.depth,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::NavParams;
    use crate::synth::{SynthConfig, generate};

    fn usbl_only() -> SynthConfig {
        SynthConfig {
            usbl_outlier_fraction: 0.0,
            rates_hz: [10.0, 5.0, 2.0, 0.1, 0.0, 2.0],
            ..SynthConfig::default()
        }
    }

    fn frame(c: &SynthConfig) -> LocalFrame {
        LocalFrame::new(c.origin_deg.0, c.origin_deg.1)
    }

    /// With USBL fixes only, the aided horizontal σ cannot beat averaging the fixes:
    /// `σ_usbl / √n` (the DR track between fixes only adds uncertainty). Counting the fixes
    /// twice (georeferenced start plus the same fixes as updates) gives ≈ 0.78 of it.
    #[test]
    fn aided_counts_each_usbl_fix_once() {
        let c = usbl_only();
        let (mut bundle, _) = generate(&c);
        bundle.meta.noise.usbl_bias_m = Some(0.0);
        let n = bundle.usbl.as_ref().map_or(0, |u| u.time_s.len()) as f64;
        assert!(n > 30.0, "{n} fixes");
        let sol = run_navigation(&bundle, &frame(&c), &NavParams::default(), Mode::Aided).unwrap();
        let bound = bundle.meta.noise.usbl_m / n.sqrt();
        for p in &sol.covariance {
            let s = p[(N, N)].sqrt();
            assert!(
                s >= 0.97 * bound,
                "σ_north {s} below the averaging bound {bound}"
            );
        }
        let mid = &sol.covariance[sol.covariance.len() / 2];
        assert!(
            mid[(N, N)].sqrt() <= 1.2 * bound,
            "{} vs {bound}",
            mid[(N, N)].sqrt()
        );
    }

    /// Without LBL, shifting every USBL fix shifts the whole aided (smoothed) and DR track by
    /// the same amount (`G = I`), so the bias adds exactly `σ_b²` to the horizontal variance;
    /// with LBL the beacons hold part of the frame (`0 < G < I`) and the measured `G` is used.
    #[test]
    fn usbl_bias_adds_g_sigma_g_to_the_horizontal_covariance() {
        let c = usbl_only();
        let (mut bundle, _) = generate(&c);
        let f = frame(&c);
        let p = NavParams::default();
        for mode in [Mode::Dr, Mode::Aided] {
            let smooth = mode == Mode::Aided;
            let base = filter_solution(&bundle, &f, &p, mode, smooth, [0.0; 2]).unwrap();
            let moved = filter_solution(&bundle, &f, &p, mode, smooth, [0.5, -0.25]).unwrap();
            for (a, b) in base.state.iter().zip(&moved.state) {
                assert!(
                    (b[N] - a[N] - 0.5).abs() < 1e-6,
                    "{mode:?} north {}",
                    b[N] - a[N]
                );
                assert!(
                    (b[E] - a[E] + 0.25).abs() < 1e-6,
                    "{mode:?} east {}",
                    b[E] - a[E]
                );
            }
            bundle.meta.noise.usbl_bias_m = Some(0.0);
            let without = run_filter(&bundle, &f, &p, mode, smooth).unwrap();
            bundle.meta.noise.usbl_bias_m = Some(3.0);
            let with = run_filter(&bundle, &f, &p, mode, smooth).unwrap();
            for (a, b) in without.covariance.iter().zip(&with.covariance) {
                assert!((b[(N, N)] - a[(N, N)] - 9.0).abs() < 1e-9);
                assert!((b[(E, E)] - a[(E, E)] - 9.0).abs() < 1e-9);
            }
        }
        // With LBL: part of the shift stays with the beacons.
        let c = SynthConfig {
            usbl_outlier_fraction: 0.0,
            lbl_outlier_fraction: 0.0,
            ..SynthConfig::default()
        };
        let (mut bundle, _) = generate(&c);
        bundle.meta.noise.usbl_bias_m = Some(0.0);
        let without = run_filter(&bundle, &f, &p, Mode::Aided, true).unwrap();
        assert!(without.stats.lbl_used > 0);
        bundle.meta.noise.usbl_bias_m = Some(3.0);
        let with = run_filter(&bundle, &f, &p, Mode::Aided, true).unwrap();
        let mid = without.covariance.len() / 2;
        let added = with.covariance[mid][(N, N)] - without.covariance[mid][(N, N)];
        assert!(added > 0.0 && added < 9.0 * 0.9, "added {added} m²");
    }

    /// A gross outlier as the very first fix (where the filter's own gate has no horizontal
    /// information yet) is caught by the pre-screen against the georeferenced DR track.
    #[test]
    fn first_fix_outlier_is_screened_out() {
        let c = usbl_only();
        let (clean, _) = generate(&c);
        let mut bad = clean.clone();
        if let Some(u) = bad.usbl.as_mut() {
            u.lat_deg[0] += 60.0 / 111_000.0; // 60 m north
        }
        let f = frame(&c);
        let p = NavParams::default();
        let a = run_navigation(&clean, &f, &p, Mode::Aided).unwrap();
        let b = run_navigation(&bad, &f, &p, Mode::Aided).unwrap();
        assert_eq!(b.stats.usbl_rejected, a.stats.usbl_rejected + 1);
        let (xa, xb) = (&a.state[0], &b.state[0]);
        let d = ((xa[N] - xb[N]).powi(2) + (xa[E] - xb[E]).powi(2)).sqrt();
        // dropping one of n fixes moves the average by about σ/n, far below 60/n
        let n = clean.usbl.as_ref().map_or(1, |u| u.time_s.len()) as f64;
        assert!(d < 30.0 / n, "start moved {d} m");
    }
}
