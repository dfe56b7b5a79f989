//! Monte-Carlo calibration of SLAM's horizontal 1-σ (from the graph's marginals): the mean
//! horizontal NEES `eₙ²/σₙ² + eₑ²/σₑ²` of `navigation_slam` over independently seeded
//! simulations of one session (expectation 2 when calibrated; one session is about one χ²₂
//! draw, see `seachange_nav::calibration`). Also prints the DR solution's for comparison.
//!
//! `cargo run --release -p seachange-slam --example slam_nees_monte_carlo -- [runs] [scenario] [session]`
//! (defaults: 20 runs of the built-in `demo` scenario's `pre-small`).

use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_nav::NavParams;
use seachange_sim::{Scenario, Truth, simulate_session};
use seachange_slam::slam::{SlamParams, run_slam};

/// Mean horizontal NEES with the table's per-axis σ, and horizontal RMS, against truth.
fn nees(nav: &NavTable, truth: &Truth) -> (f64, f64) {
    let (mut s, mut q, mut n) = (0.0, 0.0, 0usize);
    for i in 0..nav.len() {
        let Some(p) = truth.pose_at(nav.time_s[i]) else {
            continue;
        };
        let (en, ee) = (nav.north_m[i] - p.north_m, nav.east_m[i] - p.east_m);
        let (sn, se) = (nav.sigma_north_m[i], nav.sigma_east_m[i]);
        if sn > 0.0 && se > 0.0 {
            s += en * en / (sn * sn) + ee * ee / (se * se);
            q += en * en + ee * ee;
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    (s / n, (q / n).sqrt())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let runs: u64 = args.get(1).map_or(Ok(20), |s| s.parse())?;
    let name = args.get(2).map_or("demo", String::as_str);
    let session = args.get(3).map_or("pre-small", String::as_str);
    let mut scenario = Scenario::builtin(name)?;
    // Fewer beams keep each run short; submaps and registration still see the terrain.
    scenario.sensors.sonar.beams = scenario.sensors.sonar.beams.min(128);
    let (mut slam, mut dr) = (Vec::new(), Vec::new());
    for seed in 1..=runs {
        let (bundle, truth) = simulate_session(&scenario, session, seed)?;
        let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
        let r = run_slam(
            &bundle,
            &frame,
            &NavParams::default(),
            &SlamParams::default(),
        )?;
        slam.push(nees(&r.navigation, &truth));
        dr.push(nees(&r.dead_reckoning, &truth));
    }
    println!("scenario {name}, session {session}, {runs} seeds (sonar thinned to ≤ 128 beams)");
    println!("| solution | mean NEES | ± s.e. | median | mean horiz. RMS (m) |");
    println!("|---|---:|---:|---:|---:|");
    for (label, v) in [("slam", &slam), ("dr", &dr)] {
        let n = v.len() as f64;
        let m = v.iter().map(|x| x.0).sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x.0 - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
        let mut s: Vec<f64> = v.iter().map(|x| x.0).collect();
        s.sort_by(f64::total_cmp);
        let med = s.get(s.len() / 2).copied().unwrap_or(f64::NAN);
        let rms = v.iter().map(|x| x.1).sum::<f64>() / n;
        println!(
            "| {label} | {m:.2} | {:.2} | {med:.2} | {rms:.3} |",
            sd / n.sqrt()
        );
    }
    Ok(())
}
