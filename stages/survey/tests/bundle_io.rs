#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Round trips and every kind of broken bundle, asserting the precise messages.

use seachange_survey::sample::small_bundle;
use seachange_survey::*;
use std::path::Path;

/// Bitwise comparison (Debug prints floats shortest-round-trip, so equal text ⇔ equal bits,
/// NaN included).
fn same(a: &Bundle, b: &Bundle) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

fn written(fmt: PingFormat) -> (tempfile::TempDir, Bundle) {
    let d = tempfile::tempdir().unwrap();
    let b = small_bundle();
    write_bundle(&b, d.path(), fmt).unwrap();
    (d, b)
}

fn edit(dir: &Path, rel: &str, f: impl FnOnce(&mut Vec<String>)) {
    let p = dir.join(rel);
    let mut lines: Vec<String> = std::fs::read_to_string(&p)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    f(&mut lines);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
}

fn set_field(line: &mut String, k: usize, v: &str) {
    let mut f: Vec<String> = line.split(',').map(String::from).collect();
    f[k] = v.to_string();
    *line = f.join(",");
}

fn err(dir: &Path) -> String {
    read_bundle(dir).unwrap_err().to_string()
}

fn codes(b: &Bundle) -> Vec<&str> {
    b.warnings.iter().map(|w| w.code.as_str()).collect()
}

#[test]
fn round_trip_csv_and_parquet_is_bitwise() {
    for fmt in [PingFormat::Csv, PingFormat::Parquet] {
        let (d, b) = written(fmt);
        let back = read_bundle(d.path()).unwrap();
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
        assert!(same(&b, &back), "{fmt:?}");
        assert_eq!(back.dvl.vx_mps[3].to_bits(), f64::NAN.to_bits());
    }
}

#[test]
fn writing_one_format_removes_the_other() {
    let (d, b) = written(PingFormat::Csv);
    write_bundle(&b, d.path(), PingFormat::Parquet).unwrap();
    assert!(!d.path().join("sonar/pings.csv").exists());
    assert!(d.path().join("sonar/pings.parquet").exists());
}

#[test]
fn missing_required_file() {
    let (d, _) = written(PingFormat::Csv);
    std::fs::remove_file(d.path().join("nav/depth.csv")).unwrap();
    let e = err(d.path());
    assert!(
        e.ends_with(
            "nav/depth.csv: required file is missing; absolute pressure at the depth sensor; columns: time,pressure_dbar (see docs/bundle-format.md)"
        ),
        "{e}"
    );
    std::fs::remove_file(d.path().join("sonar/pings.csv")).unwrap();
    std::fs::write(d.path().join("nav/depth.csv"), "time,pressure_dbar\n1,2\n").unwrap();
    let e = err(d.path());
    assert!(e.contains("sonar/pings.parquet: required file is missing; multibeam soundings as sonar/pings.parquet or sonar/pings.csv"), "{e}");
    std::fs::remove_file(d.path().join("session.toml")).unwrap();
    assert!(err(d.path()).contains("session.toml: required file is missing"));
}

#[test]
fn missing_column() {
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| {
        l[0] = "time,roll_deg,pitch_deg,heading".into()
    });
    let e = err(d.path());
    assert!(
        e.ends_with("nav/attitude.csv:1: missing required column `heading_deg` (the header has: time, roll_deg, pitch_deg, heading); column names are case-sensitive, order does not matter"),
        "{e}"
    );
}

#[test]
fn missing_parquet_column() {
    let d = tempfile::tempdir().unwrap();
    let b = small_bundle();
    write_bundle(&b, d.path(), PingFormat::Csv).unwrap();
    edit(d.path(), "sonar/pings.csv", |l| {
        l[0] = "time,beam,angle,range_m".into()
    });
    let e = err(d.path());
    assert!(
        e.contains("sonar/pings.csv:1: missing required column `angle_deg`"),
        "{e}"
    );
}

#[test]
fn bad_number_names_line_and_column() {
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/depth.csv", |l| {
        set_field(&mut l[2], 1, "13x0.5")
    });
    let e = err(d.path());
    assert!(
        e.ends_with("nav/depth.csv:3: column `pressure_dbar`: cannot parse `13x0.5` as a number (expected e.g. `12.5` or `1.25e3`)"),
        "{e}"
    );
}

#[test]
fn heading_400_is_an_error() {
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| {
        set_field(&mut l[4], 3, "400")
    });
    let e = err(d.path());
    assert!(
        e.ends_with(
            "nav/attitude.csv:5: column `heading_deg`: heading 400 is outside [0, 360] degrees"
        ),
        "{e}"
    );
}

#[test]
fn roll_and_pitch_beyond_90() {
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| {
        set_field(&mut l[7], 2, "-90.5")
    });
    let e = err(d.path());
    assert!(
        e.ends_with(
            "nav/attitude.csv:8: column `pitch_deg`: pitch -90.5 is outside [-90, 90] degrees"
        ),
        "{e}"
    );
}

#[test]
fn negative_range_csv_and_parquet() {
    let (d, b) = written(PingFormat::Csv);
    edit(d.path(), "sonar/pings.csv", |l| {
        set_field(&mut l[6], 3, "-1.5")
    });
    let e = err(d.path());
    assert!(
        e.ends_with("sonar/pings.csv:7: column `range_m`: negative range -1.5 m; it must be ≥ 0"),
        "{e}"
    );
    let mut p = b.pings.clone();
    p.range_m[9] = -2.0;
    write_bundle(&b, d.path(), PingFormat::Parquet).unwrap();
    write_pings_parquet(&d.path().join("sonar/pings.parquet"), &p).unwrap();
    let e = err(d.path());
    assert!(
        e.ends_with(
            "sonar/pings.parquet: row 10: column `range_m`: negative range -2 m; it must be ≥ 0"
        ),
        "{e}"
    );
}

#[test]
fn negative_pressure_and_non_finite_time() {
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/depth.csv", |l| set_field(&mut l[2], 1, "-3"));
    assert!(err(d.path()).ends_with(
        "nav/depth.csv:3: column `pressure_dbar`: negative pressure -3 dbar; it must be ≥ 0"
    ));
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/dvl.csv", |l| set_field(&mut l[9], 0, "NaN"));
    let e = err(d.path());
    assert!(
        e.ends_with("nav/dvl.csv:10: column `time`: non-finite time `NaN`; times must be finite UTC seconds since the UNIX epoch"),
        "{e}"
    );
}

#[test]
fn duplicates_are_dropped_with_warning() {
    let (d, b) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| {
        let dup = l[3].clone();
        l.insert(4, dup);
    });
    let back = read_bundle(d.path()).unwrap();
    assert_eq!(codes(&back), vec!["duplicate_rows"]);
    let w = &back.warnings[0];
    assert_eq!(w.message, "nav/attitude.csv: 1 exact duplicate row dropped");
    assert_eq!(w.file.as_deref(), Some("nav/attitude.csv"));
    assert_eq!((w.count, w.first_lines.clone()), (1, vec![5]));
    assert_eq!(back.attitude, b.attitude);
}

#[test]
fn conflicting_times_keep_the_first() {
    let (d, b) = written(PingFormat::Csv);
    edit(d.path(), "nav/depth.csv", |l| {
        let mut dup = l[3].clone();
        set_field(&mut dup, 1, "1341");
        l.insert(4, dup);
    });
    let back = read_bundle(d.path()).unwrap();
    assert_eq!(codes(&back), vec!["conflicting_rows"]);
    assert_eq!(back.warnings[0].first_lines, vec![5]);
    assert_eq!(back.depth, b.depth);
}

#[test]
fn out_of_order_rows_are_sorted_with_warning() {
    let (d, b) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| l.swap(3, 4));
    edit(d.path(), "sonar/pings.csv", |l| l.swap(20, 40));
    let back = read_bundle(d.path()).unwrap();
    assert_eq!(codes(&back), vec!["rows_out_of_order", "rows_out_of_order"]);
    let w = &back.warnings[0];
    assert_eq!(
        w.message,
        "nav/attitude.csv: 1 row was out of time order; all rows were sorted by time"
    );
    assert_eq!((w.count, w.first_lines.clone()), (1, vec![5]));
    assert_eq!(back.warnings[1].file.as_deref(), Some("sonar/pings.csv"));
    assert!(same(
        &Bundle {
            warnings: vec![],
            ..back
        },
        &b
    ));
}

#[test]
fn beams_within_a_ping_are_sorted_silently() {
    let (d, b) = written(PingFormat::Csv);
    edit(d.path(), "sonar/pings.csv", |l| l.swap(2, 5));
    let back = read_bundle(d.path()).unwrap();
    assert!(back.warnings.is_empty(), "{:?}", back.warnings);
    assert_eq!(back.pings, b.pings);
}

#[test]
fn missing_values_dropped_but_unlocked_dvl_kept() {
    let (d, b) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| {
        set_field(&mut l[6], 1, "")
    });
    edit(d.path(), "nav/dvl.csv", |l| set_field(&mut l[8], 2, "nan"));
    let back = read_bundle(d.path()).unwrap();
    assert_eq!(codes(&back), vec!["missing_values", "missing_values"]);
    assert_eq!(
        back.warnings[0].message,
        "nav/attitude.csv: 1 row with missing values (empty fields in roll_deg) dropped"
    );
    assert_eq!(back.warnings[0].first_lines, vec![7]);
    assert_eq!(back.warnings[1].first_lines, vec![9]);
    assert_eq!(back.attitude.time_s.len(), b.attitude.time_s.len() - 1);
    // The two unlocked DVL rows (lines 5 and 6, empty velocities) are kept as NaN.
    assert_eq!(back.dvl.time_s.len(), b.dvl.time_s.len() - 1);
    assert!(!back.dvl.bottom_lock[3] && back.dvl.vx_mps[3].is_nan());
}

#[test]
fn time_gaps_are_listed() {
    let (d, _) = written(PingFormat::Csv);
    edit(d.path(), "nav/attitude.csv", |l| {
        l.drain(10..25);
    });
    let back = read_bundle(d.path()).unwrap();
    assert_eq!(codes(&back), vec!["time_gaps"]);
    let w = &back.warnings[0];
    assert!(
        w.message
            .starts_with("nav/attitude.csv: 1 gap longer than 1 s (largest 1.600 s"),
        "{}",
        w.message
    );
    // Line numbers are physical lines of the file as given.
    assert_eq!(w.first_lines, vec![11]);
}

#[test]
fn optional_files_absent_or_empty_and_unknown_beacons() {
    let (d, _) = written(PingFormat::Parquet);
    std::fs::remove_file(d.path().join("env/tide.csv")).unwrap();
    std::fs::write(d.path().join("env/ctd.csv"), "# no profile today\n").unwrap();
    edit(d.path(), "nav/lbl.csv", |l| set_field(&mut l[2], 1, "Z"));
    let back = read_bundle(d.path()).unwrap();
    assert_eq!(
        codes(&back),
        vec![
            "unknown_beacon",
            "optional_file_absent",
            "optional_file_empty"
        ]
    );
    assert!(
        back.warnings[0].message.contains("(Z)"),
        "{}",
        back.warnings[0].message
    );
    assert_eq!(back.warnings[0].first_lines, vec![3]);
    let lbl = back.lbl.unwrap();
    assert_eq!(lbl.beacon_ids, vec!["A", "B", "Z"]);
    assert_eq!(lbl.beacon[1], 2);
    assert!(back.tide.is_none() && back.ctd.is_none());
}

#[test]
fn session_toml_errors_have_line_and_column() {
    let (d, _) = written(PingFormat::Parquet);
    let p = d.path().join("session.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replace("fov_deg", "fov_dg")).unwrap();
    let e = err(d.path());
    assert!(
        e.contains("session.toml:26:1: unknown field `fov_dg`"),
        "{e}"
    );
    assert!(e.contains("did you mean `fov_deg`"), "{e}");
}

#[test]
fn both_ping_files_is_an_error() {
    let (d, b) = written(PingFormat::Parquet);
    write_pings_csv(&d.path().join("sonar/pings.csv"), &b.pings).unwrap();
    assert!(err(d.path()).ends_with("sonar: both pings.parquet and pings.csv exist; keep one"));
}

/// The example of docs/bundle-format.md §6, extracted from the document itself, must read
/// without errors (and with exactly the warnings its optional-file choices imply).
#[test]
fn documented_example_reads() {
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/bundle-format.md"),
    )
    .unwrap();
    let example = doc.split("## 6. Example").nth(1).unwrap();
    let example = example.split("## 7.").next().unwrap();
    let d = tempfile::tempdir().unwrap();
    let mut current: Option<String> = None;
    let mut in_block = false;
    let mut body = String::new();
    let mut written = 0;
    for line in example.lines() {
        if line.starts_with("```") {
            if in_block {
                if let Some(f) = current.take() {
                    let p = d.path().join(&f);
                    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                    std::fs::write(&p, &body).unwrap();
                    written += 1;
                }
                body.clear();
            }
            in_block = !in_block;
            continue;
        }
        if in_block {
            body.push_str(line);
            body.push('\n');
        } else if let Some(name) = line.strip_prefix('`').and_then(|l| l.split('`').next())
            && (name.ends_with(".csv") || name.ends_with(".toml"))
        {
            current = Some(name.to_string());
        }
    }
    assert_eq!(written, 7);
    let b = read_bundle(d.path()).unwrap();
    assert_eq!(
        codes(&b),
        vec![
            "optional_file_absent",
            "optional_file_absent",
            "optional_file_absent"
        ]
    );
    // The documented mounts are the example ROV's (Sensors::example_rov, used by the
    // simulator's defaults, the sample bundle and the navigation stage's synthetic sessions).
    assert_eq!(b.meta.sensors, Sensors::example_rov());
    assert_eq!(b.meta.noise.heading_deg, 0.05);
    assert_eq!(b.meta.noise.dvl_mps, Noise::default().dvl_mps);
    assert_eq!(b.pings.len(), 1);
    assert_eq!(b.pings.beam, vec![0, 1, 3]);
    assert!(b.dvl.vx_mps[1].is_nan() && !b.dvl.bottom_lock[1]);
    assert_eq!(b.lbl.unwrap().beacon_ids, vec!["A"]);
}

/// Ranges to several beacons at the same time are separate records: none is dropped as a
/// duplicate, while a repeated (time, beacon) still is.
#[test]
fn simultaneous_lbl_ranges_to_different_beacons_are_kept() {
    let (d, _) = written(PingFormat::Csv);
    let p = d.path().join("nav/lbl.csv");
    std::fs::write(
        &p,
        "time,beacon,range_m\n100.0,A,50.0\n100.0,B,60.0\n101.0,A,50.1\n101.0,B,60.1\n101.0,B,61.0\n",
    )
    .unwrap();
    let back = read_bundle(d.path()).unwrap();
    let lbl = back.lbl.unwrap();
    assert_eq!(lbl.time_s, vec![100.0, 100.0, 101.0, 101.0]);
    assert_eq!(lbl.range_m, vec![50.0, 60.0, 50.1, 60.1]);
    let ids: Vec<&str> = lbl
        .beacon
        .iter()
        .map(|b| lbl.beacon_ids[*b as usize].as_str())
        .collect();
    assert_eq!(ids, vec!["A", "B", "A", "B"]);
    let w = back
        .warnings
        .iter()
        .find(|w| w.code == "conflicting_rows")
        .unwrap();
    assert_eq!(w.first_lines, vec![6]);
}
