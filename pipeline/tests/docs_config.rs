//! Every config key of every registered stage is documented in docs/config.md, under the
//! heading of its section.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[test]
fn every_config_key_is_documented() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/config.md");
    let doc = std::fs::read_to_string(path).unwrap();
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
