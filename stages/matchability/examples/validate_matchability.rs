//! The heavy validation experiment of docs/matchability.md: `cargo run --release -p
//! seachange-matchability --example validate_matchability [-- PAIRS_PER_KIND [SEED [SOUNDING_SIGMA_M]]]`.

use seachange_matchability::MatchabilityParams;
use seachange_matchability::validation::{ExperimentConfig, run_experiment};
use seachange_matchability::validation_table::{format_calibration, format_outcomes, summarise};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pairs_per_kind = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let base = ExperimentConfig::default();
    let sounding_sigma_m = args
        .get(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(base.sounding_sigma_m);
    let cfg = ExperimentConfig {
        pairs_per_kind,
        seed,
        sounding_sigma_m,
        ..base
    };
    let p = MatchabilityParams::default();
    let t = std::time::Instant::now();
    let e = run_experiment(&cfg, &p);
    println!(
        "{} pairs ({} per terrain type, seed {seed}, sounding sigma {sounding_sigma_m} m) in {:.1} s; residual sigma (median of accepted links) {:.4} m",
        e.pairs.len(),
        pairs_per_kind,
        t.elapsed().as_secs_f64(),
        e.residual_sigma_m
    );
    let rows = summarise(&e);
    println!("{}", format_outcomes(&rows));
    println!("{}", format_calibration(&rows));
}
