//! SLAM through DVL bottom-lock dropouts over seeds (issue 19's measure): per seeded session of
//! a scenario with dropouts, the offset-removed horizontal RMS and maximum error of SLAM and DR,
//! the worst error in the minute after each dropout against the reported σ there (absolute, and
//! relative = less the session's common part), and the accepted links beyond the 99.73 % point
//! of their own covariance (and whether any touches a dropout submap).
//!
//! `cargo run --release -p seachange-slam --example dropouts_monte_carlo -- [runs] [scenario] [session]`
//! (defaults: 20 runs of `data/scenarios/dropouts.toml`'s `survey`; `MC_NO_DROPOUT_SPLIT=1` runs
//! the submap rules without the dropout handling, `MC_NO_SOLUTION_GATE=1` without the
//! post-solve link gate, for comparison; `MC_VERBOSE=1` lists the
//! links beyond 3σ with their distance in time to the nearest dropout).

use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_nav::NavParams;
use seachange_sim::{Scenario, Truth, simulate_session};
use seachange_slam::link_truth::accepted_link_errors;
use seachange_slam::slam::{SlamParams, run_slam};

/// Offset-removed horizontal errors per row.
fn errors(truth: &Truth, nav: &NavTable) -> Vec<(f64, f64)> {
    let mut e: Vec<(f64, f64, f64)> = Vec::new();
    for i in 0..nav.len() {
        if let Some(p) = truth.pose_at(nav.time_s[i]) {
            e.push((
                nav.time_s[i],
                nav.north_m[i] - p.north_m,
                nav.east_m[i] - p.east_m,
            ));
        }
    }
    let n = e.len().max(1) as f64;
    let (mn, me) = e
        .iter()
        .fold((0.0, 0.0), |a, x| (a.0 + x.1 / n, a.1 + x.2 / n));
    e.iter()
        .map(|x| (x.0, (x.1 - mn).hypot(x.2 - me)))
        .collect()
}

fn rms_max(e: &[(f64, f64)]) -> (f64, f64) {
    let n = e.len().max(1) as f64;
    let rms = (e.iter().map(|x| x.1 * x.1).sum::<f64>() / n).sqrt();
    (rms, e.iter().map(|x| x.1).fold(0.0, f64::max))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let runs: u64 = args.get(1).map_or(Ok(20), |s| s.parse())?;
    let default = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/scenarios/dropouts.toml"
    );
    let name = args.get(2).map_or(default, String::as_str);
    let session = args.get(3).map_or("survey", String::as_str);
    let scenario = Scenario::load(name)?;
    let mut params = SlamParams::default();
    params.submaps.split_at_dvl_dropouts = std::env::var("MC_NO_DROPOUT_SPLIT").is_err();
    params.solution_gate = std::env::var("MC_NO_SOLUTION_GATE").is_err();
    println!(
        "| seed | dropouts | DR rms / max (m) | SLAM rms / max (m) | max/rms | worst after-dropout |e|/σ_rel | links | beyond 3σ (DR frame) | beyond 3σ (unrotated truth) | to dropout submaps |"
    );
    println!("|---:|---:|---|---|---:|---:|---:|---:|---:|---:|");
    let (mut links, mut beyond, mut beyond_unrotated, mut ratios) = (0, 0, 0, Vec::new());
    for seed in 1..=runs {
        let (bundle, truth) = simulate_session(&scenario, session, seed)?;
        let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
        let r = run_slam(&bundle, &frame, &NavParams::default(), &params)?;
        let (es, ed) = (
            errors(&truth, &r.navigation),
            errors(&truth, &r.dead_reckoning),
        );
        let ((sr, sm), (dr, dm)) = (rms_max(&es), rms_max(&ed));
        let nav = &r.navigation;
        let s2 = |i: usize| nav.sigma_north_m[i].powi(2) + nav.sigma_east_m[i].powi(2);
        let common = (0..nav.len()).map(s2).fold(f64::INFINITY, f64::min);
        let mut worst: f64 = 0.0;
        for d in &r.dropouts {
            for (i, &(t, e)) in es.iter().enumerate() {
                if t >= d.end_s && t < d.end_s + 60.0 && i < nav.len() {
                    let rel = (s2(i) - common).max(1e-6).sqrt();
                    worst = worst.max(e / rel);
                }
            }
        }
        let truth_ned = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m, p.down_m]);
        // Judged in the DR frame (the truth rotated by the heading bias plus the DVL
        // misalignment, which no link can observe; `link_truth`), and against the unrotated
        // truth for comparison.
        let le = accepted_link_errors(&r, &truth_ned, truth.biases().dr_frame_rotation_rad());
        let b = le.iter().filter(|l| l.beyond_3_sigma()).count();
        let b_unrotated = accepted_link_errors(&r, &truth_ned, 0.0)
            .iter()
            .filter(|l| l.beyond_3_sigma())
            .count();
        let touching = le
            .iter()
            .filter(|l| r.submaps[l.a].dropout || r.submaps[l.b].dropout)
            .count();
        if std::env::var("MC_VERBOSE").is_ok() {
            let near = |k: usize| {
                let m = &r.submaps[k];
                r.dropouts
                    .iter()
                    .map(|d| {
                        let gap_after = m.first_time_s - d.end_s;
                        let gap_before = d.start_s - m.last_time_s;
                        gap_after.max(gap_before)
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            for l in le.iter().filter(|l| l.beyond_3_sigma()) {
                let yaw = |k: usize| {
                    r.submaps[k].origin[seachange_core::state::HEADING]
                        .to_degrees()
                        .rem_euclid(360.0)
                };
                // Spread of the DR error (truth − submap DR) over the submap's pings: the link
                // truth uses its mean.
                let spread = |k: usize| {
                    let m = &r.submaps[k];
                    let d = &r.submap_navigation;
                    let e: Vec<[f64; 2]> = (m.first_ping..m.end_ping)
                        .filter_map(|i| {
                            let t = truth_ned(d.time_s[i])?;
                            Some([t[0] - d.north_m[i], t[1] - d.east_m[i]])
                        })
                        .collect();
                    let span = |j: usize| {
                        let (lo, hi) = e.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| {
                            (a.0.min(v[j]), a.1.max(v[j]))
                        });
                        hi - lo
                    };
                    (span(0), span(1), m.last_time_s - m.first_time_s)
                };
                println!(
                    "  seed {seed} link {}-{} d2 {:.1} error [{:.3} {:.3}] m; seconds to nearest dropout: {:.0} / {:.0}; headings {:.0} / {:.0} deg",
                    l.a,
                    l.b,
                    l.d2,
                    l.error[0],
                    l.error[1],
                    near(l.a),
                    near(l.b),
                    yaw(l.a),
                    yaw(l.b)
                );
                if let Some(k) = r.links.iter().find(|k| k.a == l.a && k.b == l.b) {
                    let g = &k.registration;
                    println!(
                        "    registration: distinctiveness {:.2} (scores {:.2e} / {:.2e} m²), overlap {} cells ({:.0} %), rank {}, σ [{:.3} {:.3}] m, residual rms {:.3} m, round {}, solver weight {:.2}",
                        g.distinctiveness,
                        g.best_score_m2,
                        g.second_score_m2,
                        g.overlap_cells,
                        100.0 * g.overlap_fraction,
                        g.rank,
                        g.sigma[0],
                        g.sigma[1],
                        g.residual_rms_m,
                        k.round,
                        k.solver_weight
                    );
                }
                let (sa, sb) = (spread(l.a), spread(l.b));
                println!(
                    "    DR error spread within a: [{:.3} {:.3}] m over {:.0} s; b: [{:.3} {:.3}] m over {:.0} s",
                    sa.0, sa.1, sa.2, sb.0, sb.1, sb.2
                );
            }
        }
        links += le.len();
        beyond += b;
        beyond_unrotated += b_unrotated;
        ratios.push(sm / sr);
        println!(
            "| {seed} | {} | {dr:.3} / {dm:.3} | {sr:.3} / {sm:.3} | {:.1} | {worst:.1} | {} | {b} | {b_unrotated} | {touching} |",
            r.dropouts.len(),
            sm / sr,
            le.len()
        );
    }
    ratios.sort_by(f64::total_cmp);
    println!(
        "median max/rms {:.2}; accepted links beyond 3σ: {beyond} of {links} ({:.2} %) in the DR frame, {beyond_unrotated} ({:.2} %) against the unrotated truth",
        ratios.get(ratios.len() / 2).copied().unwrap_or(f64::NAN),
        100.0 * beyond as f64 / links.max(1) as f64,
        100.0 * beyond_unrotated as f64 / links.max(1) as f64
    );
    Ok(())
}
