//! Registration throughput for 10 m × 8 m submap pairs (the previous default submap size; 0.1 m cells,
//! 3 pyramid levels, ±3 m search), rayon over pairs.
//!
//! Run: `cargo run --release -p seachange-slam --example bench_registration [pairs]`

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use seachange_core::cputime::process_cpu_s as cpu_s;
use seachange_slam::heightfield::HeightField;
use seachange_slam::pose4::Pose4;
use seachange_slam::registration::{Prior, RegistrationParams, Surface, register};
use std::time::Instant;

fn terrain(x: f64, y: f64) -> f64 {
    let mut z = 20.0;
    for (k, (amp, lam, dir)) in [
        (0.15, 3.1, 0.3),
        (0.1, 4.7, 1.4),
        (0.08, 2.3, 2.2),
        (0.04, 1.1, 0.9),
    ]
    .iter()
    .enumerate()
    {
        let (s, c) = f64::sin_cos(*dir);
        z += amp * (2.0 * std::f64::consts::PI * (c * x + s * y) / lam + k as f64).sin();
    }
    z
}

fn submap(rng: &mut ChaCha8Rng, cx: f64, cy: f64) -> Surface {
    // 10 m along-track × 8 m swath, soundings every ~5 cm (256 beams, 2 Hz at 0.2 m/s).
    let mut pts = Vec::new();
    for i in 0..200 {
        for j in 0..160 {
            let x = cx + i as f64 * 0.05 + rng.r#gen::<f64>() * 0.05;
            let y = cy + j as f64 * 0.05 + rng.r#gen::<f64>() * 0.05;
            let z = terrain(x, y) + (rng.r#gen::<f64>() - 0.5) * 0.035;
            pts.push([(x - cx) as f32, (y - cy) as f32, z as f32]);
        }
    }
    let h = HeightField::from_points(pts.iter(), 0.1).unwrap_or_else(|| std::process::exit(2));
    Surface::from_finest(h, 3)
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(400);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let t0 = Instant::now();
    let mut pairs = Vec::new();
    for k in 0..n.min(64) {
        let (ax, ay) = (k as f64 * 37.0, 0.0);
        let (dx, dy) = (3.0 + rng.r#gen::<f64>(), 2.0 + rng.r#gen::<f64>());
        let a = submap(&mut rng, ax, ay);
        let b = submap(&mut rng, ax + dx, ay + dy);
        let err = (
            rng.r#gen::<f64>() * 2.0 - 1.0,
            rng.r#gen::<f64>() * 2.0 - 1.0,
        );
        let truth = Pose4::translation(dx, dy, 0.0);
        let prior = Prior {
            a_from_b: Pose4::translation(dx + err.0, dy + err.1, 0.0),
            gate: None,
        };
        pairs.push((a, b, truth, prior));
    }
    println!(
        "built {} distinct pairs in {:.2} s",
        pairs.len(),
        t0.elapsed().as_secs_f64()
    );
    let params = RegistrationParams::default();
    println!(
        "| threads | pairs | wall s | CPU s | pairs/s (wall) | pairs/CPU-s | accepted | max error of accepted, m |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap_or_else(|_| std::process::exit(2));
        let t = Instant::now();
        let c0 = cpu_s();
        let out: Vec<(bool, f64, &'static str)> = pool.install(|| {
            (0..n)
                .into_par_iter()
                .map(|i| {
                    let (a, b, truth, prior) = &pairs[i % pairs.len()];
                    let r = register(a, b, prior, &params);
                    let e = r.a_from_b.difference(truth);
                    (r.accepted(), e[0].hypot(e[1]), r.reason.as_str())
                })
                .collect()
        });
        let wall = t.elapsed().as_secs_f64();
        let cpu = cpu_s() - c0;
        let acc = out.iter().filter(|o| o.0).count();
        let maxe = out.iter().filter(|o| o.0).map(|o| o.1).fold(0.0, f64::max);
        let mut reasons = std::collections::BTreeMap::new();
        for o in &out {
            *reasons.entry(o.2).or_insert(0usize) += 1;
        }
        eprintln!("decisions: {reasons:?}");
        println!(
            "| {threads} | {n} | {wall:.3} | {cpu:.2} | {:.0} | {:.0} | {acc} | {maxe:.4} |",
            n as f64 / wall,
            n as f64 / cpu.max(1e-9)
        );
    }
}
