//! Gridding benchmark: soundings/s of the mean/std/count path and of the median path, one
//! thread and all threads, the consistency metric, and GMT (`xyz2grd -A`, `blockmedian`) on the
//! same soundings in the same run.
//!
//! `cargo run --release -p seachange-grid --example bench_grid -- [MILLIONS] [CELL_M] [ew]`
//!
//! The survey's first pass runs north–south lines; `ew` swaps north and east (east–west lines:
//! a ping's beams then spread over rows instead of columns of the row-major grid).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seachange_core::cputime::cpu_times_s as cpu_s;
use seachange_core::geodesy::LocalFrame;
use seachange_grid::{
    ConsistencyParams, GridParams, ProjectedFrame, Soundings, consistency, grid_soundings, stats,
};
use std::io::Write;
use std::process::Command;
use std::time::Instant;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn terrain(n: f64, e: f64) -> f64 {
    1300.0
        + 0.5 * (n / 7.0).sin()
        + 0.3 * (e / 5.0).cos()
        + 0.02 * (n * 3.0).sin() * (e * 2.0).cos()
}

/// A lawnmower survey over a 60 m × 60 m site at 10 m altitude: 256 beams over ±60°, 20 Hz
/// pings at 0.5 m/s, lines 4 m apart (north–south, then east–west), 60 s submaps.
fn survey(total: usize) -> Soundings {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut p = Soundings::default();
    let beams = 256;
    let alt = 10.0;
    let mut ping = 0usize;
    'outer: for pass in 0.. {
        for line in 0..16 {
            let off = -30.0 + 4.0 * f64::from(line);
            let steps = 2400; // 60 m at 2.5 cm
            for s in 0..steps {
                let along = -30.0 + 60.0 * s as f64 / steps as f64;
                let along = if line % 2 == 0 { along } else { -along };
                let (n0, e0, an, ae) = if pass % 2 == 0 {
                    (along, off, 0.0, 1.0)
                } else {
                    (off, along, 1.0, 0.0)
                };
                let submap = (ping / 1200) as u32;
                for b in 0..beams {
                    let th = (-60.0 + 120.0 * b as f64 / (beams - 1) as f64).to_radians();
                    let x = alt * th.tan();
                    let (n, e) = (n0 + an * x, e0 + ae * x);
                    let d = terrain(n, e) + 0.01 * (rng.r#gen::<f64>() - 0.5) * 3.46;
                    p.push([n, e, d], 0.02, submap);
                    if p.len() >= total {
                        break 'outer;
                    }
                }
                ping += 1;
            }
        }
    }
    p
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let v = f();
    (v, t.elapsed().as_secs_f64())
}

/// Wall and own-CPU time of `f`.
fn time_cpu<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let c0 = cpu_s().0;
    let (v, w) = time(f);
    (v, w, cpu_s().0 - c0)
}

/// Run gmt; (wall s, CPU s of the child).
fn gmt(args: &[&str]) -> Res<(f64, f64)> {
    let c0 = cpu_s().1;
    let t = Instant::now();
    // Run in the temp folder: GMT leaves a gmt.history file in its working directory.
    let out = Command::new("gmt")
        .args(args)
        .current_dir(std::env::temp_dir())
        .output()?;
    let dt = (t.elapsed().as_secs_f64(), cpu_s().1 - c0);
    if !out.status.success() {
        return Err(format!(
            "gmt {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        )
        .into());
    }
    Ok(dt)
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    let millions: f64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    let cell_m: f64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(0.05);
    let east_west = args.get(3).is_some_and(|s| s == "ew");
    let n = (millions * 1e6) as usize;
    let threads = rayon::current_num_threads();
    let (mut pts, t_gen) = time(|| survey(n));
    if east_west {
        std::mem::swap(&mut pts.north_m, &mut pts.east_m);
    }
    println!(
        "soundings {} (generated in {t_gen:.2} s), {} lines first, cell {cell_m} m, {threads} rayon threads",
        pts.len(),
        if east_west {
            "east-west"
        } else {
            "north-south"
        }
    );
    let local = LocalFrame::new(27.52, -93.47);
    let ext = pts.extent().ok_or("no soundings")?;
    let frame = ProjectedFrame::fit(&local, "EPSG:32615", ext)?;
    println!(
        "NED -> EPSG:32615 affine fit residual {:.3e} m over {:?}",
        frame.residual_m, frame.extent_m
    );
    let fast = GridParams {
        cell_m,
        median: false,
        ..GridParams::default()
    };
    let full = GridParams {
        cell_m,
        median: true,
        ..GridParams::default()
    };
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    // Warm up (page in the soundings).
    let _ = grid_soundings(&pts, &frame, &fast)?;
    let m = pts.len() as f64 / 1e6;
    // Best of 3 by CPU time: (label, wall s, CPU s).
    let mut rows: Vec<(String, f64, f64)> = Vec::new();
    let mut best = |label: &str, f: &dyn Fn() -> (f64, f64)| {
        let (w, c) = (0..3)
            .map(|_| f())
            .fold((f64::INFINITY, f64::INFINITY), |a, b| {
                (a.0.min(b.0), a.1.min(b.1))
            });
        rows.push((label.to_string(), w, c));
        (w, c)
    };
    let run = |p: &GridParams| {
        let (_, w, c) = time_cpu(|| grid_soundings(&pts, &frame, p));
        (w, c)
    };
    let fast1 = best("mean/std/count/min/max/unc, 1 thread", &|| {
        one.install(|| run(&fast))
    });
    let _fast = best("mean/std/count/min/max/unc, all threads", &|| run(&fast));
    let med1 = best("+ median, 1 thread", &|| one.install(|| run(&full)));
    let _med = best("+ median, all threads", &|| run(&full));
    let g = grid_soundings(&pts, &frame, &full)?;
    let spec = g.spec;
    let cons = ConsistencyParams::default();
    let (c, tw, tc) = time_cpu(|| consistency(&pts, &frame, &spec, &cons, 1));
    rows.push(("consistency (defaults), all threads".into(), tw, tc));
    let c = c?;
    let cs = stats(&c);
    println!(
        "grid {} x {} cells, {} occupied, {} soundings used",
        spec.rows,
        spec.cols,
        g.occupied_cells(),
        g.soundings_used
    );
    println!(
        "consistency median {:.4} m, rms {:.4} m, p95 {:.4} m over {} cells (noise 1 cm uniform)",
        cs.median, cs.rms, cs.p95, cs.cells
    );
    println!("\n| seachange step | wall s | CPU s | M soundings/s (wall) | M soundings/CPU-s |");
    println!("|---|---:|---:|---:|---:|");
    for (label, w, c) in &rows {
        println!(
            "| {label} | {w:.3} | {c:.2} | {:.1} | {:.1} |",
            m / w,
            m / c
        );
    }

    // GMT on the same soundings (projected x, y, z as binary doubles).
    if Command::new("gmt").arg("--version").output().is_err() {
        println!("gmt not installed: skipping the comparison");
        return Ok(());
    }
    let dir = tempfile::tempdir()?;
    let xyz = dir.path().join("soundings.b");
    {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&xyz)?);
        for i in 0..pts.len() {
            let (x, y) = frame.to_projected(pts.north_m[i], pts.east_m[i]);
            for v in [x, y, pts.down_m[i]] {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        w.flush()?;
    }
    let region = format!(
        "-R{}/{}/{}/{}",
        spec.east0_m,
        spec.east0_m + spec.cols as f64 * spec.cell_m,
        spec.north0_m,
        spec.north0_m + spec.rows as f64 * spec.cell_m
    );
    let inc = format!("-I{}", spec.cell_m);
    let x = xyz.to_string_lossy().to_string();
    let out_tif = dir.path().join("mean.tif").to_string_lossy().to_string();
    let out_med = dir.path().join("median.b").to_string_lossy().to_string();
    let mut gmt_rows: Vec<(&str, f64, f64)> = Vec::new();
    for (label, a) in [
        ("xyz2grd -Am (mean)", "-Am"),
        ("xyz2grd -An (count)", "-An"),
        ("xyz2grd -AS (std)", "-AS"),
    ] {
        let g_arg = format!("-G{out_tif}=gd:GTiff");
        let (w, c) = gmt(&["xyz2grd", &x, "-bi3d", &region, &inc, "-r", a, &g_arg])?;
        gmt_rows.push((label, w, c));
        if a == "-Am" {
            // Cross-check GMT's mean against ours (GMT writes north-up).
            let ds = gdal::Dataset::open(&out_tif)?;
            let (cols, rws) = ds.raster_size();
            let band = ds.rasterband(1)?;
            let v = band.read_as::<f32>((0, 0), (cols, rws), (cols, rws), None)?;
            let mut worst = 0.0f64;
            let mut both = 0usize;
            let mut mismatch = 0usize;
            for r in 0..rws.min(spec.rows) {
                for c in 0..cols.min(spec.cols) {
                    let a = v.data()[r * cols + c];
                    let b = g.mean_depth_m[(spec.rows - 1 - r) * spec.cols + c];
                    match (a.is_finite(), b.is_finite()) {
                        (true, true) => {
                            both += 1;
                            worst = worst.max(f64::from((a - b).abs()));
                        }
                        (false, false) => {}
                        _ => mismatch += 1,
                    }
                }
            }
            println!(
                "GMT -Am grid {cols} x {rws}: {both} cells in both, max |mean diff| {worst:.2e} m, {mismatch} cells occupied in one only"
            );
        }
    }
    let (w, c) = gmt(&[
        "blockmedian",
        &x,
        "-bi3d",
        "-bo3d",
        &region,
        &inc,
        "-r",
        "-C",
        &format!("->{out_med}"),
    ])?;
    gmt_rows.push(("blockmedian -C", w, c));
    println!("\n| GMT 6.4 step | wall s | CPU s | M soundings/s (wall) | M soundings/CPU-s |");
    println!("|---|---:|---:|---:|---:|");
    for (label, w, c) in &gmt_rows {
        println!(
            "| {label} | {w:.3} | {c:.2} | {:.1} | {:.1} |",
            m / w,
            m / c
        );
    }
    let gmt_msc: f64 = gmt_rows.iter().take(3).map(|r| r.2).sum();
    let gmt_mean = gmt_rows.first().map_or(f64::NAN, |r| r.2);
    let gmt_med = gmt_rows.get(3).map_or(f64::NAN, |r| r.2);
    println!(
        "\nratio of CPU times (GMT / seachange 1 thread, same run): mean+count+std {:.1}x (three xyz2grd runs) and {:.1}x (xyz2grd -Am alone); median {:.1}x (blockmedian)",
        gmt_msc / fast1.1,
        gmt_mean / fast1.1,
        gmt_med / med1.1
    );
    println!(
        "per core (1 thread, CPU time): {:.1} M soundings/s mean/std/count path, {:.1} M/s with median",
        m / fast1.1,
        m / med1.1
    );
    Ok(())
}
