//! Proofs of the conditional-factor construction (issue 4, items 1–4): the chain of prior,
//! conditionals and information factors, solved densely by the oracle
//! (`seachange_nav_testkit::oracle`), reproduces the Kalman filter at every SLAM time and the
//! RTS smoother over the whole chain.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use seachange_core::frames::wrap_pi;
use seachange_core::geodesy::LocalFrame;
use seachange_nav::engine::{CondAcc, Engine};
use seachange_nav::factors::{
    ConditionalFactor, GaussianPrior, chain_from_events, conditional_chain,
};
use seachange_nav::filter::{Event, Obs, sort_events, update_both};
use seachange_nav::model::{Mat12, ProcessNoise, Vec12, process_cov, transition};
use seachange_nav::{Mode, NavParams};
use seachange_nav_testkit::oracle::{ChainLink, ChainSolution};
use seachange_nav_testkit::synth::{SynthConfig, generate};

/// The oracle's solve of `prior` and `factors` (each factor as a [`ChainLink`]).
fn solve_chain(
    prior: &GaussianPrior,
    factors: &[ConditionalFactor],
    use_info: bool,
) -> Option<ChainSolution> {
    let links: Vec<ChainLink> = factors
        .iter()
        .map(|f| ChainLink {
            phi: f.phi,
            u: f.u,
            sigma: f.sigma,
            lin_from: f.lin_from,
            lin_to: f.lin_to,
            info_delta: f.info_in_delta(),
        })
        .collect();
    seachange_nav_testkit::oracle::solve_chain(&prior.mean, &prior.covariance, &links, use_info)
}

fn rel(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

fn relm(a: &Mat12, b: &Mat12) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

fn dv(x: &Vec12) -> DVector<f64> {
    DVector::from_column_slice(x.as_slice())
}

struct LinMeas {
    h: SMatrix<f64, 3, 12>,
    z: SVector<f64, 3>,
    r: SMatrix<f64, 3, 3>,
}

/// The linear-Gaussian test problem: 400 steps of a random walk of the constant-velocity
/// model, each with a 3-row measurement — "absolute" rows (depth, angles), "velocity" rows, or
/// random dense rows. Returns the measurement times and the measurements.
fn linear_problem(rng: &mut ChaCha8Rng, noise: &ProcessNoise) -> (Vec<f64>, Vec<LinMeas>) {
    let mut truth = Vec12::zeros();
    truth[2] = 10.0;
    truth[6] = 0.2;
    let mut times = Vec::new();
    let mut meas = Vec::new();
    let mut t = 0.0;
    for j in 0..400 {
        let dt = rng.gen_range(0.05..0.6);
        t += dt;
        let w = nalgebra::Cholesky::new(process_cov(noise, dt) + Mat12::identity() * 1e-14)
            .map(|c| c.l() * Vec12::from_fn(|_, _| rng.gen_range(-1.7..1.7)))
            .unwrap();
        truth = transition(dt) * truth + w;
        let h = measurement_rows(rng, j);
        let r = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::<f64, 3>::new(0.01, 0.02, 0.015));
        let z = h * truth + SVector::<f64, 3>::from_fn(|_, _| rng.gen_range(-0.1..0.1));
        times.push(t);
        meas.push(LinMeas { h, z, r });
    }
    (times, meas)
}

/// Measurement rows of step `j`: absolute (depth, roll, heading), velocity-like, or dense.
fn measurement_rows(rng: &mut ChaCha8Rng, j: usize) -> SMatrix<f64, 3, 12> {
    let mut h = SMatrix::<f64, 3, 12>::zeros();
    match j % 3 {
        0 => {
            h[(0, 2)] = 1.0;
            h[(1, 3)] = 1.0;
            h[(2, 5)] = 1.0;
        }
        1 => {
            for r in 0..3 {
                for c in 6..12 {
                    h[(r, c)] = rng.gen_range(-1.0..1.0);
                }
                h[(r, 4)] = rng.gen_range(-0.3..0.3);
            }
        }
        _ => {
            for r in 0..3 {
                for c in 2..12 {
                    h[(r, c)] = rng.gen_range(-1.0..1.0);
                }
            }
        }
    }
    h
}

/// One `Custom(j)` event per measurement and one `Slam(k)` mark per SLAM time, sorted.
fn linear_events(times: &[f64], slam: &[f64]) -> Vec<Event> {
    let mut ev: Vec<Event> = times
        .iter()
        .enumerate()
        .map(|(j, t)| Event {
            t: *t,
            obs: Obs::Custom(j as u32),
        })
        .collect();
    for (k, t) in slam.iter().enumerate() {
        ev.push(Event {
            t: *t,
            obs: Obs::Slam(k as u32),
        });
    }
    sort_events(&mut ev);
    ev
}

type DenseNode = (f64, DVector<f64>, DMatrix<f64>);

/// A dense filter run: the estimates at the SLAM marks, the node history (one per distinct
/// time) and the node of each mark.
struct DenseRun {
    at_slam: Vec<(DVector<f64>, DMatrix<f64>)>,
    hist: Vec<DenseNode>,
    slam_node: Vec<usize>,
}

/// An independent textbook Kalman filter (dense matrices) over the same events.
fn dense_kf(
    ev: &[Event],
    meas: &[LinMeas],
    x0: &Vec12,
    p0: &Mat12,
    noise: &ProcessNoise,
) -> DenseRun {
    let f_of = |dt: f64| DMatrix::from_column_slice(12, 12, transition(dt).as_slice());
    let q_of = |dt: f64| DMatrix::from_column_slice(12, 12, process_cov(noise, dt).as_slice());
    let mut x = dv(x0);
    let mut p = DMatrix::from_column_slice(12, 12, p0.as_slice());
    let mut tc = 0.0;
    let mut kf_at_slam = Vec::new();
    let mut hist: Vec<DenseNode> = Vec::new();
    let mut slam_node = Vec::new();
    let mut have = false;
    for e in ev {
        if e.t > tc {
            if have {
                hist.push((tc, x.clone(), p.clone()));
            }
            let dt = e.t - tc;
            x = f_of(dt) * &x;
            p = f_of(dt) * &p * f_of(dt).transpose() + q_of(dt);
            tc = e.t;
        }
        have = true;
        match e.obs {
            Obs::Custom(j) => {
                let m = &meas[j as usize];
                let h = DMatrix::from_column_slice(3, 12, m.h.as_slice());
                let r = DMatrix::from_column_slice(3, 3, m.r.as_slice());
                let s = &h * &p * h.transpose() + r;
                let k = &p * h.transpose() * s.try_inverse().unwrap();
                let z = DVector::from_column_slice(m.z.as_slice());
                x = &x + &k * (z - &h * &x);
                p = (DMatrix::identity(12, 12) - &k * &h) * &p;
                p = (&p + p.transpose()) * 0.5;
            }
            Obs::Slam(_) => {
                kf_at_slam.push((x.clone(), p.clone()));
                slam_node.push(hist.len());
            }
            _ => {}
        }
    }
    hist.push((tc, x.clone(), p.clone()));
    DenseRun {
        at_slam: kf_at_slam,
        hist,
        slam_node,
    }
}

/// The textbook RTS smoother (dense inverse) over the dense filter's history.
fn dense_rts(hist: &[DenseNode], noise: &ProcessNoise) -> Vec<DenseNode> {
    let f_of = |dt: f64| DMatrix::from_column_slice(12, 12, transition(dt).as_slice());
    let q_of = |dt: f64| DMatrix::from_column_slice(12, 12, process_cov(noise, dt).as_slice());
    let mut sm = hist.to_vec();
    for k in (0..sm.len() - 1).rev() {
        let dt = sm[k + 1].0 - sm[k].0;
        let f = f_of(dt);
        let xp = &f * &sm[k].1;
        let pp = &f * &sm[k].2 * f.transpose() + q_of(dt);
        let c = &sm[k].2 * f.transpose() * pp.clone().try_inverse().unwrap();
        let xs = &sm[k].1 + &c * (&sm[k + 1].1 - xp);
        let ps = &sm[k].2 + &c * (&sm[k + 1].2 - pp) * c.transpose();
        sm[k].1 = xs;
        sm[k].2 = ps;
    }
    sm
}

/// Proof 1: linear-Gaussian model; prior + conditionals + information factors = KF at every
/// SLAM time (truncated graph) and = RTS (whole graph), to 1e-9 relative.
#[test]
fn proof1_linear_gaussian_equivalence() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let noise = ProcessNoise::from_sigmas([0.05, 0.05, 0.02, 0.0005, 0.0005, 0.0005]);
    let (times, meas) = linear_problem(&mut rng, &noise);
    let t_end = times[times.len() - 1];
    let slam: Vec<f64> = (0..=12)
        .map(|k| 0.4 + k as f64 * (t_end - 0.4) / 12.0)
        .collect();
    let ev = linear_events(&times, &slam);
    let x0 = Vec12::from_fn(|i, _| if i == 2 { 9.5 } else { 0.0 });
    let p0 = Mat12::from_diagonal(&Vec12::from_fn(|i, _| if i < 6 { 4.0 } else { 0.25 }));
    let mut eng = Engine {
        x: x0,
        p: p0,
        t: 0.0,
        noise,
    };
    let upd = |e: &mut Engine, c: Option<&mut CondAcc>, o: &Obs| {
        if let Obs::Custom(j) = o {
            let m = &meas[*j as usize];
            let nu = m.z - m.h * e.x;
            update_both(e, c, nu, m.h, m.r, None);
        }
    };
    let (prior, factors, _, _) = chain_from_events(&mut eng, &ev, f64::INFINITY, upd);
    let prior = prior.unwrap();
    let DenseRun {
        at_slam: kf_at_slam,
        hist,
        slam_node,
    } = dense_kf(&ev, &meas, &x0, &p0, &noise);
    let sm = dense_rts(&hist, &noise);

    // Proof 3: one variable per SLAM time, every Σ_k SPD.
    assert_eq!(factors.len() + 1, slam.len());
    for f in &factors {
        assert!((f.sigma - f.sigma.transpose()).norm() <= 1e-12 * f.sigma.norm());
        assert!(f.sigma.cholesky().is_some());
    }
    // Truncated graphs = KF.
    let mut worst_kf: f64 = 0.0;
    for k in 0..slam.len() {
        let sol = solve_chain(&prior, &factors[..k], true).unwrap();
        let (xk, pk) = &kf_at_slam[k];
        let pm = Mat12::from_column_slice(pk.as_slice());
        worst_kf = worst_kf
            .max(rel(&dv(&sol.mean[k]), xk))
            .max(relm(&sol.covariance[k], &pm));
    }
    assert!(worst_kf < 1e-9, "graph vs KF: {worst_kf:e}");
    // Whole graph = RTS.
    let sol = solve_chain(&prior, &factors, true).unwrap();
    let mut worst_rts: f64 = 0.0;
    for k in 0..slam.len() {
        let (_, xs, ps) = &sm[slam_node[k]];
        let pm = Mat12::from_column_slice(ps.as_slice());
        worst_rts = worst_rts
            .max(rel(&dv(&sol.mean[k]), xs))
            .max(relm(&sol.covariance[k], &pm));
    }
    assert!(worst_rts < 1e-9, "graph vs RTS: {worst_rts:e}");
    // Without the information factors the chain is NOT the filter (the plain
    // (Φ, u, Σ) factor loses the interval's information about x_k).
    let plain = solve_chain(&prior, &factors, false).unwrap();
    let k = slam.len() / 2;
    let (_, xs, _) = &sm[slam_node[k]];
    assert!(rel(&dv(&plain.mean[k]), xs) > 1e-6);
    println!("proof 1: max rel. difference graph–KF {worst_kf:.2e}, graph–RTS {worst_rts:.2e}");
}

fn small_survey() -> (
    seachange_survey::Bundle,
    seachange_nav_testkit::synth::SynthTruth,
    LocalFrame,
) {
    let cfg = SynthConfig {
        duration_s: 300.0,
        dropouts_s: vec![(100.0, 12.0)],
        ..SynthConfig::default()
    };
    let (b, t) = generate(&cfg);
    (b, t, LocalFrame::new(cfg.origin_deg.0, cfg.origin_deg.1))
}

fn data_end(b: &seachange_survey::Bundle) -> f64 {
    [
        b.attitude.time_s.last(),
        b.dvl.time_s.last(),
        b.depth.time_s.last(),
        b.pings.ping_time_s.last(),
    ]
    .into_iter()
    .flatten()
    .fold(f64::NEG_INFINITY, |a, b| a.max(*b))
}

/// Relative difference of an estimate from a reference state, angles wrapped.
fn state_diff(a: &Vec12, b: &[f64; 12]) -> f64 {
    let mut d = a - Vec12::from_column_slice(b);
    for i in 3..6 {
        d[i] = wrap_pi(d[i]);
    }
    d.norm() / Vec12::from_column_slice(b).norm()
}

/// The worst relative difference of the truncated chains from the DR EKF at every SLAM time,
/// and of the whole chain from the EKF's RTS smoother (independent runs of the navigation
/// filter sampled at the SLAM times).
fn chain_vs_filter(
    bundle: &seachange_survey::Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    slam: &[f64],
    prior: &GaussianPrior,
    factors: &[ConditionalFactor],
) -> (f64, f64) {
    let mut b2 = bundle.clone();
    b2.pings.ping_time_s = slam.to_vec();
    b2.pings.ping_start = vec![0; slam.len() + 1];
    let filt = seachange_nav::filter::run_filter(&b2, frame, params, Mode::Dr, false).unwrap();
    let smooth = seachange_nav::filter::run_filter(&b2, frame, params, Mode::Dr, true).unwrap();
    let mut worst_kf: f64 = 0.0;
    for k in 0..slam.len() {
        let sol = solve_chain(prior, &factors[..k], true).unwrap();
        worst_kf = worst_kf
            .max(state_diff(&sol.mean[k], &filt.state[k]))
            .max(relm(&sol.covariance[k], &filt.covariance[k]));
    }
    let sol = solve_chain(prior, factors, true).unwrap();
    let mut worst_rts: f64 = 0.0;
    for k in 0..slam.len() {
        worst_rts = worst_rts
            .max(state_diff(&sol.mean[k], &smooth.state[k]))
            .max(relm(&sol.covariance[k], &smooth.covariance[k]));
    }
    (worst_kf, worst_rts)
}

/// Linearisation error of factor `f`: start the nonlinear filter (Σ = 0) from `x̄_k + δ`
/// (δ = (0.5 m, 0.05 m, 0.3°, 2°, 0.05 m/s) times each scale) and compare its end state with
/// `Φ(x̄_k + δ) + u`.
fn linearisation_errors(
    bundle: &seachange_survey::Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    f: &ConditionalFactor,
    scales: &[f64],
) -> Vec<Vec12> {
    let setup = seachange_nav::filter::sensor_setup(bundle, frame, params);
    let prep = seachange_nav::filter::prepare(bundle, frame, params, false, [0.0; 2]).unwrap();
    let mut st = seachange_nav::NavStats::default();
    let mut all = seachange_nav::filter::build_events(
        bundle,
        frame,
        &prep.depth,
        params,
        Mode::Dr,
        seachange_nav::filter::UsblInput::default(),
        &mut st,
    );
    sort_events(&mut all);
    let mut errs = Vec::new();
    for &scale in scales {
        let mut d = Vec12::zeros();
        d[0] = 0.5 * scale;
        d[2] = 0.05 * scale;
        d[3] = 0.3f64.to_radians() * scale;
        d[5] = 2f64.to_radians() * scale;
        d[6] = 0.05 * scale;
        let mut eng = Engine {
            x: f.lin_from + d,
            p: Mat12::zeros(),
            t: f.from_time_s,
            noise: seachange_nav::filter::process_noise(params),
        };
        let ev: Vec<Event> = all
            .iter()
            .filter(|e| e.t > f.from_time_s && e.t <= f.to_time_s)
            .copied()
            .collect();
        let mut st2 = seachange_nav::NavStats::default();
        seachange_nav::filter::forward(
            &mut eng,
            &ev,
            false,
            None,
            |e, c, o| seachange_nav::filter::apply(e, c, o, &setup, &mut st2),
            |_, _, _, _| {},
        );
        eng.predict_to(f.to_time_s);
        let lin = f.phi * (f.lin_from + d) + f.u;
        let mut e = eng.x - lin;
        for i in 3..6 {
            e[i] = wrap_pi(e[i]);
        }
        errs.push(e);
    }
    errs
}

/// Proof 2 (nonlinear model, small simulated survey): the chain reproduces the DR EKF at every
/// SLAM time and the EKF's RTS smoother (all with the same linearisation) to 1e-9, and the
/// linear factor matches the nonlinear conditional filter to second order in the deviation
/// from the linearisation point.
#[test]
fn proof2_nonlinear_survey() {
    let (bundle, _, frame) = small_survey();
    let params = NavParams::default();
    let t0 = bundle.attitude.time_s[0];
    let t_end = data_end(&bundle);
    let mut slam: Vec<f64> = (0..14).map(|k| t0 + 3.0 + k as f64 * 21.0).collect();
    slam.push(t_end);
    let chain = conditional_chain(&bundle, &frame, &params, &slam).unwrap();
    assert_eq!(chain.factors.len() + 1, slam.len());
    for f in &chain.factors {
        assert!(f.sigma.cholesky().is_some(), "Σ not SPD");
    }
    let (worst_kf, worst_rts) = chain_vs_filter(
        &bundle,
        &frame,
        &params,
        &slam,
        &chain.initial_prior,
        &chain.factors,
    );
    println!("proof 2: graph–EKF {worst_kf:.2e}, graph–EKF-RTS {worst_rts:.2e}");
    assert!(worst_kf < 1e-9, "{worst_kf:e}");
    assert!(worst_rts < 1e-9, "{worst_rts:e}");

    let errs = linearisation_errors(&bundle, &frame, &params, &chain.factors[4], &[1.0, 0.5]);
    let pos = |e: &Vec12| (e[0].powi(2) + e[1].powi(2) + e[2].powi(2)).sqrt();
    let ang = |e: &Vec12| (e[3].powi(2) + e[4].powi(2) + e[5].powi(2)).sqrt();
    println!(
        "proof 2 linearisation: δ = (0.5 m, 0.05 m, 0.3°, 2°, 0.05 m/s): pos {:.2e} m ang {:.2e} rad; \
         δ/2: pos {:.2e} m ang {:.2e} rad",
        pos(&errs[0]),
        ang(&errs[0]),
        pos(&errs[1]),
        ang(&errs[1])
    );
    // Stated tolerance: 5 mm and 1e-4 rad for this δ, and second order (halving δ quarters it).
    assert!(pos(&errs[0]) < 5e-3 && ang(&errs[0]) < 1e-4);
    assert!(pos(&errs[1]) < 0.35 * pos(&errs[0]) + 1e-6);
}

/// Proof 4: the diagonal of Φ against the interval length.
#[test]
fn proof4_phi_diagonal_table() {
    let (bundle, _, frame) = small_survey();
    let params = NavParams::default();
    let t = seachange_nav::phi_table::phi_table(&bundle, &frame, &params, &[1.0, 5.0, 20.0, 100.0])
        .unwrap();
    assert_eq!(t.rows.len(), 4);
    for r in &t.rows {
        // north and east are never observed: purely relative.
        assert!((r.phi_diagonal[0] - 1.0).abs() < 1e-9 && (r.phi_diagonal[1] - 1.0).abs() < 1e-9);
    }
    println!("{}", t.to_markdown());
    let first = &t.rows[0].phi_diagonal;
    let last = &t.rows[3].phi_diagonal;
    for i in [2, 3, 4, 5] {
        assert!(last[i].abs() < 0.05, "state {i}: {}", last[i]);
        assert!(first[i].abs() + 1e-9 >= last[i].abs(), "state {i}");
    }
    // depth: clearly relative over 1 s, absolute over 100 s
    assert!(first[2] > 0.5);
    let csv = t.to_csv();
    assert!(csv.starts_with("interval_s,factors,phi_north_m,"));
    assert_eq!(csv.lines().count(), 5);
    println!("{}", t.to_markdown());
}

/// A prior of the right shape is returned for the first SLAM time.
#[test]
fn initial_prior_is_the_filter_at_t0() {
    let (bundle, _, frame) = small_survey();
    let t0 = bundle.attitude.time_s[0] + 10.0;
    let c = conditional_chain(&bundle, &frame, &NavParams::default(), &[t0, t0 + 5.0]).unwrap();
    let p: &GaussianPrior = &c.initial_prior;
    assert_eq!(p.time_s, t0);
    assert_eq!(c.filter_at_slam[0].mean, p.mean);
    assert!(p.covariance.cholesky().is_some());
    assert!(conditional_chain(&bundle, &frame, &NavParams::default(), &[t0, t0]).is_err());
    assert!(conditional_chain(&bundle, &frame, &NavParams::default(), &[t0 - 1e4]).is_err());
}

/// Dropouts and gaps: the covariance grows through a gap, nothing breaks, and it shrinks
/// again when the data come back; heading stays wrapped.
#[test]
fn gaps_grow_covariance_and_recover() {
    let cfg = SynthConfig {
        duration_s: 400.0,
        dropouts_s: vec![(100.0, 60.0)],
        ..SynthConfig::default()
    };
    let (mut b, _) = generate(&cfg);
    let frame = LocalFrame::new(cfg.origin_deg.0, cfg.origin_deg.1);
    // a 40-s gap in every sensor
    let t0 = seachange_nav_testkit::synth::T_START;
    let cut = |t: &f64| !(*t > t0 + 250.0 && *t < t0 + 290.0);
    let keep: Vec<bool> = b.attitude.time_s.iter().map(cut).collect();
    let filt = |v: &mut Vec<f64>, k: &[bool]| {
        let mut i = 0;
        v.retain(|_| {
            i += 1;
            k[i - 1]
        });
    };
    filt(&mut b.attitude.roll_deg, &keep);
    filt(&mut b.attitude.pitch_deg, &keep);
    filt(&mut b.attitude.heading_deg, &keep);
    filt(&mut b.attitude.time_s, &keep);
    let keep: Vec<bool> = b.depth.time_s.iter().map(cut).collect();
    filt(&mut b.depth.pressure_dbar, &keep);
    filt(&mut b.depth.time_s, &keep);
    let sol = seachange_nav::run_navigation(&b, &frame, &NavParams::default(), Mode::Dr).unwrap();
    let sig = |t: f64, i: usize| {
        let k = sol.time_s.iter().position(|x| *x >= t0 + t).unwrap();
        sol.covariance[k][(i, i)].sqrt()
    };
    // horizontal σ grows through the DVL dropout faster than along-track before it
    assert!(sig(159.0, 0).max(sig(159.0, 1)) > sig(99.0, 0).max(sig(99.0, 1)) + 0.01);
    // depth and heading σ grow through the all-sensor gap and recover after it
    assert!(sig(289.0, 2) > 5.0 * sig(249.0, 2));
    assert!(sig(289.0, 5) > 5.0 * sig(249.0, 5));
    assert!(sig(300.0, 2) < 0.5 * sig(289.0, 2));
    for x in &sol.state {
        assert!(x.iter().all(|v| v.is_finite()));
        assert!(x[5] > -std::f64::consts::PI && x[5] <= std::f64::consts::PI);
    }
    for p in &sol.covariance {
        assert!(p.cholesky().is_some());
    }
}
