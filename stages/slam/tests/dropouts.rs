#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! SLAM through DVL bottom-lock dropouts (CI-sized; the 20-seed version is the
//! `dropouts_monte_carlo` example): on a session with four dropouts of 8–25 s the worst
//! offset-removed error stays near the RMS, where the submap rules without dropout handling
//! fail locally; a session without dropouts is unchanged bit for bit.

use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_nav::NavParams;
use seachange_sim::{Scenario, Truth, simulate_session};
use seachange_slam::link_truth::accepted_link_errors;
use seachange_slam::slam::{SlamParams, run_slam};

fn scenario() -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/scenarios/dropouts.toml"
    );
    Scenario::load(path).unwrap()
}

/// Offset-removed horizontal RMS and maximum error.
fn rms_max(truth: &Truth, nav: &NavTable) -> (f64, f64) {
    let e: Vec<[f64; 2]> = (0..nav.len())
        .filter_map(|i| {
            let p = truth.pose_at(nav.time_s[i])?;
            Some([nav.north_m[i] - p.north_m, nav.east_m[i] - p.east_m])
        })
        .collect();
    let n = e.len() as f64;
    let m = e
        .iter()
        .fold([0.0; 2], |a, x| [a[0] + x[0] / n, a[1] + x[1] / n]);
    let d: Vec<f64> = e.iter().map(|x| (x[0] - m[0]).hypot(x[1] - m[1])).collect();
    let rms = (d.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    (rms, d.iter().copied().fold(0.0, f64::max))
}

fn slam(scenario: &Scenario, seed: u64, split: bool) -> (NavTable, Truth, usize) {
    let (bundle, truth) = simulate_session(scenario, "survey", seed).unwrap();
    let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
    let mut p = SlamParams::default();
    p.submaps.split_at_dvl_dropouts = split;
    let r = run_slam(&bundle, &frame, &NavParams::default(), &p).unwrap();
    assert!(r.submaps.iter().all(|m| !m.dropout || m.surface.is_none()));
    (r.navigation, truth, r.dropouts.len())
}

/// No local failure: the worst error within 16 cm and within 3.5× the session's RMS.
fn bounded(rms: f64, max: f64) -> bool {
    max <= 0.16 && max <= 3.5 * rms
}

#[test]
fn no_local_failure_after_dvl_dropouts() {
    let s = scenario();
    let (nav, truth, dropouts) = slam(&s, 2, true);
    assert_eq!(dropouts, 4);
    let (rms, max) = rms_max(&truth, &nav);
    println!("with dropout handling: rms {rms:.3} m, max {max:.3} m");
    assert!(bounded(rms, max), "rms {rms:.3} max {max:.3}");
    // Seed 2 (2026-12-18): 0.132 m at 4.3 cm RMS; with the body velocity held through each
    // dropout instead of interpolated between its ends 0.192 m at 5.1 cm (3.8×), and without
    // the dropout handling 0.28 m at 5 cm RMS (2.2 m on the forward filter's shapes): the check
    // above fails on both.
    let (nav, truth, _) = slam(&s, 2, false);
    let (rms0, max0) = rms_max(&truth, &nav);
    println!("without: rms {rms0:.3} m, max {max0:.3} m");
    assert!(!bounded(rms0, max0), "rms {rms0:.3} max {max0:.3}");
}

#[test]
fn sessions_without_dropouts_are_unchanged() {
    let mut s = scenario();
    s.sensors.errors.dvl_dropouts_per_hour = 0.0;
    let (a, _, n) = slam(&s, 3, true);
    assert_eq!(n, 0);
    let (b, _, _) = slam(&s, 3, false);
    assert_eq!(a, b);
}

/// Accepted links and those beyond their 3σ point against truth in the DR frame.
fn links_beyond_3_sigma(scenario: &Scenario, seed: u64, p: &SlamParams) -> (usize, usize) {
    let (bundle, truth) = simulate_session(scenario, "survey", seed).unwrap();
    let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
    let r = run_slam(&bundle, &frame, &NavParams::default(), p).unwrap();
    let truth_ned = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m, p.down_m]);
    let e = accepted_link_errors(&r, &truth_ned, truth.biases().dr_frame_rotation_rad());
    (e.len(), e.iter().filter(|l| l.beyond_3_sigma()).count())
}

#[test]
fn the_depth_gate_refuses_wrong_matches_after_dropouts() {
    // Seed 2 (2026-12-18): 19 accepted links, none beyond 3σ; without the depth gate 21, two
    // of them 22–46 cm off with a 2 cm σ, both at depth offsets 4–8 cm from the pressure depth.
    // (The solution gate, off here, would reject both as well.)
    let s = scenario();
    let depth_only = SlamParams {
        solution_gate: false,
        ..SlamParams::default()
    };
    let (links, beyond) = links_beyond_3_sigma(&s, 2, &depth_only);
    println!("with the depth gate: {beyond} of {links} beyond 3σ");
    assert!(links >= 15 && beyond == 0, "{beyond} of {links}");
    let no_gate = SlamParams {
        depth_gate_chi2: 0.0,
        ..depth_only
    };
    let (links0, beyond0) = links_beyond_3_sigma(&s, 2, &no_gate);
    println!("without: {beyond0} of {links0}");
    assert!(beyond0 >= 1, "{beyond0} of {links0}");
}

#[test]
fn the_solution_gate_rejects_links_the_solution_contradicts() {
    // Seed 3 (2026-12-18): without the gate 5 accepted links, one of them 23 cm off (0.09,
    // 0.21 m) with a 2 cm σ along the one direction it observes, which the robust kernel held
    // at weight 0.43; with the gate that link is rejected (`inconsistent_with_solution`) and
    // none of the 4 left is beyond 3σ.
    let s = scenario();
    let (links, beyond) = links_beyond_3_sigma(&s, 3, &SlamParams::default());
    println!("with the solution gate: {beyond} of {links} beyond 3σ");
    assert!(links >= 3 && beyond == 0, "{beyond} of {links}");
    let no_gate = SlamParams {
        solution_gate: false,
        ..SlamParams::default()
    };
    let (links0, beyond0) = links_beyond_3_sigma(&s, 3, &no_gate);
    println!("without: {beyond0} of {links0}");
    assert!(beyond0 >= 1 && links0 > links, "{beyond0} of {links0}");
}
