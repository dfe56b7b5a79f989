//! Time each export product for one bathymetry GeoTIFF:
//! `cargo run --release -p seachange-export --example bench_export -- path/to/bathymetry_slam.tif`
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_export::bag::{BagMetadata, write_bag};
use seachange_export::contours::{contours, levels};
use seachange_export::gpkg::write_contours;
use seachange_export::hillshade::{Light, write_hillshade};
use std::time::Instant;

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: bench_export BATHYMETRY.tif");
        std::process::exit(2);
    };
    let g = seachange_grid::read_geotiff(std::path::Path::new(&path)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cells = g.spec.len();
    let data = g.bands[0].iter().filter(|v| v.is_finite()).count();
    println!(
        "{} × {} cells ({cells}), {data} with data",
        g.spec.rows, g.spec.cols
    );
    let t = Instant::now();
    let meta = BagMetadata {
        abstract_text: "bench".into(),
        process_step: "bench".into(),
        date: ("2026-12-17".into(), "2026-12-17T00:00:00Z".into()),
    };
    write_bag(
        &dir.path().join("b.bag"),
        &g.spec,
        &g.crs_wkt,
        &g.bands[0],
        &g.bands[3],
        &meta,
    )
    .unwrap();
    println!("bag        {:>7.3} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let light = Light {
        azimuth_deg: 315.0,
        altitude_deg: 45.0,
        z_factor: 1.0,
    };
    write_hillshade(
        &dir.path().join("h.tif"),
        &g.spec,
        &g.crs_wkt,
        &g.bands[0],
        &light,
    )
    .unwrap();
    println!("hillshade  {:>7.3} s", t.elapsed().as_secs_f64());
    for interval in [0.25, 0.5, 1.0] {
        let t = Instant::now();
        let lines = contours(&g.spec, &g.bands[0], &levels(&g.bands[0], interval));
        let t_lines = t.elapsed().as_secs_f64();
        let t = Instant::now();
        write_contours(&dir.path().join("c.gpkg"), &g.crs_wkt, &lines).unwrap();
        let pts: usize = lines.iter().map(|l| l.points.len()).sum();
        println!(
            "contours {interval:.2} m: {} lines, {pts} vertices, trace {t_lines:.3} s, gpkg {:.3} s",
            lines.len(),
            t.elapsed().as_secs_f64()
        );
    }
}
