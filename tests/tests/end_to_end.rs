//! The whole pipeline on a small simulated survey: every output of the contract exists, the
//! errors against ground truth are within bounds, a rerun does nothing, two runs give the same
//! bytes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_pipeline::engine::{self, Outcome, RunOptions};
use seachange_pipeline::{evaluate, plan, registry};
use seachange_tests::{published_files, write_tiny_config};

fn run(config: &std::path::Path) -> engine::RunReport {
    let stages = registry::default_stages();
    let p = plan::load(config, &stages).unwrap();
    engine::run(
        &p,
        &RunOptions {
            jobs: 2,
            ..RunOptions::default()
        },
    )
    .unwrap()
}

/// Accepted SLAM links per session, at least (summary.json `sessions.<s>.links_accepted`).
const MIN_LINKS_ACCEPTED: u64 = 10;
/// SLAM horizontal RMS (offset removed) over DR's, at most.
const MAX_SLAM_OVER_DR: f64 = 0.85;

#[test]
fn tiny_survey_end_to_end_against_truth() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_tiny_config(dir.path()).unwrap();
    let out = dir.path().join("out");
    let first = run(&config);
    assert!(first.with_outcome(Outcome::Failed).is_empty());
    assert_eq!(first.with_outcome(Outcome::Ran).len(), first.nodes.len());

    // The output contract.
    for s in ["pre", "post"] {
        for f in [
            "navigation_dr.csv",
            "navigation_aided.csv",
            "navigation_slam.csv",
            "submaps.csv",
            "links.csv",
            "bathymetry_dr.tif",
            "bathymetry_aided.tif",
            "bathymetry_slam.tif",
            "consistency_dr.tif",
            "consistency_slam.tif",
            "surface_dr.tif",
            "surface_slam.tif",
            "surface_merged.tif",
            "navigation_merged.csv",
            "bathymetry_merged.tif",
            "consistency_merged.tif",
            "matchability.tif",
            "matchability_slam.csv",
            "information_slam.csv",
        ] {
            assert!(
                out.join("sessions").join(s).join(f).is_file(),
                "{s}/{f} missing"
            );
        }
    }
    assert!(out.join("report.html").is_file());
    for f in [
        "merge/anchors.csv",
        "merge/links.csv",
        "merge/mask.tif",
        "merge/submap_links.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "pings",
        "soundings",
        "submaps",
        "links_accepted",
        "links_rejected",
    ] {
        assert!(
            summary["sessions"]["pre"][key].as_u64().is_some(),
            "summary lacks {key}: {summary}"
        );
    }
    // Registration works on both sessions: measured 22 (pre) and 16 (post) accepted links.
    for s in ["pre", "post"] {
        let links = summary["sessions"][s]["links_accepted"].as_u64().unwrap();
        let rejected = summary["sessions"][s]["links_rejected"].as_u64().unwrap();
        println!("{s}: {links} links accepted, {rejected} rejected");
        assert!(links >= MIN_LINKS_ACCEPTED, "{s}: {links} accepted links");
    }
    // The information view (issue 13): the links predicted from matchability shrink the
    // offset-removed σ below dead reckoning's, the DR chain is calibrated against truth, and
    // the predicted σ is calibrated against SLAM's achieved error (tiny, seeds 7/8,
    // 2026-12-18: predicted NEES 2.27/2.11, DR 1.02/1.45; 2 when calibrated; without the
    // session-wide rotation and scale modes 4–7, with the windows' information alone 6.96/4.68).
    for s in ["pre", "post"] {
        let i = &summary["sessions"][s]["matchability"]["information"];
        let get = |k: &str| i[k].as_f64().unwrap_or(f64::NAN);
        println!("{s}: information view {i}");
        assert!(
            i["links_predicted"].as_u64().unwrap_or(0) >= MIN_LINKS_ACCEPTED,
            "{i}"
        );
        assert!(i["truth_submaps"].as_u64() == i["submaps"].as_u64(), "{i}");
        assert!(
            get("median_predicted_relative_sigma_m") < 0.6 * get("median_dr_relative_sigma_m"),
            "{i}"
        );
        assert!((0.5..=4.0).contains(&get("dr_nees_mean")), "{i}");
        assert!((1.0..=4.0).contains(&get("nees_mean")), "{i}");
    }
    let slam_consistency = summary["sessions"]["pre"]["consistency_m"]["slam"]["median"]
        .as_f64()
        .unwrap();
    // Range noise is 2 cm: self-consistency within 2× of it.
    assert!(
        slam_consistency <= 0.04,
        "consistency median {slam_consistency}"
    );

    // Accuracy against truth.
    let stages = registry::default_stages();
    let p = plan::load(&config, &stages).unwrap();
    let evals = evaluate::evaluate(&p).unwrap();
    println!("{}", evaluate::format_table(&evals));
    for ev in &evals {
        assert!(ev.skipped.is_none(), "{}: {:?}", ev.session, ev.skipped);
        let dr = &ev.navigation["dr"];
        let slam = &ev.navigation["slam"];
        // Depth after corrections within 3 cm RMS around the constant sensor bias.
        assert!(dr.depth_rms_bias_removed_m < 0.03, "{}: {dr:?}", ev.session);
        // Heading error consistent with the attitude sensor (0.1° noise + unmodelled bias).
        assert!(dr.heading_rms_deg < 0.3, "{}: {dr:?}", ev.session);
        // DR drift over a few hundred metres of track stays at the decimetre level.
        assert!(
            dr.horizontal_rms_offset_removed_m < 0.25,
            "{}: {dr:?}",
            ev.session
        );
        // SLAM's gain over DR with the offset removed (measured 0.72 on pre, 0.68 on post;
        // without links the graph's USBL/LBL alone gives 0.8–1.0 on this scenario, see
        // `stages/slam/tests/accuracy.rs`).
        let ratio = slam.horizontal_rms_offset_removed_m / dr.horizontal_rms_offset_removed_m;
        println!(
            "{}: SLAM / DR horizontal RMS, offset removed: {ratio:.3}",
            ev.session
        );
        assert!(
            ratio <= MAX_SLAM_OVER_DR,
            "{}: slam {slam:?} vs dr {dr:?}",
            ev.session
        );
        let b = &ev.bathymetry["slam"];
        // Gridded elevation after the session's constant depth bias: a few cm at 5 cm cells.
        assert!(
            b.median_abs_error_bias_removed_m < 0.05,
            "{}: {b:?}",
            ev.session
        );
    }

    // Merge: the two sessions' maps in one frame. Relative offset of their merged navigation
    // (difference of mean errors against truth) at the centimetre level, where single-session
    // SLAM leaves them as far apart as their USBL georeferencing (decimetres to metres).
    let rel = evaluate::relative_offsets(&evals);
    println!("{}", evaluate::format_relative(&rel));
    let of = |m: &str| rel.iter().find(|r| r.method == m).unwrap();
    let (merged, slam) = (of("merged"), of("slam"));
    assert!(merged.horizontal_m <= 0.02, "{merged:?}");
    assert!(merged.vertical_m <= 0.005, "{merged:?}");
    assert!(
        slam.horizontal_m >= 5.0 * merged.horizontal_m.max(0.01),
        "merge did nothing: slam {slam:?} merged {merged:?}"
    );
    let m = &summary["merge"];
    assert_eq!(m["links"][0]["status"], "accepted", "{m}");
    // The non-rigid joint solve linked submaps across the sessions and brought the maps
    // closer than the rigid merge alone can (tiny, seeds 7/8: rigid 1.68 cm, non-rigid 0.17 cm;
    // a broken or skipped solve falls back to the rigid result).
    let accepted = m["nonrigid"]["accepted"].as_u64().unwrap_or(0);
    assert!(accepted >= 10, "non-rigid links: {m}");
    assert!(merged.horizontal_m <= 0.008, "non-rigid merge: {merged:?}");
    assert!(
        m["mask"]["changed_area_m2"].as_f64().unwrap_or(0.0) >= 1.0,
        "{m}"
    );
    // pre → post has true change (pits, spoil, recovered objects): some ground is masked.
    assert!(m["excluded_area_m2"].as_f64().unwrap() >= 1.0, "{m}");
    // Links over truly changed ground never saw it: rejected, or its changed cells masked
    // (tiny, seeds 7/8: 26 of 30 links on changed ground, every changed cell masked). Without
    // the mask none would be protected.
    let mask_truth = seachange_pipeline::evaluate_mask::MaskTruth::load(&p, &evals).unwrap();
    let links = seachange_pipeline::evaluate_links::evaluate_links(&p, Some(&mask_truth)).unwrap();
    let ground = links.changed_ground.unwrap();
    println!("{ground:?}");
    assert!(ground.on_changed_ground >= 5, "{ground:?}");
    assert!(ground.protected_fraction >= 0.95, "{ground:?}");
    assert!(ground.worst_unmasked_changed_share <= 0.05, "{ground:?}");
    for ev in &evals {
        // The merged σ is honest about the common frame: NEES not wildly off for one draw.
        let n = ev.navigation["merged"].horizontal_nees_mean;
        assert!(n < 20.0, "{}: merged NEES {n}", ev.session);
    }

    // Change detection pre → post against the true excavation (pits, spoil, recovered
    // objects). Regression guards at the level this small, one-seed scenario reaches today
    // (docs/change.md lists the measured numbers): a broken alignment, σ or significance
    // test fails them.
    let pair = out.join("changes/pre__post");
    for m in ["dr", "aided", "slam", "merged"] {
        for f in [
            format!("difference_{m}.tif"),
            format!("histogram_{m}.csv"),
            format!("budget_{m}.json"),
            format!("occupancy_{m}.tif"),
            format!("mdc_{m}.tif"),
        ] {
            assert!(pair.join(&f).is_file(), "changes/pre__post/{f} missing");
        }
    }
    assert!(pair.join("statistics.csv").is_file());
    assert!(
        summary["changes"]["pre__post"]["merged"].is_object(),
        "{summary}"
    );
    // Occupancy: the vehicle flew near the seabed over the pair for a while, never longer
    // than the dive.
    let occ = &summary["changes"]["pre__post"]["merged"]["occupancy_max_s"];
    for k in 0..2 {
        let s = occ[k].as_f64().unwrap_or(0.0);
        assert!(s > 1.0 && s < 3600.0, "occupancy max {occ}");
    }
    let ch = seachange_pipeline::evaluate_change::evaluate_changes(&p, &evals);
    println!(
        "{}",
        seachange_pipeline::evaluate_change::format_changes(&ch)
    );
    let get = |m: &str| ch.iter().find(|r| r.method == m).unwrap();
    let (dr, merged) = (get("dr"), get("merged"));
    assert!(
        dr.changed_cells > 1000 && merged.changed_cells > 1000,
        "{dr:?}"
    );
    // False change: the 1 % is for merged over the demo's 20 seeds; on this small
    // pair merged flags 1.0 %, nearly all of it cells within 0.5 m of real change that
    // significant blocks straddle (the per-cell test 0.03 %), so 1.5 % here. Dead reckoning
    // is expected to show its navigation artifacts (0.9–1.4 % on this pair, depending on where
    // the sessions' USBL placement puts their maps on the grid), bounded loosely.
    assert!(merged.false_change_fraction <= 0.015, "{merged:?}");
    assert!(dr.false_change_fraction <= 0.025, "{dr:?}");
    // The single-session methods are aligned from the merge's placement (no blind search):
    // every one finds the excavation. Half of this site's raised ≥ 10 cm cells are stones of
    // 2–8 cells, below the minimum area: the strong-cell test keeps them (99.0–99.2 % found;
    // 95.3–96.9 % with the area filter alone).
    for m in ["aided", "slam"] {
        assert!(get(m).detected_fraction >= 0.98, "{:?}", get(m));
    }
    for r in [dr, merged] {
        assert!(r.detected_fraction >= 0.98, "{r:?}");
        assert!(
            (r.removed_m3 - r.true_removed_m3).abs() <= 0.1 * r.true_removed_m3,
            "{r:?}"
        );
        assert!(
            (0.03..=0.08).contains(&r.stable_beyond_1_96_sigma),
            "σ_Δ calibration: {r:?}"
        );
        // Subtle change (the 3 cm scour, the 2 cm deposit, the tails of pits and heaps): the
        // per-cell test alone finds 36–49 % of these cells here (block_scales_m = []).
        assert!(r.subtle_detected_fraction >= 0.5, "{r:?}");
    }
    // The MDC is calibrated: on stable blocks, ±MDC added is detected at the MDC's power.
    let budget: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pair.join("budget_merged.json")).unwrap())
            .unwrap();
    // The stones below the minimum area are kept by the strong-cell test (13 patches here).
    let kept = budget["strong_cells"]["patches_kept"].as_u64().unwrap();
    assert!(kept >= 5, "{}", budget["strong_cells"]);
    let scales = budget["multiscale"].as_array().unwrap();
    assert!(scales.len() >= 3, "{budget}");
    // Sharp (`sharp_mdc`): every block test's z ≥ 3Φ⁻¹(0.95), so half the MDC is flagged
    // ≤ 5 % of the time (here 0–5 %; 7–10 % at the coarse scales without the floor).
    for t in scales {
        assert!(t["z_threshold"].as_f64().unwrap() >= 4.934, "{t}");
        if t["calibration_blocks"].as_u64().unwrap() >= 100 {
            let d = t["detected_at_mdc"].as_f64().unwrap();
            assert!((0.92..=1.0).contains(&d), "MDC check {t}");
            let h = t["detected_at_half_mdc"].as_f64().unwrap();
            assert!(h <= 0.07, "MDC/2 check {t}");
        }
    }

    // The report, Changes section included, renders in a real browser.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for id in [
        "id=\"changes\"",
        "figures/occupancy_pre__post_merged.png",
        "figures/change_pre__post_dr.png",
        "id=\"matchability\"",
        "figures/matchability_pre_sigma_weak.png",
        "figures/matchability_pre_comparison.png",
        "figures/matchability_post_information.png",
    ] {
        assert!(html.contains(id), "report lacks {id}");
    }
    let work = tempfile::tempdir().unwrap();
    match seachange_tests::browser::check_report(&out.join("report.html"), work.path()) {
        Ok(Some(b)) => println!(
            "browser: {} images loaded, screenshot {} bytes",
            b.images, b.screenshot_bytes
        ),
        Ok(None) => {}
        Err(e) => panic!("report in headless Chromium: {e}"),
    }

    // A rerun does nothing and changes nothing.
    let before = published_files(&out);
    let second = run(&config);
    assert!(second.with_outcome(Outcome::Ran).is_empty());
    let after = published_files(&out);
    let changed: Vec<&String> = before
        .iter()
        .filter(|(k, v)| after.get(*k) != Some(v))
        .map(|(k, _)| k)
        .collect();
    assert!(changed.is_empty(), "a cached rerun changed {changed:?}");
    assert_eq!(before.len(), after.len());

    // A second, independent run gives the same bytes.
    let dir2 = tempfile::tempdir().unwrap();
    let config2 = write_tiny_config(dir2.path()).unwrap();
    run(&config2);
    let other = published_files(&dir2.path().join("out"));
    let differing: Vec<&String> = before
        .iter()
        .filter(|(k, v)| other.get(*k) != Some(v))
        .map(|(k, _)| k)
        .collect();
    assert!(
        differing.is_empty(),
        "outputs differ between runs: {differing:?}"
    );
    assert_eq!(before.len(), other.len());

    // The truth comparison is evaluate's: before it, the report only says how to add it; the
    // file `seachange evaluate` writes is a report input, so the next run reruns the report
    // alone, which then shows evaluate's numbers.
    assert!(html.contains("id=\"truth\"") && html.contains("are simulated"));
    let accuracy = evaluate::navigation_accuracy(&evals);
    assert!(accuracy.sessions.iter().all(|s| s.methods.len() == 4));
    std::fs::write(
        out.join(seachange_report::NAVIGATION_ACCURACY_FILE),
        serde_json::to_vec_pretty(&accuracy).unwrap(),
    )
    .unwrap();
    let third = run(&config);
    let ran: Vec<String> = third
        .with_outcome(Outcome::Ran)
        .iter()
        .map(|n| n.to_string())
        .collect();
    assert_eq!(ran, ["report[site]"]);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(!html.contains("are simulated"));
    for ev in &evals {
        let slam = &ev.navigation["slam"];
        let row = format!(
            "<td>{}</td><td>slam</td><td class=\"n\">{:.3}</td><td class=\"n\">{:.3}</td>",
            ev.session, slam.horizontal_rms_m, slam.horizontal_rms_offset_removed_m
        );
        assert!(html.contains(&row), "report lacks {row}");
    }
}
