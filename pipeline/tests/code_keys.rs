//! Code in the cache key, and verified artifacts, on a real pipeline: an edited library function
//! (in a scratch copy of the workspace) reruns exactly the stages built on that library and the
//! nodes downstream of them; a changed locked dependency does the same; a corrupted cached file
//! is recomputed and the outputs come back byte-identical.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{differing, one_session_config, outputs};
use seachange_pipeline::code_fingerprint::CodeTable;
use seachange_pipeline::engine::{self, Outcome, RunOptions};
use seachange_pipeline::explain::Why;
use seachange_pipeline::{cache::StatCache, plan, registry};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        let name = e.file_name();
        if p.is_dir() {
            copy_tree(&p, &to.join(name));
        } else {
            std::fs::copy(&p, to.join(name)).unwrap();
        }
    }
}

/// The files the fingerprints are computed from: root manifests, every member's Cargo.toml,
/// build.rs and src/, and the folders their sources include files from.
fn scratch_workspace() -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    let root = repo();
    for f in ["Cargo.toml", "Cargo.lock"] {
        std::fs::copy(root.join(f), d.path().join(f)).unwrap();
    }
    let ws: toml::Table = std::fs::read_to_string(root.join("Cargo.toml"))
        .unwrap()
        .parse()
        .unwrap();
    for m in ws["workspace"]["members"].as_array().unwrap() {
        let m = m.as_str().unwrap();
        let (src, dst) = (root.join(m), d.path().join(m));
        std::fs::create_dir_all(&dst).unwrap();
        for f in ["Cargo.toml", "build.rs"] {
            if src.join(f).is_file() {
                std::fs::copy(src.join(f), dst.join(f)).unwrap();
            }
        }
        copy_tree(&src.join("src"), &dst.join("src"));
    }
    copy_tree(&root.join("configs"), &d.path().join("configs"));
    copy_tree(
        &root.join("stages/report/assets"),
        &d.path().join("stages/report/assets"),
    );
    d
}

/// Insert a statement at the top of the first `pub fn` body in `file`.
fn edit_a_function(file: &Path) {
    let text = std::fs::read_to_string(file).unwrap();
    let at = text.find("pub fn ").unwrap();
    let brace = at + text[at..].find("{\n").unwrap() + 2;
    let edited = format!(
        "{}    let _edited_by_the_test = 1;\n{}",
        &text[..brace],
        &text[brace..]
    );
    std::fs::write(file, edited).unwrap();
}

fn changed_crates(a: &CodeTable, b: &CodeTable) -> Vec<String> {
    let mut out = Vec::new();
    for (name, ca) in &a.crates {
        let cb = &b.crates[name];
        if ca.sources != cb.sources {
            out.push(name.clone());
        }
        if ca.dependencies != cb.dependencies {
            out.push(format!("{name} (dependencies)"));
        }
    }
    out
}

fn whys(cfg: &Path, code: &CodeTable) -> BTreeMap<String, Why> {
    let stages = registry::default_stages();
    let mut p = plan::load(cfg, &stages).unwrap();
    p.code = code.clone();
    let stat = StatCache::load(&p.site.output_dir);
    engine::decide(&p, &stat, &[])
        .unwrap()
        .into_iter()
        .map(|s| (s.id.to_string(), s.why))
        .collect()
}

fn run(cfg: &Path, code: &CodeTable) -> engine::RunReport {
    let stages = registry::default_stages();
    let mut p = plan::load(cfg, &stages).unwrap();
    p.code = code.clone();
    engine::run(
        &p,
        &RunOptions {
            jobs: 1,
            ..RunOptions::default()
        },
    )
    .unwrap()
}

fn ran(r: &engine::RunReport) -> Vec<String> {
    r.with_outcome(Outcome::Ran)
        .into_iter()
        .map(|n| n.to_string())
        .collect()
}

#[test]
fn the_built_in_fingerprints_are_those_of_the_sources() {
    let scratch = scratch_workspace();
    let (copy, _) = CodeTable::from_workspace(scratch.path()).unwrap();
    let (here, _) = CodeTable::from_workspace(&repo()).unwrap();
    assert_eq!(
        copy, here,
        "a copy of the sources has the same fingerprints"
    );
    assert_eq!(
        here,
        plan::built_in_code(),
        "the binary's fingerprints (pipeline/build.rs) are not those of the current sources"
    );
    for stage in registry::default_stages() {
        assert!(
            here.crates.contains_key(stage.package()),
            "stage {} names package {}, which is not a workspace member",
            stage.name(),
            stage.package()
        );
    }
}

#[test]
fn an_edited_library_reruns_exactly_the_stages_built_on_it() {
    let scratch = scratch_workspace();
    let (base, _) = CodeTable::from_workspace(scratch.path()).unwrap();

    // seachange-graph (the factor-graph solver) is used by the slam stage only.
    edit_a_function(&scratch.path().join("stages/graph/src/solve/mod.rs"));
    let (graph_edited, _) = CodeTable::from_workspace(scratch.path()).unwrap();
    assert_eq!(
        changed_crates(&base, &graph_edited),
        vec!["seachange-graph"]
    );

    // A locked dependency (the TEOS-10 seawater library) of seachange-nav, its test kit and
    // seachange-sim.
    let scratch2 = scratch_workspace();
    let lock_path = scratch2.path().join("Cargo.lock");
    let lock = std::fs::read_to_string(&lock_path).unwrap();
    let at = lock.find("name = \"gsw\"").unwrap();
    let sum = at + lock[at..].find("checksum = \"").unwrap() + "checksum = \"".len();
    let flipped = if &lock[sum..sum + 1] == "0" { "1" } else { "0" };
    std::fs::write(
        &lock_path,
        format!("{}{flipped}{}", &lock[..sum], &lock[sum + 1..]),
    )
    .unwrap();
    let (lock_edited, _) = CodeTable::from_workspace(scratch2.path()).unwrap();
    assert_eq!(
        changed_crates(&base, &lock_edited),
        vec![
            "seachange-nav (dependencies)",
            "seachange-nav-testkit (dependencies)",
            "seachange-sim (dependencies)"
        ]
    );

    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    let first = run(&cfg, &base);
    assert_eq!(ran(&first).len(), 8);
    let before = outputs(&d.path().join("out"));

    let w = whys(&cfg, &graph_edited);
    let code = |c: &str| Why::CodeChanged(vec![c.to_string()]);
    assert_eq!(w["simulate[pre]"], Why::Cached);
    assert_eq!(w["ingest[pre]"], Why::Cached);
    assert_eq!(w["navigation[pre]"], Why::Cached);
    assert_eq!(w["slam[pre]"], code("seachange-graph"));
    assert_eq!(
        w["grid[pre]"],
        Why::UpstreamChanged(vec!["slam[pre]".into()])
    );
    assert!(matches!(w["export[site]"], Why::UpstreamChanged(_)));
    assert!(matches!(w["report[site]"], Why::UpstreamChanged(_)));
    assert_eq!(
        w["slam[pre]"].to_string(),
        "code changed: seachange-graph",
        "what `status` prints"
    );

    let w = whys(&cfg, &lock_edited);
    assert_eq!(w["simulate[pre]"], code("seachange-sim (dependencies)"));
    assert_eq!(
        w["ingest[pre]"],
        Why::UpstreamChanged(vec!["simulate[pre]".into()])
    );
    assert_eq!(w["navigation[pre]"], code("seachange-nav (dependencies)"));

    // The rerun does exactly that, and a no-op edit gives the same bytes.
    let second = run(&cfg, &graph_edited);
    assert_eq!(
        ran(&second),
        vec![
            "slam[pre]",
            "grid[pre]",
            "matchability[pre]",
            "export[site]",
            "report[site]"
        ]
    );
    let after = outputs(&d.path().join("out"));
    // The report's provenance table lists the (new) cache keys; everything else is identical.
    assert_eq!(differing(&before, &after), vec!["report.html"]);
}

#[test]
fn a_corrupted_cached_file_is_recomputed_with_identical_bytes() {
    let code = plan::built_in_code();
    let d = tempfile::tempdir().unwrap();
    let cfg = one_session_config(d.path(), "out");
    run(&cfg, &code);
    let out = d.path().join("out");
    let before = outputs(&out);
    let grid_dir = std::fs::read_dir(out.join(".cache/artifacts/grid/pre"))
        .unwrap()
        .flatten()
        .next()
        .unwrap()
        .path();
    // Truncate one cached grid.
    let tif = grid_dir.join("bathymetry_slam.tif");
    let bytes = std::fs::read(&tif).unwrap();
    std::fs::write(&tif, &bytes[..bytes.len() / 2]).unwrap();
    let w = whys(&cfg, &code);
    assert!(
        matches!(&w["grid[pre]"], Why::Corrupt(m) if m.contains("bathymetry_slam.tif")),
        "{:?}",
        w["grid[pre]"]
    );
    assert_eq!(w["report[site]"], Why::Cached, "the key is unchanged");
    let r = run(&cfg, &code);
    assert_eq!(ran(&r), vec!["grid[pre]"]);
    assert!(differing(&before, &outputs(&out)).is_empty());
    // A published file edited by hand is what `seachange verify` reports.
    let published = out.join("sessions/pre/bathymetry_dr.tif");
    let mut b = std::fs::read(&published).unwrap();
    let last = b.len() - 1;
    b[last] ^= 0xff;
    std::fs::write(&published, b).unwrap();
    let o = common::seachange()
        .arg("verify")
        .arg(&cfg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("grid[pre]") && text.contains("sessions/pre/bathymetry_dr.tif differs"),
        "{text}"
    );
    let (c, err) = common::run_cli(&cfg, &[]);
    assert_eq!(c, Some(0), "{err}");
    let o = common::seachange()
        .arg("verify")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "a run republishes the file");
}
