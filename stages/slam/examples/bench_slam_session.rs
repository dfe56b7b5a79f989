//! Speed benchmark: one whole session through SLAM (dead reckoning and conditional factors,
//! georeferencing, submaps, candidate pairs, registration rounds, graph solves, corrected
//! navigation at every ping).
//!
//! `cargo run --release -p seachange-slam --example bench_slam_session -- [scenario] [session] [threads]`
//! (default: the built-in `monterrey` scenario, session `pre`: about 10 M soundings).
//! Prints wall and CPU time (own utime + stime from /proc/self/stat) and the accuracy of the
//! result against the simulated truth.

use seachange_core::cputime::process_cpu_s as cpu_s;
use seachange_core::geodesy::LocalFrame;
use seachange_nav::NavParams;
use seachange_sim::evaluate::nav_metrics;
use seachange_sim::{Scenario, simulate_session};
use seachange_slam::slam::{SlamParams, run_slam};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("monterrey", String::as_str);
    let session = args.get(2).map_or("pre", String::as_str);
    if let Some(n) = args.get(3) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.parse()?)
            .build_global()?;
    }
    let scenario = Scenario::builtin(name)?;
    let t = Instant::now();
    let (bundle, truth) = simulate_session(&scenario, session, 1)?;
    let t_sim = t.elapsed().as_secs_f64();
    let soundings = bundle.pings.range_m.len();
    let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
    let (c0, t0) = (cpu_s(), Instant::now());
    let r = run_slam(
        &bundle,
        &frame,
        &NavParams::default(),
        &SlamParams::default(),
    )?;
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
    let accepted = r.links.iter().filter(|l| l.registration.accepted()).count();
    // Horizontal RMS against truth after removing the best constant offset.
    let rms = nav_metrics(&truth, &r.navigation)?.horizontal_rms_offset_removed_m;
    let rms_dr = nav_metrics(&truth, &r.dead_reckoning)?.horizontal_rms_offset_removed_m;
    println!(
        "| scenario | session | pings | soundings | submaps | links accepted / registered | rounds | threads | SLAM wall s | SLAM CPU s | simulate s | horiz. RMS, offset removed: SLAM / DR |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {name} | {session} | {} | {soundings} | {} | {accepted} / {} | {} | {} | {wall:.2} | {cpu:.2} | {t_sim:.1} | {:.1} / {:.1} cm |",
        bundle.pings.ping_time_s.len(),
        r.submaps.len(),
        r.links.len(),
        r.rounds,
        rayon::current_num_threads(),
        100.0 * rms,
        100.0 * rms_dr
    );
    Ok(())
}
