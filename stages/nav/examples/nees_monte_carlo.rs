//! Monte-Carlo calibration of the navigation uncertainty: the mean horizontal NEES of the DR
//! and aided solutions over many independently seeded simulations of a scenario's sessions.
//!
//! One session gives essentially *one* draw of its horizontal error (the USBL georeferencing
//! offset is constant over the dive), so a single session's time-averaged NEES is close to a
//! single χ²₂ sample (exponential, mean 2: 5 % of calibrated sessions exceed 6). Calibration is
//! judged over runs: the mean over K runs has a standard error of about 2/√K.
//!
//! `cargo run --release -p seachange-nav --example nees_monte_carlo -- [runs] [scenario]`
//! (defaults: 40 runs of the built-in `demo` scenario; the sonar is thinned to 4 beams because
//! only navigation is evaluated).

use seachange_core::geodesy::LocalFrame;
use seachange_nav::{Mode, NavParams, horizontal_nees, run_navigation};
use seachange_sim::Scenario;

fn stats(v: &[f64]) -> (f64, f64, f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let median = s.get(s.len() / 2).copied().unwrap_or(f64::NAN);
    let above6 = v.iter().filter(|x| **x > 6.0).count() as f64 / n;
    (mean, sd / n.sqrt(), median, above6)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let runs: u64 = args.get(1).map_or(Ok(40), |s| s.parse())?;
    let name = args.get(2).map_or("demo", String::as_str);
    let mut sc = Scenario::builtin(name)?;
    sc.sensors.sonar.beams = 4;
    // Diagnostics: switch error sources off one at a time.
    let off = |k: &str| std::env::var(k).is_ok_and(|v| v == "1");
    if off("MC_NO_USBL_OUTLIERS") {
        sc.sensors.errors.usbl_outlier_fraction = 0.0;
    }
    if off("MC_NO_LBL") {
        sc.sessions.iter_mut().for_each(|s| s.lbl = false);
    }
    if off("MC_NO_BIASES") {
        sc.sensors.errors.heading_bias_deg = 0.0;
        sc.sensors.errors.dvl_misalignment_deg = 0.0;
        sc.sensors.errors.dvl_scale_error = 0.0;
    }
    if off("MC_EXACT_BEACONS") {
        sc.sensors.errors.beacon_position_error_m = 0.0;
    }
    let frame = LocalFrame::new(sc.site.origin_lat_deg, sc.site.origin_lon_deg);
    let params = NavParams::default();
    let sessions: Vec<String> = sc.sessions.iter().map(|s| s.name.clone()).collect();
    println!(
        "scenario {name}, {runs} seeds per session; mean horizontal NEES (expectation 2 if calibrated)"
    );
    println!(
        "| session | mode | runs | mean NEES | ± s.e. | median | runs > 6 | mean horiz. RMS (m) |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    let mut all: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for session in &sessions {
        let mut per_mode: [Vec<(f64, f64)>; 2] = [Vec::new(), Vec::new()];
        for seed in 1..=runs {
            let (bundle, truth) = seachange_sim::simulate_session(&sc, session, seed)?;
            for (k, mode) in [Mode::Dr, Mode::Aided].into_iter().enumerate() {
                let sol = run_navigation(&bundle, &frame, &params, mode)?;
                if let Some(v) =
                    horizontal_nees(&sol, |t| truth.pose_at(t).map(|p| [p.north_m, p.east_m]))
                {
                    per_mode[k].push(v);
                }
            }
        }
        for (k, label) in ["dr", "aided"].into_iter().enumerate() {
            let v: Vec<f64> = per_mode[k].iter().map(|x| x.0).collect();
            let rms = per_mode[k].iter().map(|x| x.1).sum::<f64>() / v.len().max(1) as f64;
            all[k].extend(&v);
            let (m, se, med, a6) = stats(&v);
            println!(
                "| {session} | {label} | {} | {m:.2} | {se:.2} | {med:.2} | {:.0} % | {rms:.3} |",
                v.len(),
                100.0 * a6
            );
        }
    }
    for (k, label) in ["dr", "aided"].into_iter().enumerate() {
        let (m, se, med, a6) = stats(&all[k]);
        println!(
            "| all | {label} | {} | {m:.2} | {se:.2} | {med:.2} | {:.0} % | |",
            all[k].len(),
            100.0 * a6
        );
    }
    Ok(())
}
