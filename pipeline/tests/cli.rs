//! The `seachange` binary: exit codes and messages for config problems, `init`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;

fn seachange() -> Command {
    Command::new(env!("CARGO_BIN_EXE_seachange"))
}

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
