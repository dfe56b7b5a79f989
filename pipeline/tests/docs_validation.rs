//! docs/validation.md cannot drift from the code it cites: every file or folder it names exists,
//! every `--example` exists, and every test function it names (in the "What CI runs" table: the
//! CI-sized test and the heavy version it mirrors) is defined in the workspace.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Backticked spans of a line.
fn ticks(line: &str) -> Vec<&str> {
    line.split('`').skip(1).step_by(2).collect()
}

fn rust_sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() && name != "target" && !name.starts_with('.') {
            rust_sources(&p, out);
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

/// A path as cited: from the repository root, or inside one of the crates.
fn cited_path_exists(t: &str) -> bool {
    let t = t.split(':').next().unwrap_or(t);
    let crates = ["", "pipeline", "tests"]
        .into_iter()
        .map(|c| root().join(c))
        .chain(
            std::fs::read_dir(root().join("stages"))
                .unwrap()
                .flatten()
                .map(|e| e.path()),
        );
    crates.into_iter().any(|c| c.join(t).exists())
}

#[test]
fn every_file_example_and_test_named_in_validation_md_exists() {
    let doc = std::fs::read_to_string(root().join("docs/validation.md")).unwrap();
    let mut sources = Vec::new();
    for d in ["stages", "pipeline", "tests"] {
        rust_sources(&root().join(d), &mut sources);
    }
    let all_code: String = sources
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect::<Vec<_>>()
        .join("\n");
    let mut missing = Vec::new();
    let mut in_ci_table = false;
    let mut checked = 0;
    for line in doc.lines() {
        if line.starts_with("## ") {
            in_ci_table = line.contains("What CI runs");
        }
        if !line.starts_with('|') {
            continue;
        }
        let cells: Vec<&str> = line.split('|').collect();
        for t in ticks(line) {
            if let Some(ex) = t.split("--example ").nth(1) {
                let ex = ex.split_whitespace().next().unwrap_or("");
                if !cited_path_exists(&format!("examples/{ex}.rs")) {
                    missing.push(format!("example {ex}"));
                }
                checked += 1;
            } else if t.contains('/') && !t.contains(' ') && !t.starts_with("..") {
                if !cited_path_exists(t) {
                    missing.push(format!("path {t}"));
                }
                checked += 1;
            }
        }
        // The CI table's first two columns name test functions.
        if in_ci_table && cells.len() > 3 {
            for cell in &cells[1..3] {
                for t in ticks(cell) {
                    let is_ident = !t.is_empty()
                        && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                        && t.contains('_');
                    if is_ident {
                        if !all_code.contains(&format!("fn {t}(")) {
                            missing.push(format!("test fn {t}"));
                        }
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(
        checked > 20,
        "only {checked} citations found: the table format changed?"
    );
    assert!(
        missing.is_empty(),
        "docs/validation.md cites what does not exist: {missing:?}"
    );
}
