#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Navigation accuracy against simulated truth: the crate's own synthetic survey (fast, always
//! run) and the project simulator's demo scenario (`#[ignore]`, run with `--ignored`).

use nalgebra::Matrix2;
use seachange_core::frames::wrap_pi;
use seachange_core::geodesy::LocalFrame;
use seachange_nav::{Mode, NavParams, NavSolution, run_navigation};
use seachange_survey::Bundle;

#[derive(Debug)]
struct Accuracy {
    distance_m: f64,
    drift_final_pct: f64,
    drift_max_pct: f64,
    horizontal_rms_m: f64,
    depth_bias_m: f64,
    depth_rms_about_bias_m: f64,
    heading_bias_deg: f64,
    heading_rms_about_bias_deg: f64,
    nees_horizontal: f64,
}

/// Truth as (time, [n, e, d, roll, pitch, heading]).
fn evaluate(sol: &NavSolution, truth: &dyn Fn(f64) -> Option<[f64; 6]>) -> Accuracy {
    let mut e0: Option<[f64; 2]> = None;
    let mut prev: Option<[f64; 6]> = None;
    let (mut dist, mut drift_max, mut drift_final) = (0.0, 0.0_f64, 0.0);
    let (mut h2, mut nees, mut n) = (0.0, 0.0, 0usize);
    let mut dz = Vec::new();
    let mut dh = Vec::new();
    for ((t, x), p) in sol.time_s.iter().zip(&sol.state).zip(&sol.covariance) {
        let Some(tr) = truth(*t) else { continue };
        if let Some(pv) = prev {
            dist += ((tr[0] - pv[0]).powi(2) + (tr[1] - pv[1]).powi(2)).sqrt();
        }
        prev = Some(tr);
        let e = [x[0] - tr[0], x[1] - tr[1]];
        let base = *e0.get_or_insert(e);
        let drift = ((e[0] - base[0]).powi(2) + (e[1] - base[1]).powi(2)).sqrt();
        drift_max = drift_max.max(drift);
        drift_final = drift;
        h2 += e[0] * e[0] + e[1] * e[1];
        let ph = Matrix2::new(p[(0, 0)], p[(0, 1)], p[(1, 0)], p[(1, 1)]);
        let ev = nalgebra::Vector2::new(e[0], e[1]);
        nees += (ev.transpose() * ph.try_inverse().unwrap() * ev)[(0, 0)];
        n += 1;
        dz.push(x[2] - tr[2]);
        dh.push(wrap_pi(x[5] - tr[5]));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let rms_about = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    Accuracy {
        distance_m: dist,
        drift_final_pct: 100.0 * drift_final / dist,
        drift_max_pct: 100.0 * drift_max / dist,
        horizontal_rms_m: (h2 / n as f64).sqrt(),
        depth_bias_m: mean(&dz),
        depth_rms_about_bias_m: rms_about(&dz),
        heading_bias_deg: mean(&dh).to_degrees(),
        heading_rms_about_bias_deg: rms_about(&dh).to_degrees(),
        nees_horizontal: nees / n as f64,
    }
}

fn report(name: &str, a: &Accuracy, sol: &NavSolution) {
    println!(
        "{name}: distance {:.1} m | drift final {:.3} % max {:.3} % of distance | horiz RMS {:.3} m | \
         depth bias {:+.4} m, RMS about bias {:.4} m | heading bias {:+.4}°, RMS about bias {:.4}° | \
         mean horiz NEES {:.2} | usbl used {} rejected {} | lbl used {} rejected {}",
        a.distance_m,
        a.drift_final_pct,
        a.drift_max_pct,
        a.horizontal_rms_m,
        a.depth_bias_m,
        a.depth_rms_about_bias_m,
        a.heading_bias_deg,
        a.heading_rms_about_bias_deg,
        a.nees_horizontal,
        sol.stats.usbl_used,
        sol.stats.usbl_rejected,
        sol.stats.lbl_used,
        sol.stats.lbl_rejected
    );
}

fn run_both(
    bundle: &Bundle,
    frame: &LocalFrame,
    truth: &dyn Fn(f64) -> Option<[f64; 6]>,
) -> (Accuracy, Accuracy) {
    let params = NavParams::default();
    let dr = run_navigation(bundle, frame, &params, Mode::Dr).unwrap();
    let ai = run_navigation(bundle, frame, &params, Mode::Aided).unwrap();
    let a = evaluate(&dr, truth);
    let b = evaluate(&ai, truth);
    report("dr", &a, &dr);
    report("aided", &b, &ai);
    (a, b)
}

#[test]
fn synthetic_survey_accuracy() {
    use seachange_nav_testkit::synth::{SynthConfig, T_START, generate, true_state};
    let cfg = SynthConfig {
        duration_s: 1200.0,
        seed: 3,
        dropouts_s: vec![(100.0, 12.0), (500.0, 8.0)],
        ..SynthConfig::default()
    };
    let (bundle, _) = generate(&cfg);
    let frame = LocalFrame::new(cfg.origin_deg.0, cfg.origin_deg.1);
    let c2 = cfg.clone();
    let truth = move |t: f64| {
        let x = true_state(&c2, t - T_START);
        Some([x[0], x[1], x[2], x[3], x[4], x[5]])
    };
    let (dr, ai) = run_both(&bundle, &frame, &truth);
    // Depth after corrections: ≤ 3 cm RMS around the constant sensor bias; the bias is found.
    assert!(dr.depth_rms_about_bias_m <= 0.03, "{dr:?}");
    assert!((dr.depth_bias_m - cfg.depth_bias_m).abs() < 0.02, "{dr:?}");
    // Heading: the attitude sensor's bias shows up, its noise is averaged.
    assert!(
        (dr.heading_bias_deg - cfg.heading_bias_deg).abs() < 0.05,
        "{dr:?}"
    );
    assert!(dr.heading_rms_about_bias_deg < 0.1, "{dr:?}");
    // DR drift: scale 0.2 %, misalignment + heading bias 0.1° (dropouts on straight lines).
    assert!(dr.drift_max_pct < 0.5, "{dr:?}");
    // Aided: consistent with the LBL/USBL noise.
    assert!(ai.horizontal_rms_m < 2.0, "{ai:?}");
    // Calibrated DR uncertainty (one georeferencing draw: loose bounds).
    assert!(
        dr.nees_horizontal > 0.2 && dr.nees_horizontal < 8.0,
        "{dr:?}"
    );
}

#[test]
#[ignore = "simulates the demo scenario (tens of seconds)"]
fn demo_scenario_accuracy() {
    let sc = seachange_sim::Scenario::builtin("demo").unwrap();
    let frame = LocalFrame::new(sc.site.origin_lat_deg, sc.site.origin_lon_deg);
    for session in ["pre-large", "pre-small", "post"] {
        let (bundle, truth) = seachange_sim::simulate_session(&sc, session, 1).unwrap();
        println!("== {session}: biases {:?}", truth.biases);
        let tr = |t: f64| {
            truth.pose_at(t).map(|p| {
                [
                    p.north_m,
                    p.east_m,
                    p.down_m,
                    p.roll_rad,
                    p.pitch_rad,
                    p.heading_rad,
                ]
            })
        };
        let t0 = std::time::Instant::now();
        let (dr, ai) = run_both(&bundle, &frame, &tr);
        println!(
            "   (both modes in {:.2} s, debug build)",
            t0.elapsed().as_secs_f64()
        );
        assert!(dr.depth_rms_about_bias_m <= 0.03, "{dr:?}");
        // One session is about one χ²₂ draw of its NEES (constant georeferencing offset):
        // only gross miscalibration is visible here; see `nees_calibrated_over_seeds`.
        for a in [&dr, &ai] {
            assert!(a.nees_horizontal < 15.0, "{session}: {a:?}");
        }
    }
}

/// Calibration over independent sessions: the demo scenario's three sessions, 12 seeds each
/// (sonar thinned to 4 beams; only navigation is evaluated). The mean NEES over 36 sessions has
/// a standard error of about 0.35 when calibrated (expectation 2).
#[test]
#[ignore = "36 simulated sessions (about a minute in release)"]
fn nees_calibrated_over_seeds() {
    let mut sc = seachange_sim::Scenario::builtin("demo").unwrap();
    sc.sensors.sonar.beams = 4;
    let frame = LocalFrame::new(sc.site.origin_lat_deg, sc.site.origin_lon_deg);
    let params = NavParams::default();
    let mut nees = [Vec::new(), Vec::new()];
    let sessions: Vec<String> = sc.sessions.iter().map(|s| s.name.clone()).collect();
    for session in &sessions {
        for seed in 101..=112 {
            let (bundle, truth) = seachange_sim::simulate_session(&sc, session, seed).unwrap();
            for (k, mode) in [Mode::Dr, Mode::Aided].into_iter().enumerate() {
                let sol = run_navigation(&bundle, &frame, &params, mode).unwrap();
                let (v, _) = seachange_nav::horizontal_nees(&sol, |t| {
                    truth.pose_at(t).map(|p| [p.north_m, p.east_m])
                })
                .unwrap();
                nees[k].push(v);
            }
        }
    }
    for (k, label) in ["dr", "aided"].into_iter().enumerate() {
        let mean = nees[k].iter().sum::<f64>() / nees[k].len() as f64;
        println!(
            "{label}: mean horizontal NEES over {} sessions {mean:.2}",
            nees[k].len()
        );
        assert!(
            (1.0..=4.0).contains(&mean),
            "{label}: {mean} ({:?})",
            nees[k]
        );
    }
}

/// The committed CI scenario (`data/scenarios/tiny.toml`): two ~6-minute sessions, USBL on
/// both, LBL on `pre`.
fn tiny_scenario() -> seachange_sim::Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/scenarios/tiny.toml"
    );
    seachange_sim::Scenario::load(path).unwrap()
}

/// χ² quantile for `k` degrees of freedom at the standard-normal quantile `z`
/// (Wilson–Hilferty; within 1 % of the exact value for k ≥ 10 at the 0.5 %/99.5 % points).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Standard-normal 99.5 % point: the two-sided 99 % band.
const Z_99: f64 = 2.575_829;

/// CI-sized version of `demo_scenario_accuracy`: the tiny scenario's two sessions, both
/// modes. Per-session accuracy against truth and the error against the filter's own σ.
#[test]
fn tiny_scenario_accuracy() {
    let mut sc = tiny_scenario();
    sc.sensors.sonar.beams = 4;
    let frame = LocalFrame::new(sc.site.origin_lat_deg, sc.site.origin_lon_deg);
    for (session, seed) in [("pre", 7), ("post", 8)] {
        let (bundle, truth) = seachange_sim::simulate_session(&sc, session, seed).unwrap();
        println!("== {session}: biases {:?}", truth.biases);
        let tr = |t: f64| {
            truth.pose_at(t).map(|p| {
                [
                    p.north_m,
                    p.east_m,
                    p.down_m,
                    p.roll_rad,
                    p.pitch_rad,
                    p.heading_rad,
                ]
            })
        };
        let (dr, ai) = run_both(&bundle, &frame, &tr);
        for a in [&dr, &ai] {
            // Depth after corrections within 1 cm RMS about the sensor bias (measured 4–6 mm),
            // the bias itself recovered within 5 mm.
            assert!(a.depth_rms_about_bias_m <= 0.01, "{session}: {a:?}");
            assert!(
                (a.depth_bias_m - truth.biases.depth_bias_m).abs() <= 0.005,
                "{session}: {a:?} vs {:?}",
                truth.biases
            );
            // Heading: the attitude sensor's bias (not observable), its noise averaged.
            assert!(
                (a.heading_bias_deg - truth.biases.heading_bias_deg).abs() <= 0.05,
                "{session}: {a:?}"
            );
            assert!(a.heading_rms_about_bias_deg <= 0.15, "{session}: {a:?}");
            // Drift inside the DVL error model (≈ 0.5 % worst case).
            assert!(a.drift_max_pct <= 0.5, "{session}: {a:?}");
            // One session is one draw of the georeferencing error: its NEES must be a
            // plausible single χ²₂ draw (99.9 %: 13.8); a σ scaled ×3 gives NEES/9.
            assert!(
                a.nees_horizontal > 0.02 && a.nees_horizontal < 13.8,
                "{session}: {a:?}"
            );
        }
    }
}

/// CI-sized version of `nees_calibrated_over_seeds`: the tiny scenario's two sessions over
/// `NEES_CI_SEEDS` seeds (sonar thinned to 4 beams). A session is about one χ²₂ draw of its
/// time-averaged horizontal NEES, so the sum over K sessions of a calibrated filter is about
/// χ²(2K): the mean must lie in that distribution's two-sided 99 % band, computed from K.
/// A σ scaled ×3 (NEES ÷ 9) or ÷2 (NEES × 4) falls outside it.
#[test]
fn nees_calibrated_over_seeds_ci() {
    let seeds: u64 = std::env::var("NEES_CI_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(NEES_CI_SEEDS);
    let mut sc = tiny_scenario();
    sc.sensors.sonar.beams = 4;
    let frame = LocalFrame::new(sc.site.origin_lat_deg, sc.site.origin_lon_deg);
    let params = NavParams::default();
    let mut nees = [Vec::new(), Vec::new()];
    for session in ["pre", "post"] {
        for seed in 201..201 + seeds {
            let (bundle, truth) = seachange_sim::simulate_session(&sc, session, seed).unwrap();
            for (k, mode) in [Mode::Dr, Mode::Aided].into_iter().enumerate() {
                let sol = run_navigation(&bundle, &frame, &params, mode).unwrap();
                let (v, _) = seachange_nav::horizontal_nees(&sol, |t| {
                    truth.pose_at(t).map(|p| [p.north_m, p.east_m])
                })
                .unwrap();
                nees[k].push(v);
            }
        }
    }
    for (k, label) in ["dr", "aided"].into_iter().enumerate() {
        let n = nees[k].len() as f64;
        let mean = nees[k].iter().sum::<f64>() / n;
        let dof = 2.0 * n;
        let (lo, hi) = (chi2_quantile(dof, -Z_99) / n, chi2_quantile(dof, Z_99) / n);
        println!(
            "{label}: mean horizontal NEES over {n} sessions {mean:.3} (99 % band for χ²({dof})/{n}: [{lo:.3}, {hi:.3}]); sessions {:.2?}",
            nees[k]
        );
        assert!(
            (lo..=hi).contains(&mean),
            "{label}: mean NEES {mean} outside [{lo}, {hi}] ({:?})",
            nees[k]
        );
    }
}

/// Seeds per session in the CI NEES test.
const NEES_CI_SEEDS: u64 = 8;
