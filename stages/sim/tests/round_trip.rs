#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Issue 3 "Done when": simulate → write_bundle → read_bundle → georeference with the TRUE
//! trajectory → compare with the true terrain: median |error| within the simulated range noise.

use seachange_sim::{Scenario, Truth, simulate_to_dir};
use seachange_survey::georef::{PoseAtPing, georeference};
use seachange_survey::{PingFormat, read_bundle};

fn small(range_sigma: f64, clean: bool) -> Scenario {
    let mut s = Scenario::builtin("demo").unwrap();
    let p = &mut s.sessions[1].pattern;
    p.lines = 2;
    p.line_length_m = 8.0;
    p.cross_lines = 1;
    s.sensors.noise.range_m = range_sigma;
    if clean {
        s.sensors.errors.range_spike_fraction = 0.0;
    }
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn errors(s: &Scenario, format: PingFormat) -> (Vec<f64>, f64) {
    let dir = tempfile::tempdir().unwrap();
    let bundle_dir = dir.path().join("pre-small");
    let summary = simulate_to_dir(s, "pre-small", 5, &bundle_dir, format).unwrap();
    assert!(summary.soundings > 10_000);
    let bundle = read_bundle(&bundle_dir).unwrap();
    for w in &bundle.warnings {
        println!("ingest warning: {} {} {:?}", w.code, w.message, w.file);
    }
    let truth = Truth::read(&bundle_dir.join("truth")).unwrap();
    assert_eq!(bundle.pings.len() as u64, truth.meta.pings);
    assert_eq!(bundle.pings.soundings() as u64, truth.meta.soundings);
    // session.toml carries exactly the noise the simulator used.
    assert_eq!(bundle.meta.noise, s.sensors.noise);
    let poses: Vec<PoseAtPing> = bundle
        .pings
        .ping_time_s
        .iter()
        .map(|&t| {
            let p = truth.pose_at(t).unwrap();
            PoseAtPing {
                north_m: p.north_m,
                east_m: p.east_m,
                down_m: p.down_m,
                roll_rad: p.roll_rad,
                pitch_rad: p.pitch_rad,
                heading_rad: p.heading_rad,
            }
        })
        .collect();
    let sd = georeference(&bundle.pings, &bundle.meta.sensors.sonar, &poses).unwrap();
    let terrain = truth.session_terrain().unwrap();
    let err: Vec<f64> = (0..sd.len())
        .map(|i| sd.down_m[i] - terrain.sample_bilinear(sd.north_m[i], sd.east_m[i]))
        .filter(|e| e.is_finite())
        .collect();
    assert!(err.len() as f64 > 0.99 * sd.len() as f64);
    (err, truth.meta.noise.range_m)
}

#[test]
fn georeferenced_soundings_match_the_true_terrain_within_the_range_noise() {
    let s = small(0.02, false);
    let (err, sigma) = errors(&s, PingFormat::Parquet);
    let m = median(err.iter().map(|e| e.abs()).collect());
    println!(
        "round trip: {} soundings, median |error| {m:.4} m for range σ {sigma} m",
        err.len()
    );
    // The slant-range noise projected on the vertical: median |e| ≈ 0.674 σ cos(incidence).
    assert!(
        m < sigma && m > 0.2 * sigma,
        "median |error| {m} for σ {sigma}"
    );
}

#[test]
fn noise_free_round_trip_is_exact_to_float_precision() {
    let s = small(0.0, true);
    let (err, _) = errors(&s, PingFormat::Csv);
    let worst = err.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    // f32 ranges and angles in the files: sub-millimetre.
    assert!(worst < 1e-3, "worst {worst}");
    assert!(median(err.iter().map(|e| e.abs()).collect()) < 1e-4);
}
