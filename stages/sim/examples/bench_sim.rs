//! Simulator benchmark:
//! `cargo run --release -p seachange-sim --example bench_sim [-- SCENARIO [SESSION...] [--write DIR]]`.
//!
//! Simulates each session in memory (default: every session of `monterrey`) and prints a table
//! of pings, soundings, dive hours, wall time and soundings per second, with the rayon thread
//! count. With `--write DIR` each session is also written as a bundle (Parquet pings + truth)
//! to `DIR/<session>/` and the write time is reported.
//! Target: a 10 M-sounding session in under 60 s on 2 cores.

use seachange_sim::{Scenario, simulate_session, simulate_to_dir};
use seachange_survey::PingFormat;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let write = match args.iter().position(|a| a == "--write") {
        Some(i) if i + 1 < args.len() => {
            let dir = args.remove(i + 1);
            args.remove(i);
            Some(std::path::PathBuf::from(dir))
        }
        _ => None,
    };
    let scenario_name = args.first().map_or("monterrey", String::as_str);
    let scenario = Scenario::load(scenario_name)?;
    let sessions: Vec<String> = if args.len() > 1 {
        args[1..].to_vec()
    } else {
        scenario.sessions.iter().map(|s| s.name.clone()).collect()
    };
    println!(
        "scenario {scenario_name}, rayon threads {}",
        rayon::current_num_threads()
    );
    println!(
        "{:<12} {:>8} {:>11} {:>8} {:>9} {:>12} {:>9}",
        "session", "pings", "soundings", "dive_h", "sim_s", "soundings/s", "write_s"
    );
    for s in &sessions {
        let (pings, soundings, hours, sim_s, write_s) = match &write {
            Some(dir) => {
                let sum = simulate_to_dir(&scenario, s, 1, &dir.join(s), PingFormat::Parquet)?;
                (
                    sum.pings as usize,
                    sum.soundings as usize,
                    sum.duration_s / 3600.0,
                    sum.simulate_s,
                    sum.write_s,
                )
            }
            None => {
                let t = std::time::Instant::now();
                let (bundle, truth) = simulate_session(&scenario, s, 1)?;
                let wall = t.elapsed().as_secs_f64();
                let hours = (truth.meta.end_time_s - truth.meta.start_time_s) / 3600.0;
                (
                    bundle.pings.len(),
                    bundle.pings.soundings(),
                    hours,
                    wall,
                    f64::NAN,
                )
            }
        };
        println!(
            "{:<12} {:>8} {:>11} {:>8.2} {:>9.2} {:>12.0} {:>9.2}",
            s,
            pings,
            soundings,
            hours,
            sim_s,
            soundings as f64 / sim_s,
            write_s
        );
    }
    Ok(())
}
