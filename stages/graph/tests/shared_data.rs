#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Standard pose graphs from ../shared (skipped with a message when absent): smallGrid3D and
//! parking-garage always run when present (well under a second each in the test profile);
//! sphere2500 is the heavy version, `--ignored`.

use seachange_graph::{Init, Method, solve_g2o_cli};
use std::path::PathBuf;

fn shared(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/posegraph")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "skipping: {} not found (see ../shared/README.md)",
            p.display()
        );
        None
    }
}

/// GTSAM 4.3 LM reaches 517.9253 on smallGrid3D from the file's values (measured with
/// bench/posegraph/compare.py); we must reach the same optimum or lower.
#[test]
fn small_grid_reaches_gtsam_cost() {
    let Some(path) = shared("smallGrid3D.g2o") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.g2o");
    for (init, method) in [
        (Init::Odometry, Method::Lm),
        (Init::Chordal, Method::Lm),
        (Init::Chordal, Method::Gn),
    ] {
        let r = solve_g2o_cli(&path, &out, init, method).unwrap();
        assert!(r.termination.converged(), "{r:?}");
        assert!(
            r.final_cost < 517.9253346774371 * (1.0 + 1e-6),
            "{init:?} {method:?}: {}",
            r.final_cost
        );
        assert!(r.final_cost > 517.0, "{}", r.final_cost);
        // the written file holds the optimum: re-solving starts there
        let again = solve_g2o_cli(
            &out,
            &dir.path().join("again.g2o"),
            Init::Odometry,
            Method::Lm,
        )
        .unwrap();
        assert!((again.initial_cost - r.final_cost).abs() < 1e-6 * r.final_cost);
    }
}

#[test]
#[ignore = "heavy: ~seconds in release; run with --ignored"]
fn sphere2500_reaches_gtsam_cost() {
    let Some(path) = shared("sphere2500.g2o") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let r = solve_g2o_cli(&path, &dir.path().join("o.g2o"), Init::Odometry, Method::Lm).unwrap();
    assert!(
        r.final_cost < 675.700964882029 * (1.0 + 1e-6),
        "{}",
        r.final_cost
    );
}

/// CI-sized companion of `sphere2500_reaches_gtsam_cost`: parking-garage (1 661 poses) from
/// odometry. GTSAM 4.3 LM reaches 0.634192 (docs/benchmarks.md, bench/posegraph/compare.py).
#[test]
fn parking_garage_reaches_gtsam_cost() {
    let Some(path) = shared("parking-garage.g2o") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    let r = solve_g2o_cli(&path, &dir.path().join("o.g2o"), Init::Odometry, Method::Lm).unwrap();
    println!(
        "parking-garage: initial {} final {} ({:?}, {:.2} s)",
        r.initial_cost,
        r.final_cost,
        r.termination,
        t0.elapsed().as_secs_f64()
    );
    assert!(r.termination.converged(), "{r:?}");
    // GTSAM's 6-digit value rounded up: 1.6e-6 relative slack.
    assert!(r.final_cost < 0.634193, "{}", r.final_cost);
    assert!(r.final_cost > 0.63, "{}", r.final_cost);
    assert!(r.initial_cost > 10.0 * r.final_cost, "{r:?}");
}
