#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Truth folder round trip and the evaluation metrics on simulated truth.

use seachange_core::navtable::NavTable;
use seachange_sim::evaluate::{bathy_metrics, nav_metrics};
use seachange_sim::{Scenario, Truth, simulate_session};

fn small() -> Scenario {
    let mut s = Scenario::builtin("demo").unwrap();
    let p = &mut s.sessions[2].pattern;
    p.lines = 2;
    p.line_length_m = 6.0;
    s
}

#[test]
fn truth_round_trips_through_files() {
    let s = small();
    let (_, truth) = simulate_session(&s, "post", 2).unwrap();
    let dir = tempfile::tempdir().unwrap();
    truth.write(dir.path()).unwrap();
    let back = Truth::read(dir.path()).unwrap();
    // JSON floats round-trip to within an ulp or two (serde_json without float_roundtrip).
    assert_eq!(
        (
            &back.meta.session,
            &back.meta.epochs,
            back.meta.pings,
            back.meta.soundings
        ),
        (
            &truth.meta.session,
            &truth.meta.epochs,
            truth.meta.pings,
            truth.meta.soundings
        )
    );
    assert!((back.meta.start_time_s - truth.meta.start_time_s).abs() < 1e-6);
    assert!((back.biases.depth_bias_m - truth.biases.depth_bias_m).abs() < 1e-12);
    assert_eq!(back.biases.range_spikes, truth.biases.range_spikes);
    assert_eq!(back.trajectory, truth.trajectory);
    assert_eq!(back.beacons, truth.beacons);
    // Terrain was rounded to f32 before simulating, so the files are exact.
    assert_eq!(back.terrain("pre").unwrap(), truth.terrain("pre").unwrap());
    assert_eq!(
        back.terrain("post").unwrap(),
        truth.terrain("post").unwrap()
    );
    let ch = back.change("pre", "post").unwrap();
    // Pits lower the seafloor (negative elevation change), spoil raises it.
    let pit = &s.epochs[1].pits[0];
    let spoil = &s.epochs[1].spoil[0];
    assert!((ch.sample_bilinear(pit.north_m, pit.east_m) + pit.depth_m).abs() < 0.02);
    assert!(ch.sample_bilinear(spoil.north_m, spoil.east_m) > 0.8 * spoil.height_m);
    assert!(back.terrain("later").is_err());
    // A broken file is reported with its path.
    std::fs::write(dir.path().join("terrain_pre.col"), b"garbage").unwrap();
    let e = Truth::read(dir.path()).unwrap_err().to_string();
    assert!(e.contains("terrain_pre.col"), "{e}");
}

#[test]
fn metrics_of_truth_are_zero_and_of_a_shifted_estimate_are_the_shift() {
    let s = small();
    let (_, truth) = simulate_session(&s, "post", 2).unwrap();
    let m = nav_metrics(&truth, &truth.trajectory).unwrap();
    assert!(m.horizontal_rms_m < 1e-9 && m.depth_rms_m < 1e-9 && m.heading_rms_deg < 1e-6);
    assert!(m.horizontal_nees_mean.is_nan() && m.nees_samples == 0);
    let mut est = NavTable::default();
    let t = &truth.trajectory;
    for i in 0..t.len() {
        est.push(
            t.time_s[i],
            [t.north_m[i] + 0.3, t.east_m[i] - 0.4, t.down_m[i] + 0.05],
            [
                t.roll_deg[i].to_radians(),
                t.pitch_deg[i].to_radians(),
                (t.heading_deg[i] + 0.5).to_radians(),
            ],
            [0.5, 0.5, 0.1],
        );
    }
    let m = nav_metrics(&truth, &est).unwrap();
    assert!(
        (m.horizontal_rms_m - 0.5).abs() < 1e-6,
        "{}",
        m.horizontal_rms_m
    );
    assert!(m.horizontal_rms_offset_removed_m < 1e-6);
    assert!((m.offset_north_m - 0.3).abs() < 1e-6 && (m.offset_east_m + 0.4).abs() < 1e-6);
    assert!((m.depth_bias_m - 0.05).abs() < 1e-6 && m.depth_rms_bias_removed_m < 1e-6);
    assert!((m.heading_rms_deg - 0.5).abs() < 1e-6);
    assert!((m.horizontal_nees_mean - 1.0).abs() < 1e-6);

    let mut g = truth.terrain("post").unwrap().clone();
    g.data.iter_mut().for_each(|v| *v += 0.03);
    let b = bathy_metrics(&truth, "post", &g).unwrap();
    assert!((b.median_abs_error_m - 0.03).abs() < 1e-6 && b.median_abs_error_bias_removed_m < 1e-6);
    // Against the other epoch the excavation shows up as error at the pits only.
    let b = bathy_metrics(&truth, "pre", truth.terrain("post").unwrap()).unwrap();
    assert!(b.median_abs_error_m < 1e-9 && b.p95_abs_error_m < 0.3);
}

#[test]
#[ignore = "heavy: simulates the whole demo (~2.4 M soundings)"]
fn shipped_demo_has_one_to_three_million_soundings() {
    let s = Scenario::builtin("demo").unwrap();
    let mut total = 0;
    for sess in &s.sessions {
        let (b, t) = simulate_session(&s, &sess.name, 1).unwrap();
        assert_eq!(t.trajectory.len(), b.pings.len());
        total += b.pings.soundings();
    }
    assert!((1_000_000..=3_000_000).contains(&total), "{total}");
}

/// CI-sized version of `shipped_demo_has_one_to_three_million_soundings`: the committed test
/// scenario (`data/scenarios/tiny.toml`, "a few hundred thousand soundings") keeps its size,
/// every ping has a truth pose at the session's ping rate, and the swath is filled as the sonar
/// error model says: only the edge band's dropouts (probability falling linearly from
/// `edge_dropout_probability` to 0 across `edge_dropout_deg` at either edge) and the random
/// beam dropouts are missing.
#[test]
fn tiny_scenario_has_a_few_hundred_thousand_soundings() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/scenarios/tiny.toml"
    );
    let s = Scenario::load(path).unwrap();
    let (so, er) = (&s.sensors.sonar, &s.sensors.errors);
    let beams = f64::from(so.beams);
    let edge_loss = 2.0 * (er.edge_dropout_deg / so.fov_deg) * 0.5 * er.edge_dropout_probability;
    let expected_fill = (1.0 - edge_loss) * (1.0 - er.beam_dropout_probability);
    let mut total = 0;
    for sess in &s.sessions {
        let (b, t) = simulate_session(&s, &sess.name, 1).unwrap();
        let pings = b.pings.len();
        assert_eq!(t.trajectory.len(), pings);
        assert_eq!(t.meta.pings, pings as u64);
        assert_eq!(t.meta.soundings, b.pings.soundings() as u64);
        // Pings: the pattern's duration at the ping rate.
        let duration = t.trajectory.time_s[pings - 1] - t.trajectory.time_s[0];
        let expected = duration * sess.ping_rate_hz;
        assert!(
            (pings as f64 - expected).abs() <= 2.0,
            "{}: {pings} pings over {duration} s",
            sess.name
        );
        let fill = b.pings.soundings() as f64 / (pings as f64 * beams);
        println!(
            "{}: {pings} pings over {duration:.0} s, {} soundings, fill {fill:.4} (model {expected_fill:.4})",
            sess.name,
            b.pings.soundings()
        );
        assert!(
            (fill - expected_fill).abs() <= 0.005,
            "{}: fill {fill}, model {expected_fill}",
            sess.name
        );
        total += b.pings.soundings();
    }
    println!("tiny: {total} soundings");
    // Measured 355 902 (seed 1); the file says "a few hundred thousand".
    assert!((300_000..=420_000).contains(&total), "{total}");
}
