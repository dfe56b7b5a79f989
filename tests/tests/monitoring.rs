//! Epochs and the monitoring series on a small simulated site (`data/monitoring.toml`): four
//! epochs (baseline with two sessions, excavation, backfill, natural infill), every consecutive
//! epoch pair and first-to-last compared, cumulative volumes against the simulated truth.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_grid::RasterBands;
use seachange_pipeline::engine::{self, Outcome, RunOptions};
use seachange_pipeline::evaluate_change::{evaluate_changes, evaluate_series, format_series};
use seachange_pipeline::{evaluate, plan, registry};
use seachange_tests::write_monitoring_config;
use std::collections::BTreeSet;
use std::path::Path;

fn occupied_cells_on(target: &seachange_core::grid::GridSpec, path: &Path) -> BTreeSet<usize> {
    occupied_of(target, &seachange_grid::read_geotiff(path).unwrap())
}

fn occupied_of(target: &seachange_core::grid::GridSpec, r: &RasterBands) -> BTreeSet<usize> {
    let mut out = BTreeSet::new();
    for row in 0..r.spec.rows {
        for col in 0..r.spec.cols {
            if r.bands[0][row * r.spec.cols + col].is_finite() {
                let (n, e) = r.spec.center(row, col);
                if let Some(k) = target.index(n, e) {
                    out.insert(k);
                }
            }
        }
    }
    out
}

#[test]
fn four_epoch_series_recovers_cumulative_volumes() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_monitoring_config(dir.path()).unwrap();
    let out = dir.path().join("out");
    let stages = registry::default_stages();
    let p = plan::load(&config, &stages).unwrap();
    let run = engine::run(
        &p,
        &RunOptions {
            jobs: 2,
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(run.with_outcome(Outcome::Failed).is_empty());

    // Epoch surfaces and the series' pairs, with the output contract.
    let epochs = ["baseline", "excavation", "backfill", "infill"];
    for e in epochs {
        for f in ["bathymetry_merged.tif", "consistency_merged.tif"] {
            assert!(out.join("epochs").join(e).join(f).is_file(), "{e}/{f}");
        }
    }
    for pair in [
        "baseline__excavation",
        "excavation__backfill",
        "backfill__infill",
        "baseline__infill",
    ] {
        let d = out.join("changes").join(pair);
        for f in [
            "difference_merged.tif",
            "budget_merged.json",
            "mdc_merged.tif",
        ] {
            assert!(d.join(f).is_file(), "{pair}/{f}");
        }
    }
    let series = std::fs::read_to_string(out.join("changes/series.csv")).unwrap();
    let merged_rows = series.lines().filter(|l| l.starts_with("merged,")).count();
    assert_eq!(
        merged_rows, 5,
        "start, three consecutive, direct:\n{series}"
    );

    // The baseline epoch surface covers the union of its two sessions' merged grids.
    let epoch =
        seachange_grid::read_geotiff(&out.join("epochs/baseline/bathymetry_merged.tif")).unwrap();
    let own = occupied_of(&epoch.spec, &epoch);
    let mut union = BTreeSet::new();
    for s in ["y2019", "y2019b"] {
        union.extend(occupied_cells_on(
            &epoch.spec,
            &out.join(format!("sessions/{s}/bathymetry_merged.tif")),
        ));
    }
    let covered = union.intersection(&own).count() as f64 / union.len() as f64;
    assert!(covered >= 0.98, "epoch covers {covered:.3} of the union");

    // Between-session consistency of the baseline under merged: within 2× the sessions' own.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let between =
        summary["epochs"]["baseline"]["between_session_consistency_m"]["merged"]["median"]
            .as_f64()
            .unwrap();
    let single = ["y2019", "y2019b"]
        .map(|s| {
            summary["sessions"][s]["consistency_m"]["merged"]["median"]
                .as_f64()
                .unwrap()
        })
        .into_iter()
        .fold(0.0, f64::max);
    println!("between-session consistency {between:.4} m, single-session {single:.4} m");
    assert!(between <= 2.0 * single, "{between} vs {single}");

    // Against truth: each epoch pair detects its change; cumulative volumes within 2σ.
    let evals = evaluate::evaluate(&p).unwrap();
    let pairs = evaluate_changes(&p, &evals);
    for r in pairs.iter().filter(|r| r.method == "merged") {
        println!(
            "{} detect {:.3} subtle {:.3} false {:.4}",
            r.pair, r.detected_fraction, r.subtle_detected_fraction, r.false_change_fraction
        );
        assert!(r.false_change_fraction <= 0.04, "{r:?}");
        if r.changed_cells > 200 {
            assert!(r.detected_fraction >= 0.9, "{r:?}");
        }
    }
    let cumulative = evaluate_series(&p, &pairs);
    println!("{}", format_series(&cumulative));
    let merged: Vec<_> = cumulative.iter().filter(|r| r.method == "merged").collect();
    assert_eq!(merged.len(), 3);
    for r in merged {
        assert!(r.true_lowering_m3 > 0.3 && r.true_raising_m3 > 0.1, "{r:?}");
        assert!(
            r.z_lowering.abs() <= 2.0 && r.z_raising.abs() <= 2.0,
            "{r:?}"
        );
    }
}

#[test]
fn bad_epoch_configs_fail_with_place() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_monitoring_config(dir.path()).unwrap();
    let text = std::fs::read_to_string(&config).unwrap();
    let stages = registry::default_stages();
    let cases = [
        (
            "\n[[changes]]\nfrom_epoch = \"baseline\"\nto_epoch = \"infil\"\n",
            "did you mean `infill`",
        ),
        (
            "\n[[changes]]\nfrom = \"y2019\"\nfrom_epoch = \"baseline\"\nto_epoch = \"infill\"\n",
            "exactly one form",
        ),
        (
            "\n[[changes]]\nfrom_epoch = \"nothing\"\nto_epoch = \"infill\"\n",
            "epoch of no session",
        ),
    ];
    for (extra, want) in cases {
        let bad = text.replace("\n[change]\n", &format!("{extra}\n[change]\n"));
        std::fs::write(&config, bad).unwrap();
        let e = plan::load(&config, &stages).unwrap_err().to_string();
        let place = format!("{}:", config.display());
        assert!(e.starts_with(&place) && e.contains(want), "{e}");
        let rest = &e[place.len()..];
        let line_col: Vec<&str> = rest.splitn(3, ':').take(2).collect();
        assert!(
            line_col.iter().all(|v| v.parse::<usize>().is_ok()),
            "no line:column in {e}"
        );
    }
}
