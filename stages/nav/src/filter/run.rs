//! The navigation run: the filter with the measurement set of a mode, smoothed or not,
//! sampled at ping times, georeferenced (plain DR: an exact shift of the run from `(0, 0)`,
//! see [`shift_horizontal`]) and with warnings for what it skipped or rejected.

use super::{
    CondAcc, Engine, Event, NavSolution, NavStats, Node, Obs, Prepared, SensorSetup, UsblInput,
    add_usbl_bias, apply, build_events, forward, georef_offset, initial_engine, prepare,
    rts_smooth, shift_horizontal, sort_events,
};
use crate::model::{Mat12, Vec12};
use crate::{Mode, NavError, NavParams};
use nalgebra::Vector3;
use seachange_core::geodesy::LocalFrame;
use seachange_core::stage::Warning;
use seachange_core::state::{DIM, E, N};
use seachange_survey::Bundle;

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

/// [`run_filter`] without the USBL bias, with every USBL fix shifted by `usbl_shift_ne_m`.
pub(super) fn filter_solution(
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
    let fix_marks: &[(f64, Vector3<f64>)] = if shift { &prep.fixes } else { &[] };
    push_marks(&mut ev, pings, fix_marks);
    sort_events(&mut ev);
    let sigma_start = start_sigma(mode, &prep, params);
    let mut eng = initial_engine(bundle, &prep.depth, params, prep.t0, prep.ne0, sigma_start);
    let (mut samples, rel, mut nodes) = sample_forward(
        &mut eng,
        &ev,
        smooth,
        &prep.setup,
        &mut stats,
        pings.len(),
        fix_marks.len(),
    );
    if shift && !prep.fixes.is_empty() {
        let (c, s0) = georef_offset(&prep.fixes, &rel, bundle.meta.noise.usbl_m);
        samples.shift_horizontal(c, prep.sigma_ne0, s0);
    }
    if smooth {
        rts_smooth(&mut nodes, &eng.noise).map_err(|m| NavError::Numeric {
            session: bundle.meta.name.clone(),
            time_s: eng.t,
            message: m,
        })?;
        samples.resample(&nodes);
    }
    let mut warnings = prep.warnings;
    warnings.extend(count_warnings(&stats));
    Ok(NavSolution {
        mode,
        time_s: pings.clone(),
        state: samples.state,
        covariance: samples.covariance,
        stats,
        depth: prep.depth,
        warnings,
    })
}

/// Add a ping mark per ping time and a fix mark per georeferencing fix.
fn push_marks(ev: &mut Vec<Event>, pings: &[f64], fixes: &[(f64, Vector3<f64>)]) {
    for (i, t) in pings.iter().enumerate() {
        ev.push(Event {
            t: *t,
            obs: Obs::Ping(i as u32),
        });
    }
    for (k, f) in fixes.iter().enumerate() {
        ev.push(Event {
            t: f.0,
            obs: Obs::Fix(k as u32),
        });
    }
}

/// The horizontal 1-σ at the start. In aided mode the same USBL fixes enter as measurements,
/// so the georeferenced start only sets the linearisation point: its horizontal prior is the
/// uninformative one (using the georeferencing σ too would count every fix twice).
fn start_sigma(mode: Mode, prep: &Prepared, params: &NavParams) -> f64 {
    if mode == Mode::Aided && !prep.fixes.is_empty() {
        params.initial_position_sigma_m
    } else {
        prep.sigma_ne0
    }
}

/// The state and covariance at each ping time, and the forward node each was taken at.
#[derive(Debug, Clone, PartialEq)]
struct Samples {
    state: Vec<[f64; DIM]>,
    covariance: Vec<Mat12>,
    node_of: Vec<usize>,
}

impl Samples {
    fn new(n: usize) -> Self {
        Samples {
            state: vec![[0.0; DIM]; n],
            covariance: vec![Mat12::zeros(); n],
            node_of: vec![0usize; n],
        }
    }

    /// Georeference every sample ([`shift_horizontal`]).
    fn shift_horizontal(&mut self, c: [f64; 2], s_run: f64, s0: f64) {
        for (x, p) in self.state.iter_mut().zip(self.covariance.iter_mut()) {
            let mut v = Vec12::from_column_slice(x);
            shift_horizontal(&mut v, Some(p), c, s_run, s0);
            *x = v.into();
        }
    }

    /// Replace every sample by its (smoothed) node.
    fn resample(&mut self, nodes: &[Node]) {
        for i in 0..self.state.len() {
            if let Some(nd) = nodes.get(self.node_of[i]) {
                self.state[i] = nd.x.into();
                self.covariance[i] = nd.p;
            }
        }
    }
}

/// The forward pass, sampled at the `n_pings` ping marks; the horizontal position at the
/// `n_fixes` fix marks; the nodes when `keep_history`.
fn sample_forward(
    eng: &mut Engine,
    ev: &[Event],
    keep_history: bool,
    setup: &SensorSetup,
    stats: &mut NavStats,
    n_pings: usize,
    n_fixes: usize,
) -> (Samples, Vec<[f64; 2]>, Vec<Node>) {
    let n = n_pings;
    let mut samples = Samples::new(n);
    let mut rel = vec![[0.0; 2]; n_fixes];
    let upd = |e: &mut Engine, c: Option<&mut CondAcc>, o: &Obs| apply(e, c, o, setup, stats);
    let nodes = forward(eng, ev, keep_history, None, upd, |e, o, node, _| match o {
        Obs::Ping(i) => {
            let i = *i as usize;
            if i < n {
                samples.state[i] = e.x.into();
                samples.covariance[i] = e.p;
                samples.node_of[i] = node;
            }
        }
        Obs::Fix(k) => {
            if let Some(r) = rel.get_mut(*k as usize) {
                *r = [e.x[N], e.x[E]];
            }
        }
        _ => {}
    });
    (samples, rel, nodes)
}

/// One warning per non-zero count of skipped or rejected samples.
fn count_warnings(stats: &NavStats) -> Vec<Warning> {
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
    let mut warnings = Vec::new();
    for (count, code, file, message) in counted {
        if count > 0 {
            warnings.push(
                Warning::new(code, message)
                    .in_file(file)
                    .with_lines(count, Vec::new()),
            );
        }
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::NavParams;
    use seachange_nav_testkit::synth::{SynthConfig, generate};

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

    #[test]
    fn count_warnings_reports_only_what_happened() {
        assert!(count_warnings(&NavStats::default()).is_empty());
        let st = NavStats {
            dvl_no_bottom_lock: 3,
            longest_dvl_gap_s: 12.34,
            lbl_unknown_beacon: 2,
            ..NavStats::default()
        };
        let w = count_warnings(&st);
        let codes: Vec<&str> = w.iter().map(|w| w.code.as_str()).collect();
        assert_eq!(codes, ["dvl_no_bottom_lock", "lbl_unknown_beacon"]);
        assert_eq!((w[0].count, w[1].count), (3, 2));
        assert_eq!(w[0].file.as_deref(), Some("nav/dvl.csv"));
        assert!(
            w[0].message.contains("longest DVL gap 12.3 s"),
            "{}",
            w[0].message
        );
    }

    #[test]
    fn marks_are_pings_then_fixes_in_order() {
        let mut ev = Vec::new();
        let fixes = [(0.5, Vector3::zeros()), (1.5, Vector3::zeros())];
        push_marks(&mut ev, &[1.0, 2.0, 3.0], &fixes);
        let obs: Vec<(f64, Obs)> = ev.iter().map(|e| (e.t, e.obs)).collect();
        assert_eq!(
            obs,
            [
                (1.0, Obs::Ping(0)),
                (2.0, Obs::Ping(1)),
                (3.0, Obs::Ping(2)),
                (0.5, Obs::Fix(0)),
                (1.5, Obs::Fix(1)),
            ]
        );
    }

    #[test]
    fn samples_shift_and_resample_from_their_nodes() {
        let mut s = Samples::new(2);
        s.state[1][N] = 1.0;
        s.covariance[1] = Mat12::identity();
        s.shift_horizontal([10.0, -5.0], 1.0, 2.0);
        assert_eq!((s.state[1][N], s.state[1][E]), (11.0, -5.0));
        assert_eq!(
            (s.covariance[1][(N, N)], s.covariance[1][(2, 2)]),
            (4.0, 1.0)
        );
        let mut x = Vec12::zeros();
        x[N] = 42.0;
        let nodes = [Node {
            t: 0.0,
            x,
            p: Mat12::identity() * 3.0,
        }];
        s.node_of = vec![0, 7];
        s.resample(&nodes);
        assert_eq!(s.state[0][N], 42.0);
        assert_eq!(s.covariance[0][(0, 0)], 3.0);
        // no node 7: the filtered sample stays
        assert_eq!(s.state[1][N], 11.0);
    }
}
