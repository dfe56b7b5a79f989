//! Ingest speed: a synthetic 10 M-sounding pings file (256 beams × 39 063 pings at 15 Hz)
//! written as CSV and Parquet in a temporary folder, then read back with the full validated
//! reader (`read_pings`: parse, checks, sort check, grouping by ping).
//!
//! Run: `cargo run --release -p seachange-survey --example bench_ingest [soundings]`

use seachange_core::cputime::process_cpu_s as cpu_s;
use seachange_survey::{IngestOptions, Pings, read_pings, write_pings_csv, write_pings_parquet};
use std::time::Instant;

fn synthetic(soundings: usize) -> Pings {
    let beams = 256usize;
    let n_pings = soundings.div_ceil(beams);
    let mut p = Pings::default();
    p.ping_start.push(0);
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    for k in 0..n_pings {
        p.ping_time_s.push(1_700_000_000.0 + k as f64 / 15.0);
        for b in 0..beams {
            if p.beam.len() == soundings {
                break;
            }
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let noise = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let a = -45.0 + 90.0 * b as f64 / 255.0;
            p.beam.push(b as u32);
            p.angle_deg.push(a as f32);
            p.range_m
                .push((4.0 / a.to_radians().cos() + 0.05 * noise) as f32);
        }
        p.ping_start.push(p.beam.len() as u32);
    }
    p
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let soundings: usize = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 10_000_000,
    };
    let pings = synthetic(soundings);
    let dir = tempfile::tempdir()?;
    let csv_dir = dir.path().join("csv");
    let pq_dir = dir.path().join("parquet");
    let t = Instant::now();
    write_pings_csv(&csv_dir.join("sonar/pings.csv"), &pings)?;
    let w_csv = t.elapsed().as_secs_f64();
    let t = Instant::now();
    write_pings_parquet(&pq_dir.join("sonar/pings.parquet"), &pings)?;
    let w_pq = t.elapsed().as_secs_f64();
    println!(
        "written: csv {w_csv:.2} s, parquet {w_pq:.2} s (threads: {})",
        rayon::current_num_threads()
    );
    println!(
        "{:<8} {:>12} {:>9} {:>9} {:>9} {:>14} {:>9} {:>12}",
        "format", "soundings", "MB", "seconds", "MB/s", "soundings/s", "cpu_s", "MB/cpu_s"
    );
    for (name, d, file) in [
        ("csv", &csv_dir, "sonar/pings.csv"),
        ("parquet", &pq_dir, "sonar/pings.parquet"),
    ] {
        let mb = std::fs::metadata(d.join(file))?.len() as f64 / 1e6;
        let c0 = cpu_s();
        let t = Instant::now();
        let (back, warnings) = read_pings(d, &IngestOptions::default())?;
        let s = t.elapsed().as_secs_f64();
        let cpu = cpu_s() - c0;
        if back != pings || !warnings.is_empty() {
            return Err(format!("{name}: read-back differs from what was written").into());
        }
        let n = back.soundings() as f64;
        println!(
            "{name:<8} {:>12} {mb:>9.1} {s:>9.3} {:>9.1} {:>14.0} {cpu:>9.2} {:>12.1}",
            back.soundings(),
            mb / s,
            n / s,
            mb / cpu
        );
    }
    Ok(())
}
