//! Records the git commit (when built from a checkout) for provenance.json, and the code
//! fingerprint of every workspace crate (src/code_fingerprint.rs) for the cache keys.

#[allow(dead_code)]
#[path = "src/code_fingerprint.rs"]
mod code_fingerprint;

use std::path::PathBuf;

fn git_commit() {
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty());
    if let Some(c) = commit {
        println!("cargo:rustc-env=SEACHANGE_GIT_COMMIT={c}");
    }
    println!("cargo:rerun-if-changed=../.git/HEAD");
    println!("cargo:rerun-if-changed=../.git/refs/heads");
}

fn code_fingerprints() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let root = manifest.parent().map(PathBuf::from).unwrap_or_default();
    let text = match code_fingerprint::CodeTable::from_workspace(&root) {
        Ok((table, watch)) => {
            for p in watch {
                println!("cargo:rerun-if-changed={}", p.display());
            }
            table.to_text()
        }
        Err(e) => {
            // Outside a checkout (e.g. a packaged crate) stages fall back to their version.
            println!(
                "cargo:warning=no code fingerprints ({e}); cache keys use the package version"
            );
            String::new()
        }
    };
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default());
    if let Err(e) = std::fs::write(out.join("code_fingerprints.txt"), text) {
        println!("cargo:warning=cannot write the code fingerprints: {e}");
        std::process::exit(1);
    }
}

fn main() {
    git_commit();
    code_fingerprints();
}
