//! Timing of the heavy report steps on a site-sized grid (2000 × 2000 cells = 100 m at 5 cm).
//! Run: `cargo run -p seachange-report --release --example bench_report`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_report::hillshade::{Sun, hillshade};
use seachange_report::{Colormap, GridView, MapStyle, render_map_png};
use std::time::Instant;

fn main() {
    let n = 2000;
    let mut values = Vec::with_capacity(n * n);
    for r in 0..n {
        for c in 0..n {
            let (x, y) = (c as f32 * 0.05 - 50.0, r as f32 * 0.05 - 50.0);
            let hole = (x * x + y * y) > 2400.0;
            values.push(if hole {
                f32::NAN
            } else {
                -20.0 + 2.0 * (-(x * x + y * y) / 200.0).exp() + 0.1 * (x * 0.7).sin()
            });
        }
    }
    let g = GridView {
        cols: n,
        rows: n,
        west_m: 0.0,
        north_m: 100.0,
        cell_m: 0.05,
        values,
    };
    let dir = std::env::temp_dir().join(format!("seachange_bench_report_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!("| step | cells | time (s) |");
    println!("|---|---|---|");
    let t = Instant::now();
    let s = hillshade(&g, &Sun::default());
    println!(
        "| hillshade | {} | {:.3} |",
        s.len(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let v = g.sorted_finite();
    println!(
        "| sort finite (quantiles) | {} | {:.3} |",
        v.len(),
        t.elapsed().as_secs_f64()
    );
    let style = MapStyle {
        title: "bench".into(),
        colormap: Colormap::Viridis,
        range: (-20.0, -18.0),
        colorbar_label: "elevation (m)".into(),
        hillshade: Some(Sun::default()),
        width_px: 1600,
        axis_origin_m: (0.0, 0.0),
        x_label: "easting (m)".into(),
        y_label: "northing (m)".into(),
    };
    let t = Instant::now();
    render_map_png(&dir.join("map.png"), &g, &style).unwrap();
    println!(
        "| map PNG incl. hillshade, 1600 px | {} | {:.3} |",
        g.values.len(),
        t.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
