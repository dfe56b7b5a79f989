//! Every config key of every registered stage is documented in docs/config.md, under the
//! heading of its section, with its current default. Regenerate the stage sections with
//! `SEACHANGE_WRITE_DOCS=1 cargo test -p seachange-pipeline --test docs_config`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

const BEGIN: &str = "<!-- stage-sections: generated from the stages' defaults and ParamDocs -->\n";
const END: &str = "<!-- end stage-sections -->\n";

fn doc_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/config.md")
}

#[test]
fn stage_sections_match_the_code() {
    let stages = seachange_pipeline::registry::default_stages();
    let generated = seachange_pipeline::init::markdown_reference(&stages);
    let doc = std::fs::read_to_string(doc_path()).unwrap();
    let (head, current) = match (doc.find(BEGIN), doc.find(END)) {
        (Some(b), Some(e)) if e > b => (doc[..b].to_string(), doc[b + BEGIN.len()..e].to_string()),
        _ => (doc.clone(), String::new()),
    };
    if std::env::var_os("SEACHANGE_WRITE_DOCS").is_some() {
        std::fs::write(doc_path(), format!("{head}{BEGIN}\n{generated}{END}")).unwrap();
        return;
    }
    assert_eq!(
        current.trim(),
        generated.trim(),
        "docs/config.md is out of date: rerun with SEACHANGE_WRITE_DOCS=1"
    );
}

#[test]
fn every_config_key_is_documented() {
    let doc = std::fs::read_to_string(doc_path()).unwrap();
    let stages = seachange_pipeline::registry::default_stages();
    let mut missing = Vec::new();
    for (section, key) in seachange_pipeline::init::all_keys(&stages) {
        let heading = if section == "sessions" {
            "## `[[sessions]]`".to_string()
        } else {
            format!("## `[{section}]`")
        };
        let Some(start) = doc.find(&heading) else {
            missing.push(format!("section heading {heading}"));
            continue;
        };
        let rest = &doc[start + heading.len()..];
        let block = &rest[..rest.find("\n## ").unwrap_or(rest.len())];
        if !block.contains(&format!("`{key}`")) {
            missing.push(format!("[{section}] {key}"));
        }
    }
    assert!(
        missing.is_empty(),
        "undocumented in docs/config.md: {missing:#?}"
    );
}

#[test]
fn every_key_has_help_text() {
    let stages = seachange_pipeline::registry::default_stages();
    let generated = seachange_pipeline::init::markdown_reference(&stages);
    let bare: Vec<&str> = generated
        .lines()
        .filter(|l| l.starts_with("| `") && l.trim_end().ends_with("|  |"))
        .collect();
    assert!(bare.is_empty(), "keys without a ParamDoc: {bare:#?}");
}
