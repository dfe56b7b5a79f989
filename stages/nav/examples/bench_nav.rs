//! Speed benchmark: a 2-hour dive's navigation (≈ 130 k measurements) through the DR filter,
//! the aided filter + RTS smoother, and the conditional factors.
//!
//! `cargo run --release -p seachange-nav --example bench_nav`

use seachange_core::cputime::process_cpu_s as cpu_s;
use seachange_core::geodesy::LocalFrame;
use seachange_nav::{Mode, NavParams, conditional_chain, run_navigation};
use seachange_nav_testkit::synth::{SynthConfig, generate};
use std::time::Instant;

/// Best wall time and mean CPU time of `n` runs.
fn best_of<T>(n: usize, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let mut best = f64::INFINITY;
    let c0 = cpu_s();
    let mut out = f();
    for _ in 0..n {
        let t = Instant::now();
        out = f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best, (cpu_s() - c0) / (n + 1) as f64, out)
}

fn main() {
    let cfg = SynthConfig {
        duration_s: 7200.0,
        // attitude 10 Hz, DVL 5 Hz, depth 2 Hz, USBL 0.1 Hz, LBL 1 Hz, pings 5 Hz
        rates_hz: [10.0, 5.0, 2.0, 0.1, 1.0, 5.0],
        line_length_m: 60.0,
        ..SynthConfig::default()
    };
    let (bundle, _) = generate(&cfg);
    let frame = LocalFrame::new(cfg.origin_deg.0, cfg.origin_deg.1);
    let params = NavParams::default();
    let nmeas_dr =
        bundle.attitude.time_s.len() + bundle.dvl.time_s.len() + bundle.depth.time_s.len();
    let nmeas_aid = nmeas_dr
        + bundle.usbl.as_ref().map_or(0, |u| u.time_s.len())
        + bundle.lbl.as_ref().map_or(0, |l| l.time_s.len());
    // SLAM times every 10 s (one submap origin per ~1.5 m at 0.15 m/s).
    let t0 = bundle.attitude.time_s[0];
    let slam: Vec<f64> = (0..720).map(|k| t0 + 1.0 + 10.0 * k as f64).collect();
    let (t_dr, c_dr, dr) = best_of(3, || run_navigation(&bundle, &frame, &params, Mode::Dr));
    let (t_ai, c_ai, ai) = best_of(3, || run_navigation(&bundle, &frame, &params, Mode::Aided));
    let (t_f, c_f, ch) = best_of(3, || conditional_chain(&bundle, &frame, &params, &slam));
    let (Ok(dr), Ok(ai), Ok(ch)) = (dr, ai, ch) else {
        eprintln!("navigation failed");
        std::process::exit(1);
    };
    println!(
        "2-hour dive: {} pings, {} DR measurements, {} aided measurements",
        bundle.pings.len(),
        nmeas_dr,
        nmeas_aid
    );
    println!("| step | measurements | outputs | wall s (best of 3) | CPU s (mean of 4) |");
    println!("|---|---|---|---|---|");
    println!(
        "| DR filter (depth, georeferencing, EKF) | {nmeas_dr} | {} poses | {t_dr:.3} | {c_dr:.3} |",
        dr.time_s.len()
    );
    println!(
        "| aided filter + RTS smoother | {nmeas_aid} | {} poses | {t_ai:.3} | {c_ai:.3} |",
        ai.time_s.len()
    );
    println!(
        "| conditional factors (720 SLAM times) | {nmeas_dr} | {} factors | {t_f:.3} | {c_f:.3} |",
        ch.factors.len()
    );
    println!(
        "| DR filter + factors | | | {:.3} | {:.3} |",
        t_dr + t_f,
        c_dr + c_f
    );
}
