//! Cost of the multi-scale test alone on a 50 × 50 m pair at 5 cm (1000 × 1000 cells),
//! default scales, one thread: `cargo run --release -p seachange-change --example
//! bench_multiscale [REPEAT]`. Prints a table (per call; the stage calls it twice per method,
//! around the variogram refit). The target: ≤ 2 s per pair and method.

use seachange_change::multiscale::{Inputs, Settings, multiscale};
use seachange_change::params::ChangeParams;
use seachange_change::sigma::{RelativeTerms, SLOPE_CLASSES, error_model};
use seachange_change::surfaces::{Cells, PairGrid};
use seachange_change::variogram::{empirical, fit};
use seachange_core::grid::GridSpec;
use std::time::Instant;

fn main() {
    let repeat: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let n = 1000;
    let spec = GridSpec::at_origin(n, n, 0.05);
    // Deterministic terrain and noise: a gentle slope with ripples, 1.5 cm white noise, and a
    // 3 cm scour of 3 × 3 m.
    let mut s = 12345u64;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let elevation: Vec<f32> = (0..n * n)
        .map(|i| {
            let (r, c) = ((i / n) as f64 * 0.05, (i % n) as f64 * 0.05);
            (-20.0 + 0.01 * r + 0.02 * (c / 0.6).sin()) as f32
        })
        .collect();
    let cells = |e: Vec<f32>| Cells {
        std_m: vec![0.02; e.len()],
        count: vec![3.0; e.len()],
        consistency_m: vec![0.01; e.len()],
        elevation_m: e,
        ..Cells::default()
    };
    let to: Vec<f32> = elevation
        .iter()
        .enumerate()
        .map(|(i, z)| {
            let (r, c) = (i / n, i % n);
            let scour = if (400..460).contains(&r) && (500..560).contains(&c) {
                0.03
            } else {
                0.0
            };
            z + (0.026 * next()) as f32 - scour
        })
        .collect();
    let pair = PairGrid {
        spec,
        from: cells(elevation),
        to: cells(to),
    };
    let rel = RelativeTerms {
        horizontal_m: 0.01,
        vertical_m: 0.003,
        environment_m: 0.005,
    };
    let p = ChangeParams::default();
    let model = error_model(&pair, &rel, p.independent_looks);
    let change: Vec<f32> = pair
        .from
        .elevation_m
        .iter()
        .zip(&pair.to.elevation_m)
        .map(|(a, b)| b - a)
        .collect();
    let class = vec![0.0f32; n * n];
    let stable = vec![true; n * n];
    let vg = fit(&empirical(&change, &stable, &spec));
    let k = [1.0; SLOPE_CLASSES];
    let settings = Settings::of(&p);
    let inputs = Inputs {
        change: &change,
        sigma: &model.sigma_model_m,
        cell_class: &class,
        model: &model,
        k: &k,
        spec: &spec,
        variogram: &vg,
    };
    println!("| run | cells | scales | multiscale() s | flagged cells |");
    println!("|---|---:|---|---:|---:|");
    for run in 1..=repeat {
        let t = Instant::now();
        let r = multiscale(&inputs, &settings);
        let dt = t.elapsed().as_secs_f64();
        let flagged = r.class.iter().filter(|c| **c != 0.0).count();
        println!(
            "| {run} | {} | {:?} | {dt:.3} | {flagged} |",
            n * n,
            p.block_scales_m
        );
    }
    let t = Instant::now();
    let _ = fit(&empirical(&change, &stable, &spec));
    println!(
        "variogram refit (the stage's other added step): {:.3} s",
        t.elapsed().as_secs_f64()
    );
}
