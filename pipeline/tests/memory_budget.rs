//! The memory budget through the `seachange` binary: a budget too small for the tiny site's
//! grid fails the grid node with a message naming the cells, the bytes, the budget and the
//! parameter to change (instead of allocating); a malformed budget is refused by name.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{one_session_config, seachange};
use std::process::Output;

fn run_with_budget(budget: &str) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let config = one_session_config(dir.path(), "out");
    seachange()
        .arg("run")
        .arg(&config)
        .env("SEACHANGE_MEMORY_BUDGET_GIB", budget)
        .output()
        .unwrap()
}

#[test]
fn a_tiny_budget_fails_the_grid_node_with_the_reason() {
    // 0.5 MiB: enough for the slam searches, not for the 415 × 341 × 7-band grid (3.8 MiB).
    let out = run_with_budget("0.0005");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("grid[pre]: grid: "), "{err}");
    assert!(
        err.contains("cells × 7 bands at cell_m = 0.05 m need"),
        "{err}"
    );
    assert!(
        err.contains("above the memory budget of 0.5 MiB (SEACHANGE_MEMORY_BUDGET_GIB); use a larger [grid] cell_m"),
        "{err}"
    );
}

#[test]
fn a_malformed_budget_is_refused_by_name() {
    let out = run_with_budget("lots");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("SEACHANGE_MEMORY_BUDGET_GIB = \"lots\": must be a number of GiB > 0"),
        "{err}"
    );
}
