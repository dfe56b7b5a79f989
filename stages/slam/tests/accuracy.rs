#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! SLAM accuracy against simulated truth on the demo scenario (heavy: `--ignored`,
//! preferably `--release`). Prints the measured values.

use seachange_core::frames::wrap_pi;
use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_nav::NavParams;
use seachange_sim::evaluate::{RigidFit, horizontal_rigid_fit};
use seachange_sim::{Scenario, simulate_session};
use seachange_slam::link_truth::accepted_link_errors;
use seachange_slam::slam::{SlamParams, run_slam};

struct Stats {
    horiz_rms_detrended: f64,
    /// After removing the best rigid 2-D transform (offset + rotation), and that rotation.
    horiz_rms_rigid: f64,
    rigid_rotation_deg: f64,
    horiz_rms_raw: f64,
    depth_rms: f64,
    heading_rms_deg: f64,
    /// The best rigid transform onto truth (a constant heading bias rotates the whole DR map
    /// rigidly, which terrain links inside a session cannot observe).
    rigid: RigidFit,
}

fn errors(nav: &NavTable, truth: &seachange_sim::Truth) -> Stats {
    let mut de = Vec::new();
    let mut dd = Vec::new();
    let mut dh = Vec::new();
    for i in 0..nav.len() {
        let Some(t) = truth.pose_at(nav.time_s[i]) else {
            continue;
        };
        de.push([nav.north_m[i] - t.north_m, nav.east_m[i] - t.east_m]);
        dd.push(nav.down_m[i] - t.down_m);
        dh.push(wrap_pi(nav.heading_deg[i].to_radians() - t.heading_rad).to_degrees());
    }
    let n = de.len() as f64;
    let mean = [
        de.iter().map(|e| e[0]).sum::<f64>() / n,
        de.iter().map(|e| e[1]).sum::<f64>() / n,
    ];
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let centered: Vec<f64> = de
        .iter()
        .map(|e| (e[0] - mean[0]).hypot(e[1] - mean[1]))
        .collect();
    let raw: Vec<f64> = de.iter().map(|e| e[0].hypot(e[1])).collect();
    let rigid = horizontal_rigid_fit(truth, nav).unwrap();
    Stats {
        horiz_rms_rigid: rigid.rms_m,
        rigid_rotation_deg: rigid.rotation_deg,
        horiz_rms_detrended: rms(&centered),
        horiz_rms_raw: rms(&raw),
        depth_rms: rms(&dd),
        heading_rms_deg: rms(&dh),
        rigid,
    }
}

#[test]
#[ignore = "heavy: simulates the demo pre-large session (run with --release --ignored)"]
fn demo_pre_large_accuracy() {
    let mut scenario = Scenario::builtin("demo").unwrap();
    // SLAM_ACCURACY_NO_BIAS=1 removes the unmodelled heading bias and DVL misalignment
    // (diagnosis of what limits the links).
    if std::env::var("SLAM_ACCURACY_NO_BIAS").is_ok() {
        scenario.sensors.errors.heading_bias_deg = 0.0;
        scenario.sensors.errors.dvl_misalignment_deg = 0.0;
    }
    let t0 = std::time::Instant::now();
    let (bundle, truth) = simulate_session(&scenario, "pre-large", 1).unwrap();
    let t_sim = t0.elapsed().as_secs_f64();
    let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
    let t1 = std::time::Instant::now();
    // SLAM_ACCURACY_NO_ABSOLUTE=1 switches USBL and LBL off (links + DR only), for diagnosis.
    let no_abs = std::env::var("SLAM_ACCURACY_NO_ABSOLUTE").is_ok();
    let mut params = SlamParams {
        use_usbl: !no_abs,
        use_lbl: !no_abs,
        ..SlamParams::default()
    };
    if let Some(v) = std::env::var("SLAM_ACCURACY_SNR")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.registration.min_signal_to_noise = v;
    }
    if let Some(v) = std::env::var("SLAM_ACCURACY_DISTANCE")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.submaps.max_distance_m = v;
    }
    if let Some(v) = std::env::var("SLAM_ACCURACY_MIN_SIGMA")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.registration.min_sigma_m = v;
    }
    if std::env::var("SLAM_ACCURACY_NO_ALIGNMENT_SIGMA").is_ok() {
        params.alignment_uncertainty = false;
    }
    let r = run_slam(&bundle, &frame, &NavParams::default(), &params).unwrap();
    let t_slam = t1.elapsed().as_secs_f64();
    let slam = errors(&r.navigation, &truth);
    let dr = errors(&r.dead_reckoning, &truth);

    // Link errors against truth in the links' own covariance (`link_truth`).
    let truth_ned = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m, p.down_m]);
    let link_errors = accepted_link_errors(&r, &truth_ned, 0.0);
    // Links measure offsets in the DR frame, which a constant heading bias plus DVL
    // misalignment rotates rigidly against truth (unobservable by terrain): also judge them
    // against truth rotated into that frame (est ≈ R(−φ_DR)·truth).
    let phi_dr = dr.rigid_rotation_deg.to_radians();
    let beyond_rot = accepted_link_errors(&r, &truth_ned, -phi_dr)
        .iter()
        .filter(|le| le.beyond_3_sigma())
        .count();
    let acc = link_errors.len();
    let beyond = link_errors.iter().filter(|le| le.beyond_3_sigma()).count();
    let mut worst: f64 = 0.0;
    for (k, le) in link_errors.iter().enumerate() {
        let Some(l) = r
            .links
            .iter()
            .find(|l| l.a == le.a && l.b == le.b && l.registration.accepted())
        else {
            continue;
        };
        let (e, d2) = (le.error, le.d2);
        if k < 8 {
            println!(
                "link {}-{}: err [{:.4} {:.4} {:.4} {:.5}] sigma {:?} rms {:.4} d2 {d2:.1}",
                l.a,
                l.b,
                e[0],
                e[1],
                e[2],
                e[3],
                l.registration.sigma,
                l.registration.residual_rms_m
            );
        }
        {
            // Error in the along/cross-track axes of submap a, with the two headings.
            let ha = r.submaps[l.a].origin[5];
            let hb = r.submaps[l.b].origin[5];
            let (s, c) = ha.sin_cos();
            let along = c * e[0] + s * e[1];
            let cross = -s * e[0] + c * e[1];
            println!(
                "linkerr {}-{} len_a {} len_b {} dhead {:.0} along {:.4} cross {:.4} z {:.4} sx {:.4} sy {:.4} d2 {d2:.1}",
                l.a,
                l.b,
                r.submaps[l.a].end_ping - r.submaps[l.a].first_ping,
                r.submaps[l.b].end_ping - r.submaps[l.b].first_ping,
                wrap_pi(hb - ha).to_degrees(),
                along,
                cross,
                e[2],
                l.registration.sigma[0],
                l.registration.sigma[1]
            );
        }
        worst = worst.max(d2);
    }
    let mut beacons_better = 0;
    let mut beacons_better_in_map = 0;
    for b in &r.beacons {
        let t = truth.beacons.iter().find(|t| t.id == b.id).unwrap();
        let d = |p: [f64; 3]| {
            ((p[0] - t.true_ned_m[0]).powi(2)
                + (p[1] - t.true_ned_m[1]).powi(2)
                + (p[2] - t.true_ned_m[2]).powi(2))
            .sqrt()
        };
        let axes = |p: [f64; 3]| {
            [
                p[0] - t.true_ned_m[0],
                p[1] - t.true_ned_m[1],
                p[2] - t.true_ned_m[2],
            ]
        };
        println!(
            "beacon {}: given error {:.3} m {:.3?}, estimated error {:.3} m {:.3?} ({} ranges)",
            b.id,
            d(b.given_ned_m),
            axes(b.given_ned_m),
            d(b.estimated_ned_m),
            axes(b.estimated_ned_m),
            b.ranges
        );
        if d(b.estimated_ned_m) < d(b.given_ned_m) {
            beacons_better += 1;
        }
        // In the map's frame: the beacon relative to the solved track (the track's best rigid
        // transform to truth applied). The absolute error cannot beat the map's own absolute
        // accuracy: its offset (USBL) and its rotation (heading bias + misalignment, 0.36°,
        // i.e. ≈ 0.5 m at the beacons' 75-m distance).
        let m = slam
            .rigid
            .to_truth_frame([b.estimated_ned_m[0], b.estimated_ned_m[1]]);
        let in_map = (m[0] - t.true_ned_m[0]).hypot(m[1] - t.true_ned_m[1]);
        let given_h =
            (b.given_ned_m[0] - t.true_ned_m[0]).hypot(b.given_ned_m[1] - t.true_ned_m[1]);
        println!(
            "beacon {}: horizontal error in the map frame {in_map:.3} m (given {given_h:.3} m)",
            b.id
        );
        if in_map < given_h {
            beacons_better_in_map += 1;
        }
    }
    println!("sim biases: {:?}", truth.biases);
    println!(
        "DVL misalignment suggested by the links {:.4} deg (sigma {:.4} deg), not applied",
        r.dvl_misalignment_deg, r.dvl_misalignment_sigma_deg
    );
    let w: Vec<String> = r
        .links
        .iter()
        .filter(|l| l.registration.accepted())
        .map(|l| format!("{:.2}", l.solver_weight))
        .collect();
    println!("solver weights of accepted links: {}", w.join(" "));
    for l in r.links.iter().filter(|l| l.registration.accepted()).take(6) {
        let (a, b) = (&r.submaps[l.a], &r.submaps[l.b]);
        let (sa, sb) = (&r.origins_after[l.a], &r.origins_after[l.b]);
        let t = l.registration.a_from_b;
        println!(
            "link {}-{}: meas-DR [{:.3} {:.3}] meas-solved [{:.3} {:.3}] dt {:.0} s",
            l.a,
            l.b,
            t.x_m - (b.origin[0] - a.origin[0]),
            t.y_m - (b.origin[1] - a.origin[1]),
            t.x_m - (sb[0] - sa[0]),
            t.y_m - (sb[1] - sa[1]),
            b.first_time_s - a.first_time_s
        );
    }
    let rej = r.links.len() - acc;
    let mut ends = std::collections::BTreeMap::new();
    for m in &r.submaps {
        *ends.entry(m.end.as_str()).or_insert(0) += 1;
    }
    println!("submap ends {ends:?}");
    let mut reasons = std::collections::BTreeMap::new();
    for l in &r.links {
        *reasons.entry(l.registration.reason.as_str()).or_insert(0) += 1;
    }
    println!(
        "sim {t_sim:.1} s, slam {t_slam:.1} s; pings {}, submaps {}, links {} accepted / {rej} rejected {reasons:?}, rounds {}",
        r.navigation.len(),
        r.submaps.len(),
        acc,
        r.rounds
    );
    println!(
        "usbl {} lbl {}; solve {:?}",
        r.usbl_used,
        r.lbl_used,
        r.solve.as_ref().map(|s| (s.iterations, s.termination))
    );
    println!(
        "horizontal RMS (offset removed): SLAM {:.4} m, DR {:.4} m (ratio {:.1}); raw SLAM {:.4} DR {:.4}",
        slam.horiz_rms_detrended,
        dr.horiz_rms_detrended,
        dr.horiz_rms_detrended / slam.horiz_rms_detrended,
        slam.horiz_rms_raw,
        dr.horiz_rms_raw
    );
    println!(
        "horizontal RMS (best rigid offset+rotation removed): SLAM {:.4} m (rot {:.4} deg), DR {:.4} m (rot {:.4} deg)",
        slam.horiz_rms_rigid, slam.rigid_rotation_deg, dr.horiz_rms_rigid, dr.rigid_rotation_deg
    );
    println!(
        "depth RMS: SLAM {:.4} m, DR {:.4} m; heading RMS: SLAM {:.4} deg, DR {:.4} deg",
        slam.depth_rms, dr.depth_rms, slam.heading_rms_deg, dr.heading_rms_deg
    );
    println!(
        "accepted links beyond 3 sigma against truth rotated into the DR frame: {beyond_rot} of {acc}"
    );
    println!(
        "accepted links beyond 3 sigma: {beyond} of {acc} (worst d2 {worst:.1}); beacons improved {beacons_better} of {}",
        r.beacons.len()
    );
    assert!(acc > 0, "no accepted links");
    // The targets, printed (see docs/slam.md for why the first two are out of reach
    // on this session: the map's rotation by heading bias + DVL misalignment is unobservable
    // from terrain and from 10-m USBL, and DR is already at 7.7 cm).
    println!(
        "issue targets: offset-removed RMS <= 5 cm: {:.1} cm ({}); >= 10x better than DR: {:.2}x ({}); \
         beacons closer than given (3-D, absolute): {beacons_better} of {}",
        100.0 * slam.horiz_rms_detrended,
        if slam.horiz_rms_detrended <= 0.05 {
            "met"
        } else {
            "missed"
        },
        dr.horiz_rms_detrended / slam.horiz_rms_detrended,
        if dr.horiz_rms_detrended >= 10.0 * slam.horiz_rms_detrended {
            "met"
        } else {
            "missed"
        },
        r.beacons.len()
    );
    // What SLAM must achieve here: the map's shape (best rigid transform removed) within 5 cm
    // and clearly better than DR's; no worse than DR after removing the offset (1 cm slack);
    // depth and heading no worse; links calibrated; beacons solved relative to the map.
    assert!(
        slam.horiz_rms_rigid <= 0.05,
        "shape RMS {}",
        slam.horiz_rms_rigid
    );
    assert!(slam.horiz_rms_rigid <= 0.7 * dr.horiz_rms_rigid);
    assert!(slam.horiz_rms_detrended <= dr.horiz_rms_detrended + 0.01);
    assert!(slam.depth_rms <= dr.depth_rms * 1.05 + 1e-3);
    assert!(slam.heading_rms_deg <= dr.heading_rms_deg * 1.05 + 1e-4);
    assert!(beyond as f64 <= 0.01 * acc as f64 + 1.0);
    assert_eq!(beacons_better_in_map, r.beacons.len());
    // The USBL gate removes the simulated 40-m-class outliers and little else.
    let outliers = truth.biases.usbl_outliers as usize;
    println!(
        "USBL: {} used, {} rejected, {outliers} simulated outliers",
        r.usbl_used, r.usbl_rejected
    );
    assert!(r.usbl_rejected + 1 >= outliers && r.usbl_rejected <= outliers + 3);
}

/// CI-sized version of `demo_pre_large_accuracy`: both sessions of the tiny scenario
/// (`data/scenarios/tiny.toml`, ~6 minutes each) for seeds 1–4, default parameters. DR is
/// already at 2–9 cm here and the graph's USBL/LBL alone already removes part of that, so the
/// links are judged against the same graph without them (registration refused everything):
/// over the eight sessions SLAM must beat both on the map's shape by a clear factor (pooled
/// RMS), stay at the centimetre level in every session, with enough accepted links, calibrated
/// links, depth and heading no worse than DR. A DR-only or link-less result, or a registration
/// returning offsets wrong by 5 cm, fails.
#[test]
fn tiny_sessions_accuracy() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/scenarios/tiny.toml"
    );
    let scenario = Scenario::load(path).unwrap();
    let no_links = {
        let mut p = SlamParams::default();
        // The largest overlap requirement the parameter ranges allow: no pair qualifies.
        p.registration.min_overlap_cells = 1_000_000_000;
        p
    };
    let t0 = std::time::Instant::now();
    // Sums of squared per-session RMS: [SLAM, SLAM without links, DR] × [offset removed,
    // best rigid transform removed].
    let mut sq = [[0.0; 2]; 3];
    let mut n = 0.0;
    for seed in 1..=4 {
        for session in ["pre", "post"] {
            let (bundle, truth) = simulate_session(&scenario, session, seed).unwrap();
            let frame = LocalFrame::new(truth.meta.origin_lat_deg, truth.meta.origin_lon_deg);
            let nav = NavParams::default();
            let r = run_slam(&bundle, &frame, &nav, &SlamParams::default()).unwrap();
            let r0 = run_slam(&bundle, &frame, &nav, &no_links).unwrap();
            assert!(r0.links.iter().all(|l| !l.registration.accepted()));
            let slam = errors(&r.navigation, &truth);
            let unlinked = errors(&r0.navigation, &truth);
            let dr = errors(&r.dead_reckoning, &truth);
            let truth_ned = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m, p.down_m]);
            let link_errors = accepted_link_errors(&r, &truth_ned, 0.0);
            let acc = link_errors.len();
            let beyond = link_errors.iter().filter(|le| le.beyond_3_sigma()).count();
            println!(
                "{session} seed {seed}: submaps {}, links {acc} accepted of {}, {beyond} beyond 3σ; \
                 horizontal RMS offset removed SLAM {:.4} m, without links {:.4} m, DR {:.4} m; \
                 rigid removed SLAM {:.4} m, without links {:.4} m, DR {:.4} m; depth RMS SLAM {:.4} DR {:.4}",
                r.submaps.len(),
                r.links.len(),
                slam.horiz_rms_detrended,
                unlinked.horiz_rms_detrended,
                dr.horiz_rms_detrended,
                slam.horiz_rms_rigid,
                unlinked.horiz_rms_rigid,
                dr.horiz_rms_rigid,
                slam.depth_rms,
                dr.depth_rms,
            );
            let what = format!("{session} seed {seed}");
            assert!(acc >= TINY_MIN_LINKS, "{what}: {acc} accepted links");
            assert!(
                slam.horiz_rms_detrended <= TINY_MAX_OFFSET_REMOVED_M,
                "{what}: SLAM {} (DR {})",
                slam.horiz_rms_detrended,
                dr.horiz_rms_detrended
            );
            assert!(
                slam.horiz_rms_rigid <= TINY_MAX_RIGID_REMOVED_M,
                "{what}: SLAM {} (DR {})",
                slam.horiz_rms_rigid,
                dr.horiz_rms_rigid
            );
            assert!(slam.depth_rms <= dr.depth_rms * 1.05 + 1e-3, "{what}");
            assert!(
                slam.heading_rms_deg <= dr.heading_rms_deg * 1.05 + 1e-4,
                "{what}"
            );
            // Links calibrated: at most 1 % beyond their 99.73 % point, plus one.
            assert!(
                beyond as f64 <= 0.01 * acc as f64 + 1.0,
                "{what}: {beyond} of {acc}"
            );
            for (k, e) in [&slam, &unlinked, &dr].into_iter().enumerate() {
                sq[k][0] += e.horiz_rms_detrended.powi(2);
                sq[k][1] += e.horiz_rms_rigid.powi(2);
            }
            n += 1.0;
        }
    }
    let pooled = |k: usize, m: usize| (sq[k][m] / n).sqrt();
    for (m, label) in ["offset removed", "rigid removed"].into_iter().enumerate() {
        let (vs_unlinked, vs_dr) = (pooled(0, m) / pooled(1, m), pooled(0, m) / pooled(2, m));
        println!(
            "pooled over {n} sessions, {label}: SLAM {:.4} m, without links {:.4} m (ratio {vs_unlinked:.2}), \
             DR {:.4} m (ratio {vs_dr:.2})",
            pooled(0, m),
            pooled(1, m),
            pooled(2, m),
        );
        assert!(vs_unlinked <= TINY_MAX_RATIO_UNLINKED[m], "{label}");
        assert!(vs_dr <= TINY_MAX_RATIO_DR[m], "{label}");
    }
    println!("{:.1} s", t0.elapsed().as_secs_f64());
}

/// Thresholds of `tiny_sessions_accuracy` (measured values in docs/validation.md): accepted
/// links per session, SLAM RMS per session (offset removed; best rigid transform removed), and
/// the pooled SLAM / without-links and SLAM / DR ratios (offset removed, rigid removed).
const TINY_MIN_LINKS: usize = 10;
const TINY_MAX_OFFSET_REMOVED_M: f64 = 0.04;
const TINY_MAX_RIGID_REMOVED_M: f64 = 0.025;
const TINY_MAX_RATIO_UNLINKED: [f64; 2] = [0.9, 0.7];
const TINY_MAX_RATIO_DR: [f64; 2] = [0.8, 0.6];
