//! Monte-Carlo calibration of SLAM's horizontal 1-σ (from the graph's marginals): the mean
//! horizontal NEES `eₙ²/σₙ² + eₑ²/σₑ²` of `navigation_slam` over independently seeded
//! simulations of one session (expectation 2 when calibrated; one session is about one χ²₂
//! draw, see `seachange_nav::calibration`). Also prints the DR solution's for comparison, and
//! the fraction of accepted registration links whose error against truth lies beyond the
//! χ² 99.73 % point ("3σ") of their own covariance for their rank (target ≤ 1 %).
//!
//! `cargo run --release -p seachange-slam --example slam_nees_monte_carlo -- [runs] [scenario] [session]`
//! (defaults: 20 runs of the built-in `demo` scenario's `pre-small`; `MC_BEAMS=N` thins the sonar).

use seachange_core::geodesy::LocalFrame;
use seachange_nav::NavParams;
use seachange_sim::evaluate::{horizontal_rigid_fit, nav_metrics};
use seachange_sim::{Scenario, Truth, simulate_session};
use seachange_slam::link_truth::accepted_link_errors;
use seachange_slam::slam::{SlamParams, SlamResult, run_slam};

/// Accepted links and those beyond the 99.73 % point, judged against truth in the DR frame
/// (rotated by the session's heading bias plus DVL misalignment,
/// [`seachange_slam::link_truth`]).
fn link_calibration(r: &SlamResult, truth: &Truth) -> (usize, usize) {
    let truth_ned = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m, p.down_m]);
    let errors = accepted_link_errors(r, &truth_ned, truth.biases().dr_frame_rotation_rad());
    let verbose = std::env::var("MC_VERBOSE").is_ok();
    let mut beyond = 0;
    for le in errors.iter().filter(|le| le.beyond_3_sigma()) {
        beyond += 1;
        if verbose {
            println!(
                "link {}-{} rank {} d2 {:.1} error [{:.3} {:.3} {:.3}] m",
                le.a, le.b, le.rank, le.d2, le.error[0], le.error[1], le.error[2]
            );
        }
    }
    (errors.len(), beyond)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let runs: u64 = args.get(1).map_or(Ok(20), |s| s.parse())?;
    let name = args.get(2).map_or("demo", String::as_str);
    let session = args.get(3).map_or("pre-small", String::as_str);
    let mut scenario = Scenario::builtin(name)?;
    // MC_BEAMS=N thins the sonar for speed (registration then sees sparser submaps and accepts
    // fewer links; the default keeps the scenario's sonar).
    if let Some(b) = std::env::var("MC_BEAMS").ok().and_then(|v| v.parse().ok()) {
        scenario.sensors.sonar.beams = b;
    }
    let mut params = SlamParams::default();
    // MC_MIN_SIGMA_M=x overrides the registration's per-direction σ floor (diagnostics).
    if let Some(v) = std::env::var("MC_MIN_SIGMA_M")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.registration.min_sigma_m = v;
    }
    // MC_FINE_AMBIGUITY_M=x overrides the finest-level ambiguity search radius (0: off).
    if let Some(v) = std::env::var("MC_FINE_AMBIGUITY_M")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.registration.fine_ambiguity_radius_m = v;
    }
    // MC_CELL_M=x overrides the submaps' finest cell (diagnostics).
    if let Some(v) = std::env::var("MC_CELL_M").ok().and_then(|v| v.parse().ok()) {
        params.submaps.cell_m = v;
    }
    let (mut slam, mut dr) = (Vec::new(), Vec::new());
    let (mut links, mut beyond) = (0usize, 0usize);
    let (mut shape_slam, mut shape_dr) = (0.0, 0.0);
    for seed in 1..=runs {
        let (bundle, truth) = simulate_session(&scenario, session, seed)?;
        let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
        let r = run_slam(&bundle, &frame, &NavParams::default(), &params)?;
        let (a, b) = link_calibration(&r, &truth);
        links += a;
        beyond += b;
        for (nav, shape, out) in [
            (&r.navigation, &mut shape_slam, &mut slam),
            (&r.dead_reckoning, &mut shape_dr, &mut dr),
        ] {
            let m = nav_metrics(&truth, nav)?;
            out.push((m.horizontal_nees_mean, m.horizontal_rms_m));
            *shape += horizontal_rigid_fit(&truth, nav).map_or(f64::NAN, |f| f.rms_m) / runs as f64;
        }
    }
    println!(
        "scenario {name}, session {session}, {runs} seeds, {} beams",
        scenario.sensors.sonar.beams
    );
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
    println!(
        "mean shape RMS (best rigid transform removed): SLAM {:.2} cm, DR {:.2} cm",
        100.0 * shape_slam,
        100.0 * shape_dr
    );
    println!(
        "accepted links beyond the 99.73 % point of their own covariance: {beyond} of {links} ({:.2} %)",
        100.0 * beyond as f64 / links.max(1) as f64
    );
    Ok(())
}
