#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Gap filling against the simulator's true terrain on the `tiny` scenario (session `pre`,
//! 2 Hz pings at 0.2 m/s: a ping every 10 cm along track, 5 cm cells). The soundings are
//! georeferenced with the true trajectory, so the errors are those of the sonar and of the
//! interpolation, not of the navigation.

use seachange_core::geodesy::LocalFrame;
use seachange_grid::gapfill::{FillParams, fill_surface, fillable};
use seachange_grid::sounding_sigma::{SigmaModel, add_slope_term, soundings_for};
use seachange_grid::{GridParams, ProjectedFrame, grid_soundings};
use seachange_sim::Scenario;
use seachange_sim::simulate::simulate_session;
use std::path::Path;

#[test]
fn filled_cells_are_within_their_stated_uncertainty_of_the_true_terrain() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let scenario = Scenario::from_file(&root.join("data/scenarios/tiny.toml")).unwrap();
    check_against_truth(&scenario, "pre", 7);
}

/// The same measurement on another scenario's session (e.g. the demo's, ~1–2 M soundings):
/// `SEACHANGE_GAPFILL_SCENARIO=demo SEACHANGE_GAPFILL_SESSION=pre-large cargo test --release
/// -p seachange-grid --test gapfill_truth -- --ignored --nocapture`.
#[test]
#[ignore = "slow: simulates a full session; run by hand for measurements"]
fn measure_against_truth_on_a_chosen_scenario() {
    let name = std::env::var("SEACHANGE_GAPFILL_SCENARIO").unwrap_or_else(|_| "demo".into());
    let session = std::env::var("SEACHANGE_GAPFILL_SESSION").unwrap_or_else(|_| "pre-large".into());
    let scenario = Scenario::load(&name).unwrap();
    check_against_truth(&scenario, &session, 1);
}

fn check_against_truth(scenario: &Scenario, session: &str, seed: u64) {
    let (bundle, truth) = simulate_session(scenario, session, seed).unwrap();
    let noise = SigmaModel {
        range_m: bundle.meta.noise.range_m,
        roll_pitch_deg: bundle.meta.noise.roll_pitch_deg,
        heading_deg: bundle.meta.noise.heading_deg,
    };
    let ids = vec![0u32; bundle.pings.len()];
    let (mut pts, sigma_h, _) = soundings_for(
        &bundle.pings,
        &bundle.meta.sensors.sonar,
        truth.trajectory(),
        &noise,
        &ids,
    )
    .unwrap();
    let terrain = truth.session_terrain().unwrap();
    let s = terrain.spec;
    let extent = [
        s.north0_m,
        s.east0_m,
        s.north0_m + s.rows as f64 * s.cell_m,
        s.east0_m + s.cols as f64 * s.cell_m,
    ];
    let frame = ProjectedFrame::fit(
        &LocalFrame::new(scenario.site.origin_lat_deg, scenario.site.origin_lon_deg),
        "EPSG:32615",
        extent,
    )
    .unwrap();
    let gp = GridParams::default();
    add_slope_term(&mut pts, &sigma_h, &frame, gp.cell_m, gp.max_cells).unwrap();
    let g = grid_soundings(&pts, &frame, &gp).unwrap();
    let fp = FillParams {
        max_gap_m: 0.15,
        cv_cells: 5_000,
        seed: 1,
    };
    let t0 = std::time::Instant::now();
    let surface = fill_surface(&g.spec, &g.elevation_m(), &g.uncertainty_m, &fp).unwrap();
    let fill_s = t0.elapsed().as_secs_f64();
    // Errors of the filled cells against the truth (depth positive down).
    let spec = g.spec;
    let (mut n, mut inside, mut sq) = (0usize, 0usize, 0.0f64);
    let mut obs_n = 0usize;
    let mut filled_sigma = Vec::new();
    let mut obs_sq = 0.0f64;
    for r in 0..spec.rows {
        for c in 0..spec.cols {
            let i = r * spec.cols + c;
            let z = surface.elevation_m[i];
            if !z.is_finite() {
                continue;
            }
            let easting = spec.east0_m + (c as f64 + 0.5) * spec.cell_m;
            let northing = spec.north0_m + (r as f64 + 0.5) * spec.cell_m;
            let Some((tn, te)) = frame.to_ned(easting, northing) else {
                continue;
            };
            let t = terrain.sample_bilinear(tn, te);
            if !t.is_finite() {
                continue;
            }
            let err = -f64::from(z) - t;
            if surface.interpolated[i] {
                filled_sigma.push(f64::from(surface.uncertainty_m[i]));
                n += 1;
                sq += err * err;
                if err.abs() <= 1.96 * f64::from(surface.uncertainty_m[i]) {
                    inside += 1;
                }
            } else {
                obs_n += 1;
                obs_sq += err * err;
            }
        }
    }
    // Previously empty interior cells: bracketed by data within 1 m along a row, column or
    // diagonal.
    let mask: Vec<bool> = g.elevation_m().iter().map(|z| z.is_finite()).collect();
    let interior = (0..spec.len())
        .filter(|&i| !mask[i] && fillable(&spec, &mask, i / spec.cols, i % spec.cols, 1.0))
        .count();
    let coverage = inside as f64 / n as f64;
    filled_sigma.sort_by(f64::total_cmp);
    let median_sigma = filled_sigma
        .get(filled_sigma.len() / 2)
        .copied()
        .unwrap_or(f64::NAN);
    let cal = surface.calibration;
    println!(
        "{}/{session}: {} × {} cells, {} observed, {} filled ({:.1} % of {} empty interior cells), fill {:.3} s\n\
         filled vs truth: rms {:.4} m, within 1.96σ {:.4} (n = {n}), median σ {:.4} m; observed rms {:.4} m (n = {obs_n})\n\
         calibration: k = {:.4} m/m, CV coverage {:.4} (fit {}, test {}), CV rms {:.4} m",
        scenario.name,
        spec.rows,
        spec.cols,
        surface.observed_cells,
        surface.filled_cells,
        100.0 * surface.filled_cells as f64 / interior as f64,
        interior,
        fill_s,
        (sq / n as f64).sqrt(),
        coverage,
        median_sigma,
        (obs_sq / obs_n as f64).sqrt(),
        cal.roughness_rate_m_per_m,
        cal.coverage,
        cal.fit_cells,
        cal.test_cells,
        cal.rms_error_m,
    );
    assert!(n > 10_000, "{n} filled cells compared");
    // 95 % target; margin for the sample and the model's approximations.
    assert!(coverage >= 0.93, "coverage {coverage}");
    // k ≥ 0, so the cross-validated coverage is at least the target up to sampling (above it
    // when the observed cells' own σ already covers the interpolation error, as here).
    assert!(cal.coverage >= 0.93, "{cal:?}");
    assert!(surface.filled_cells as f64 > 0.3 * interior as f64);
}
