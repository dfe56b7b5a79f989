//! Helpers for the workspace-level end-to-end tests: a temporary site built from the committed
//! test-sized scenario (`data/scenarios/tiny.toml`).

use std::path::{Path, PathBuf};

pub mod browser;

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// Write a config for the tiny scenario into `dir` with output folder `dir/out`.
pub fn write_tiny_config(dir: &Path) -> std::io::Result<PathBuf> {
    let scenario = repo_root().join("data/scenarios/tiny.toml");
    let text = format!(
        r#"[site]
name = "tiny-wreck"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "pre"
simulate = {{ scenario = "{s}", session = "pre", seed = 7 }}
epoch = "pre"

[[sessions]]
name = "post"
simulate = {{ scenario = "{s}", session = "post", seed = 8 }}
epoch = "post"

[[changes]]
from = "pre"
to = "post"

[output]
dir = "out"
"#,
        s = scenario.display()
    );
    let path = dir.join("site.toml");
    std::fs::write(&path, text)?;
    Ok(path)
}

/// Write the four-epoch monitoring config (`data/monitoring.toml`) into `dir` with its scenario
/// path made absolute and output folder `dir/out`.
pub fn write_monitoring_config(dir: &Path) -> std::io::Result<PathBuf> {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("data/monitoring.toml"))?
        .replace(
            "scenarios/monitoring.toml",
            &root
                .join("data/scenarios/monitoring.toml")
                .display()
                .to_string(),
        )
        .replace("../reports/monitoring", "out");
    let path = dir.join("site.toml");
    std::fs::write(&path, text)?;
    Ok(path)
}

/// BLAKE3-free content listing of an output folder (relative path → bytes), skipping the cache,
/// provenance (timestamps) and evaluation files.
pub fn published_files(out: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, acc: &mut std::collections::BTreeMap<String, Vec<u8>>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            let rel = p
                .strip_prefix(root)
                .map(|r| r.to_string_lossy().into_owned())
                .unwrap_or_default();
            if rel.starts_with(".cache") || rel == "provenance.json" || rel == "evaluation.json" {
                continue;
            }
            if p.is_dir() {
                walk(root, &p, acc);
            } else if rel.ends_with(".bag") {
                // BAG files carry libhdf5 object times: compare what they hold.
                if let Ok(content) = seachange_export::bag::bag_content(&p) {
                    acc.insert(rel, content);
                }
            } else if let Ok(bytes) = std::fs::read(&p) {
                acc.insert(rel, bytes);
            }
        }
    }
    let mut acc = std::collections::BTreeMap::new();
    walk(out, out, &mut acc);
    acc
}
