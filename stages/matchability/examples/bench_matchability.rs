//! Throughput of the online form on one core: `cargo run --release -p seachange-matchability
//! --example bench_matchability`. A lawnmower survey over synthetic textured seabed with a wreck-like block
//! field (256 beams over a 7 m swath, 10 Hz pings) is generated first, then fed ping by ping
//! to [`OnlineMatchability`] on a one-thread pool; the table gives soundings per second and the
//! multiple of real time (10 Hz × 256 beams = 2560 soundings/s), per CPU-second of the process
//! (the per-core figure; wall time is given beside it, the machine may be shared).

use seachange_core::cputime::process_cpu_s;
use seachange_matchability::MatchabilityParams;
use seachange_matchability::metrics::Model;
use seachange_matchability::online::OnlineMatchability;
use seachange_matchability::synthetic::{Terrain, TerrainKind};
use std::time::Instant;

const PING_HZ: f64 = 10.0;
const BEAMS: usize = 256;
const SWATH_M: f64 = 7.0;
const LINE_M: f64 = 40.0;
const LINE_SPACING_M: f64 = 4.0;
const LINES: usize = 6;

/// The pings of a lawnmower at `speed_mps`: lines along north, `LINE_SPACING_M` apart.
fn survey(t: &Terrain, speed_mps: f64) -> Vec<Vec<[f64; 3]>> {
    let per_line = (LINE_M / speed_mps * PING_HZ) as usize;
    let mut pings = Vec::with_capacity(per_line * LINES);
    for line in 0..LINES {
        let east = line as f64 * LINE_SPACING_M;
        for k in 0..per_line {
            let s = k as f64 * speed_mps / PING_HZ;
            let north = if line % 2 == 0 { s } else { LINE_M - s };
            pings.push(
                (0..BEAMS)
                    .map(|b| {
                        let e = east - 0.5 * SWATH_M + SWATH_M * b as f64 / (BEAMS - 1) as f64;
                        [north, e, t.height_m(north % 4.0 - 2.0, e % 4.0 - 2.0)]
                    })
                    .collect(),
            );
        }
    }
    pings
}

fn main() {
    let t = Terrain::new(TerrainKind::Wreck, 7);
    println!(
        "| speed m/s | step m | window m | pings | soundings | windows emitted | max tiles held | wall s | CPU s | soundings per CPU-s | × real time (2560/s) |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
    let Ok(pool) = pool else {
        eprintln!("no thread pool");
        return;
    };
    for (speed, step) in [(0.2, 1.0), (0.5, 1.0), (0.5, 0.5), (1.0, 1.0)] {
        let pings = survey(&t, speed);
        let soundings: usize = pings.iter().map(Vec::len).sum();
        let params = MatchabilityParams {
            step_m: step,
            ..MatchabilityParams::default()
        };
        let mut online = OnlineMatchability::new(Model::new(&params, 0.012), 2);
        let (mut emitted, mut most) = (0usize, 0usize);
        let start = Instant::now();
        let cpu0 = process_cpu_s();
        pool.install(|| {
            for p in &pings {
                emitted += online.push_ping(p).len();
                most = most.max(online.tiles());
            }
            emitted += online.finish().len();
        });
        let wall = start.elapsed().as_secs_f64();
        let cpu = process_cpu_s() - cpu0;
        let rate = soundings as f64 / cpu;
        println!(
            "| {speed} | {step} | {} | {} | {soundings} | {emitted} | {most} | {wall:.2} | {cpu:.2} | {rate:.3e} | {:.0} |",
            params.window_m,
            pings.len(),
            rate / (PING_HZ * BEAMS as f64)
        );
    }
}
