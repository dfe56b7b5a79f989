//! The `seachange` binary: exit codes and messages for config problems, `init`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{outputs, seachange, tiny_config};

#[test]
fn init_writes_a_template_that_names_every_section() {
    let dir = tempfile::tempdir().unwrap();
    let out = seachange().arg("init").arg(dir.path()).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.path().join("seachange.toml")).unwrap();
    for s in ["[site]", "[[sessions]]", "[output]", "origin_lat_deg"] {
        assert!(text.contains(s), "template lacks {s}");
    }
    // A second init refuses to overwrite.
    let again = seachange().arg("init").arg(dir.path()).output().unwrap();
    assert_eq!(again.status.code(), Some(2));
    // The template is a valid config except for the bundle folder it names.
    let v = seachange()
        .arg("validate")
        .arg(dir.path().join("seachange.toml"))
        .output()
        .unwrap();
    assert_eq!(v.status.code(), Some(2));
    let err = String::from_utf8_lossy(&v.stderr);
    assert!(
        err.contains("seachange.toml:12:") && err.contains("bundles/pre"),
        "{err}"
    );
}

#[test]
fn config_errors_exit_2_with_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[site]\nname = \"x\"\norigin_lat_deg = 1.0\norigin_lon_deg = 2.0\ncrs = \"EPSG:32615\"\nfoo = 1\n",
    )
    .unwrap();
    let out = seachange().arg("run").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("c.toml:6:1") && err.contains("unknown field `foo`"),
        "{err}"
    );
    let missing = seachange()
        .arg("run")
        .arg(dir.path().join("nope.toml"))
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    let usage = seachange().arg("frobnicate").output().unwrap();
    assert_eq!(usage.status.code(), Some(2));
}

#[test]
fn kill_9_mid_run_then_rerun_gives_identical_outputs() {
    let a = tempfile::tempdir().unwrap();
    let cfg = tiny_config(a.path());
    let mut child = seachange()
        .args(["-q", "run"])
        .arg(&cfg)
        .args(["--jobs", "2"])
        .spawn()
        .unwrap();
    // Wait until the run is under way (first artifacts finished), then kill -9.
    let marker = a.path().join("out/.cache/artifacts/ingest");
    let t0 = std::time::Instant::now();
    while !marker.exists() && t0.elapsed().as_secs() < 120 {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
    let rerun = seachange().args(["-q", "run"]).arg(&cfg).output().unwrap();
    assert!(
        rerun.status.success(),
        "{}",
        String::from_utf8_lossy(&rerun.stderr)
    );
    let b = tempfile::tempdir().unwrap();
    let cfg_b = tiny_config(b.path());
    let clean = seachange()
        .args(["-q", "run"])
        .arg(&cfg_b)
        .output()
        .unwrap();
    assert!(
        clean.status.success(),
        "{}",
        String::from_utf8_lossy(&clean.stderr)
    );
    let (x, y) = (
        outputs(&a.path().join("out")),
        outputs(&b.path().join("out")),
    );
    assert!(x.contains_key("report.html"));
    let differing: Vec<&String> = x
        .iter()
        .filter(|(k, v)| y.get(*k) != Some(v))
        .map(|(k, _)| k)
        .collect();
    assert!(
        differing.is_empty(),
        "differ after kill -9 + rerun: {differing:?}"
    );
    assert_eq!(x.len(), y.len());
}

#[test]
fn validate_reports_a_clean_bundle_as_clean_and_a_broken_one_precisely() {
    let dir = tempfile::tempdir().unwrap();
    let scenario =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/scenarios/tiny.toml");
    let sim = seachange()
        .arg("simulate")
        .arg(&scenario)
        .arg("--out")
        .arg(dir.path().join("bundles"))
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let cfg = dir.path().join("site.toml");
    std::fs::write(
        &cfg,
        "[site]\nname = \"v\"\norigin_lat_deg = 27.52\norigin_lon_deg = -93.47\ncrs = \"EPSG:32615\"\n\n\
         [[sessions]]\nname = \"pre\"\npath = \"bundles/pre\"\nepoch = \"pre\"\n\n[output]\ndir = \"out\"\n",
    )
    .unwrap();
    let ok = seachange().arg("validate").arg(&cfg).output().unwrap();
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(
        ok.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        stdout.contains("ingest[pre]") && stdout.trim_end().ends_with("valid"),
        "{stdout}"
    );
    // Break the attitude file: a heading of 400° on its third line.
    let att = dir.path().join("bundles/pre/nav/attitude.csv");
    let text = std::fs::read_to_string(&att).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let h = header
        .iter()
        .position(|c| c.trim() == "heading_deg")
        .unwrap();
    let data_line = lines
        .iter()
        .position(|l| !l.starts_with('#') && !l.contains("heading_deg"))
        .unwrap()
        + 1;
    let mut fields: Vec<String> = lines[data_line].split(',').map(str::to_string).collect();
    fields[h] = "400".into();
    lines[data_line] = fields.join(",");
    std::fs::write(&att, lines.join("\n") + "\n").unwrap();
    let bad = seachange().arg("validate").arg(&cfg).output().unwrap();
    assert_eq!(bad.status.code(), Some(1));
    let out = String::from_utf8_lossy(&bad.stdout);
    assert!(
        out.contains("attitude.csv") && out.contains("heading_deg"),
        "{out}"
    );
    assert!(
        out.contains(&format!(":{}", data_line + 1)),
        "line number missing: {out}"
    );
}

#[test]
fn matchability_quick_look_of_a_geotiff() {
    use seachange_matchability::synthetic::{TerrainKind, write_example_geotiff};
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("bathy.tif");
    write_example_geotiff(&grid, TerrainKind::Wreck, 2, 8.0).unwrap();
    let out = seachange()
        .args(["matchability"])
        .arg(&grid)
        .arg("--out")
        .arg(dir.path().join("m"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("windows scored of 64"), "{stdout}");
    let map = seachange_grid::read_geotiff(&dir.path().join("m/matchability.tif")).unwrap();
    assert_eq!(map.bands.len(), 9);
    assert!(map.descriptions[0].starts_with("sigma_weak_m"));
    // A missing file is a processing error naming it.
    let missing = seachange()
        .args(["matchability", "nope.tif", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.tif"));
}
