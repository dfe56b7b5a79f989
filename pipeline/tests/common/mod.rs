//! Helpers shared by the binary-level tests: configs for the test-sized `tiny` scenario, the
//! published output tree, and the `seachange` binary.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The `seachange` binary of this build.
pub fn seachange() -> Command {
    Command::new(env!("CARGO_BIN_EXE_seachange"))
}

fn tiny_scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/scenarios/tiny.toml")
}

fn session(name: &str, seed: u64) -> String {
    format!(
        "[[sessions]]\nname = \"{name}\"\nsimulate = {{ scenario = \"{s}\", session = \"{name}\", seed = {seed} }}\nepoch = \"{name}\"\n\n",
        s = tiny_scenario().display()
    )
}

fn write_config(dir: &Path, sessions: &[(&str, u64)], out: &str) -> PathBuf {
    let mut text = "[site]\nname = \"tiny\"\norigin_lat_deg = 27.52\norigin_lon_deg = -93.47\ncrs = \"EPSG:32615\"\n\n".to_string();
    for (name, seed) in sessions {
        text.push_str(&session(name, *seed));
    }
    text.push_str(&format!("[output]\ndir = \"{out}\"\n"));
    let p = dir.join("site.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The tiny scenario's two sessions (pre, post), output folder `dir/out`.
pub fn tiny_config(dir: &Path) -> PathBuf {
    write_config(dir, &[("pre", 7), ("post", 8)], "out")
}

/// The tiny scenario's `pre` session alone (simulate → ingest → navigation → slam → grid →
/// report, a few seconds), output folder `out` (absolute or relative to `dir`).
pub fn one_session_config(dir: &Path, out: &str) -> PathBuf {
    write_config(dir, &[("pre", 7)], out)
}

/// The tiny scenario's two sessions (pre, post) as one epoch `both` (so the epoch node grids
/// two sessions together; no change pairs), output folder `dir/out`.
pub fn one_epoch_config(dir: &Path) -> PathBuf {
    let p = write_config(dir, &[("pre", 7), ("post", 8)], "out");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("epoch = \"pre\"", "epoch = \"both\"")
        .replace("epoch = \"post\"", "epoch = \"both\"");
    std::fs::write(&p, text).unwrap();
    p
}

/// Published files of an output folder (relative path → bytes), without the cache and
/// provenance.json (timings).
pub fn outputs(out: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut acc = BTreeMap::new();
    let mut stack = vec![out.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(out).unwrap().to_string_lossy().into_owned();
            if rel.starts_with(".cache") || rel == "provenance.json" {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else if rel.ends_with(".bag") {
                // BAG files carry libhdf5 object times: compare what they hold.
                acc.insert(rel, seachange_export::bag::bag_content(&p).unwrap());
            } else {
                acc.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    acc
}

/// Files that differ between two output trees (or exist in one only).
pub fn differing(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>) -> Vec<String> {
    let mut d: Vec<String> = a
        .iter()
        .filter(|(k, v)| b.get(*k) != Some(v))
        .map(|(k, _)| k.clone())
        .chain(b.keys().filter(|k| !a.contains_key(*k)).cloned())
        .collect();
    d.sort();
    d
}

/// Run `seachange -q run CONFIG` and return (exit code, stderr).
pub fn run_cli(config: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let o = seachange()
        .args(["-q", "run"])
        .arg(config)
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}
