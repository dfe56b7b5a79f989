//! The simulator's ripple field is flagged ambiguous where the scenario puts it, and plain
//! seabed away from it and from the wreck is not: the map over the truth raster of the tiny
//! test site (`data/scenarios/tiny.toml`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_core::grid::GridSpec;
use seachange_matchability::window::DepthRaster;
use seachange_matchability::{MatchabilityParams, Model, matchability_map};
use seachange_sim::Scenario;
use seachange_sim::terrain::TerrainModel;
use std::path::Path;

#[test]
fn ripples_are_ambiguous_where_the_simulator_puts_them() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenarios/tiny.toml");
    let scenario = Scenario::from_file(&path).unwrap();
    let ripple = scenario.site.ripples[0];
    let wreck = scenario.wreck.unwrap();
    let spec = GridSpec {
        north0_m: -16.0,
        east0_m: -16.0,
        cell_m: 0.05,
        rows: 640,
        cols: 640,
    };
    let truth = TerrainModel::new(&scenario, 0).rasterize(spec);
    let depth: Vec<f32> = truth.grid.data.iter().map(|&d| d as f32).collect();
    let raster = DepthRaster {
        spec,
        depth_m: &depth,
    };
    // The residual σ of the tiny site's SLAM links (2 cm range noise): 1.5 cm.
    let p = MatchabilityParams::default();
    let map = matchability_map(&raster, &Model::new(&p, 0.015)).unwrap();
    let half_diagonal = p.window_m / 2.0 * 2f64.sqrt();
    let (mut inside, mut inside_amb, mut plain, mut plain_amb) = (0, 0, 0, 0);
    for (k, w) in map.windows.iter().enumerate() {
        let Some(w) = w else { continue };
        let (n, e) = map.spec.center(k / map.spec.cols, k % map.spec.cols);
        let to_ripples = (n - ripple.north_m).hypot(e - ripple.east_m);
        let to_wreck = (n - wreck.north_m).hypot(e - wreck.east_m);
        if to_ripples + half_diagonal < ripple.radius_m {
            inside += 1;
            inside_amb += usize::from(w.ambiguity.ambiguous);
        } else if to_ripples > ripple.radius_m + half_diagonal && to_wreck > 12.0 {
            plain += 1;
            plain_amb += usize::from(w.ambiguity.ambiguous);
        }
    }
    println!(
        "ripple field: {inside_amb} of {inside} windows ambiguous; plain seabed: {plain_amb} of {plain}"
    );
    assert!(inside >= 9 && plain >= 50, "{inside} {plain}");
    assert!(inside_amb * 10 >= inside * 9, "{inside_amb} of {inside}");
    assert!(plain_amb * 20 <= plain, "{plain_amb} of {plain}");
}
