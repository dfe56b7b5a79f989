//! Gap-filling benchmark: `fill_surface` on a synthetic speckled grid the size of a demo
//! session grid (rough terrain; every other row mostly empty as with pings 10 cm apart at 5 cm
//! cells, 10 % random dropouts, 2 m wide holes between swaths).
//!
//! `cargo run --release -p seachange-grid --example bench_gapfill -- [ROWS] [COLS]`

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seachange_core::grid::GridSpec;
use seachange_grid::gapfill::{FillParams, fill_surface};
use std::time::Instant;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    let rows: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(2000);
    let cols: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1600);
    let spec = GridSpec::at_origin(rows, cols, 0.05);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut z = vec![f32::NAN; spec.len()];
    let mut observed = 0usize;
    for r in 0..rows {
        for c in 0..cols {
            let (n, e) = (r as f64 * 0.05, c as f64 * 0.05);
            let hole = (c / 400) % 2 == 1 && (c % 400) < 40;
            let speckle = r % 2 == 1 && rng.gen_bool(0.8);
            if hole || speckle || rng.gen_bool(0.1) {
                continue;
            }
            let v = -1300.0
                + 0.5 * (n / 7.0).sin()
                + 0.3 * (e / 5.0).cos()
                + 0.02 * (n * 3.0).sin() * (e * 2.0).cos()
                + rng.gen_range(-0.01..0.01);
            z[r * cols + c] = v as f32;
            observed += 1;
        }
    }
    let u = vec![0.01f32; spec.len()];
    let p = FillParams {
        max_gap_m: 0.15,
        cv_cells: 5_000,
        seed: 1,
    };
    for run in 0..3 {
        let t = Instant::now();
        let s = fill_surface(&spec, &z, &u, &p)?;
        println!(
            "run {run}: {rows} × {cols} = {} cells, {observed} observed, {} filled, {:.3} s wall, {} threads; k = {:.4} m/m, CV coverage {:.4}",
            spec.len(),
            s.filled_cells,
            t.elapsed().as_secs_f64(),
            rayon::current_num_threads(),
            s.calibration.roughness_rate_m_per_m,
            s.calibration.coverage
        );
    }
    Ok(())
}
