//! docs/architecture.md cannot drift: its crate table names exactly each crate's workspace
//! dependencies (and only real external ones), and its stage table (name, crate, version,
//! section) is generated from the registry. Regenerate the stage table with
//! `SEACHANGE_WRITE_DOCS=1 cargo test -p seachange-pipeline --test docs_architecture`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const BEGIN: &str = "<!-- stage table: generated from the registry by pipeline/tests/docs_architecture.rs (SEACHANGE_WRITE_DOCS=1) -->\n";
const END: &str = "<!-- end stage table -->\n";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn doc() -> String {
    std::fs::read_to_string(root().join("docs/architecture.md")).unwrap()
}

fn names(cell: &str) -> BTreeSet<String> {
    let cell = cell.split(" (").next().unwrap_or(cell);
    cell.split(',')
        .map(|s| s.trim().trim_matches('`').to_string())
        .filter(|s| !s.is_empty() && s != "—")
        .collect()
}

#[test]
fn the_crate_table_names_each_crates_actual_dependencies() {
    let text = doc();
    let start = text.find("| crate | folder |").unwrap();
    let rows: Vec<&str> = text[start..]
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .collect();
    let (table, _) =
        seachange_pipeline::code_fingerprint::CodeTable::from_workspace(&root()).unwrap();
    let mut seen = BTreeSet::new();
    for row in rows {
        let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
        let [krate, folder, _owns, workspace, external] = cells[..] else {
            panic!("row with {} cells: {row}", cells.len());
        };
        let krate = krate.trim_matches('`');
        let folder = folder.trim_matches('`');
        let code = table
            .crates
            .get(krate)
            .unwrap_or_else(|| panic!("{krate}: no such crate"));
        let actual: BTreeSet<String> = code
            .workspace_deps
            .iter()
            .map(|d| d.trim_start_matches("seachange-").to_string())
            .collect();
        assert_eq!(
            names(workspace),
            actual,
            "{krate}: workspace dependencies in the table"
        );
        let manifest: toml::Table = std::fs::read_to_string(root().join(folder).join("Cargo.toml"))
            .unwrap()
            .parse()
            .unwrap();
        let deps = manifest["dependencies"].as_table().unwrap();
        for e in names(external) {
            assert!(deps.contains_key(&e), "{krate}: `{e}` is not a dependency");
        }
        seen.insert(krate.to_string());
    }
    let all: BTreeSet<String> = table.crates.keys().cloned().collect();
    assert_eq!(seen, all, "every workspace crate has one row");
}

fn stage_table() -> String {
    let mut t = String::from(
        "| stage | crate | version | config section | what it does |\n|---|---|---|---|---|\n",
    );
    for s in seachange_pipeline::registry::default_stages() {
        t.push_str(&format!(
            "| `{}` | `{}` | {} | {} | {} |\n",
            s.name(),
            s.package(),
            s.version(),
            s.section().map_or("—".to_string(), |x| format!("`[{x}]`")),
            s.about()
        ));
    }
    t
}

#[test]
fn the_stage_table_matches_the_registry() {
    let text = doc();
    let (b, e) = (text.find(BEGIN).unwrap(), text.find(END).unwrap());
    let generated = stage_table();
    if std::env::var_os("SEACHANGE_WRITE_DOCS").is_some() {
        let new = format!("{}{BEGIN}{generated}{}", &text[..b], &text[e..]);
        std::fs::write(root().join("docs/architecture.md"), new).unwrap();
        return;
    }
    assert_eq!(
        &text[b + BEGIN.len()..e],
        generated,
        "docs/architecture.md's stage table is out of date: rerun with SEACHANGE_WRITE_DOCS=1"
    );
}
