//! Engine semantics with stand-in stages: config errors, DAG, cache behaviour, failures,
//! determinism. The engine knows nothing about real stages, so these tests define their own.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, default_typed, resolve_typed,
};
use seachange_pipeline::engine::{self, Outcome, RunOptions, RunReport};
use seachange_pipeline::plan;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ReadParams {
    repeat: u32,
    fail: bool,
    panic: bool,
}

impl Default for ReadParams {
    fn default() -> Self {
        ReadParams {
            repeat: 1,
            fail: false,
            panic: false,
        }
    }
}

/// Per session: reads `<bundle>/data.txt`, writes it `repeat` times.
struct ReadStage;

impl Stage for ReadStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "read"
    }
    fn version(&self) -> u32 {
        1
    }
    fn about(&self) -> &'static str {
        "test reader"
    }
    fn section(&self) -> Option<&'static str> {
        Some("read")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<ReadParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        &[]
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<ReadParams>(doc, "read", &[])
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        Ok(site
            .sessions
            .iter()
            .map(|s| {
                let p = s.path.as_ref().unwrap().get_ref().join("data.txt");
                Instance::session(s.name(), vec![], vec![p])
            })
            .collect())
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: ReadParams = ctx.params()?;
        if p.fail {
            return Err(StageError::msg("asked to fail"));
        }
        std::fs::write(ctx.artifact_dir.join("partial.txt"), "x").unwrap();
        if p.panic {
            panic!("asked to panic");
        }
        let text = std::fs::read_to_string(&ctx.input_files[0]).unwrap();
        let out = text.repeat(p.repeat as usize);
        std::fs::write(ctx.artifact_dir.join("out.txt"), &out).unwrap();
        let session = ctx.session()?.name().to_string();
        ctx.publish("out.txt", &format!("sessions/{session}/out.txt"));
        ctx.summary("bytes", serde_json::json!(out.len()));
        Ok(())
    }
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct CombineParams {
    separator: String,
}

/// Site-wide: concatenates every session's output.
struct CombineStage;

impl Stage for CombineStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "combine"
    }
    fn version(&self) -> u32 {
        1
    }
    fn about(&self) -> &'static str {
        "test combiner"
    }
    fn section(&self) -> Option<&'static str> {
        Some("combine")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<CombineParams>()
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<CombineParams>(doc, "combine", &[])
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        Ok(vec![Instance::site(
            site.sessions
                .iter()
                .map(|s| NodeId::new("read", s.name()))
                .collect(),
        )])
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: CombineParams = ctx.params()?;
        let mut all = Vec::new();
        for (_, dir) in ctx.inputs_of("read") {
            all.push(std::fs::read_to_string(dir.join("out.txt")).unwrap());
        }
        std::fs::write(ctx.artifact_dir.join("all.txt"), all.join(&p.separator)).unwrap();
        ctx.publish("all.txt", "all.txt");
        ctx.summary("sessions_combined", serde_json::json!(all.len()));
        Ok(())
    }
}

fn stages() -> Vec<Box<dyn Stage>> {
    vec![Box::new(ReadStage), Box::new(CombineStage)]
}

struct Site {
    dir: tempfile::TempDir,
}

impl Site {
    fn new(extra: &str) -> Site {
        let dir = tempfile::tempdir().unwrap();
        for s in ["a", "b"] {
            std::fs::create_dir_all(dir.path().join(s)).unwrap();
            std::fs::write(dir.path().join(s).join("data.txt"), format!("data-{s};")).unwrap();
        }
        let site = Site { dir };
        site.write_config(extra);
        site
    }
    fn config(&self) -> PathBuf {
        self.dir.path().join("site.toml")
    }
    fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }
    fn write_config(&self, extra: &str) {
        let text = format!(
            r#"[site]
name = "test"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "a"
path = "a"
epoch = "pre"

[[sessions]]
name = "b"
path = "b"
epoch = "post"

[output]
dir = "out"
{extra}"#
        );
        std::fs::write(self.config(), text).unwrap();
    }
    fn run(&self) -> RunReport {
        self.run_with(RunOptions::default()).unwrap()
    }
    fn run_with(&self, opts: RunOptions) -> Result<RunReport, seachange_pipeline::PipelineError> {
        let st = stages();
        let p = plan::load(&self.config(), &st)?;
        engine::run(&p, &opts)
    }
}

fn ran(r: &RunReport) -> Vec<String> {
    r.with_outcome(Outcome::Ran)
        .iter()
        .map(|n| n.to_string())
        .collect()
}

#[test]
fn dag_has_per_session_chains_and_a_site_node() {
    let site = Site::new("");
    let st = stages();
    let p = plan::load(&site.config(), &st).unwrap();
    let ids: Vec<String> = p.nodes.iter().map(|n| n.id.to_string()).collect();
    assert_eq!(ids, vec!["read[a]", "read[b]", "combine[site]"]);
    assert_eq!(p.nodes[2].deps, vec![0, 1]);
}

#[test]
fn unknown_key_in_stage_section_names_line_and_suggestion() {
    let site = Site::new("\n[read]\nrepeet = 2\n");
    let st = stages();
    let e = plan::load(&site.config(), &st).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let msg = e.to_string();
    assert!(msg.contains("site.toml:21:1"), "{msg}");
    assert!(msg.contains("did you mean `repeat`"), "{msg}");
}

#[test]
fn wrong_type_and_unknown_section() {
    let site = Site::new("\n[read]\nrepeat = \"two\"\n");
    let st = stages();
    let msg = plan::load(&site.config(), &st).unwrap_err().to_string();
    assert!(msg.contains("site.toml:21:10"), "{msg}");
    let site = Site::new("\n[raed]\nrepeat = 2\n");
    let msg = plan::load(&site.config(), &st).unwrap_err().to_string();
    assert!(msg.contains("site.toml:20:2"), "{msg}");
    assert!(msg.contains("did you mean `read`"), "{msg}");
}

#[test]
fn missing_input_file_is_reported() {
    let site = Site::new("");
    std::fs::remove_file(site.dir.path().join("b/data.txt")).unwrap();
    let e = site
        .run_with(RunOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("b/data.txt"), "{e}");
}

#[test]
fn second_run_does_nothing() {
    let site = Site::new("");
    let r1 = site.run();
    assert_eq!(ran(&r1).len(), 3);
    let r2 = site.run();
    assert!(ran(&r2).is_empty());
    assert_eq!(r2.with_outcome(Outcome::Cached).len(), 3);
    assert_eq!(
        std::fs::read_to_string(site.out().join("all.txt")).unwrap(),
        "data-a;data-b;"
    );
}

#[test]
fn param_change_reruns_that_stage_and_dependents_only() {
    let site = Site::new("");
    site.run();
    site.write_config("\n[combine]\nseparator = \"|\"\n");
    let dry = site
        .run_with(RunOptions {
            dry_run: true,
            ..RunOptions::default()
        })
        .unwrap();
    let would: Vec<String> = dry
        .nodes
        .iter()
        .filter(|n| n.outcome == Outcome::WouldRun)
        .map(|n| format!("{} {}", n.status.id, n.status.why))
        .collect();
    assert_eq!(would, vec!["combine[site] param changed: separator"]);
    let r = site.run();
    assert_eq!(ran(&r), vec!["combine[site]"]);
    site.write_config("\n[combine]\nseparator = \"|\"\n[read]\nrepeat = 2\n");
    let r = site.run();
    assert_eq!(ran(&r), vec!["read[a]", "read[b]", "combine[site]"]);
}

#[test]
fn touching_a_file_reruns_nothing_and_changing_it_reruns_its_session() {
    let site = Site::new("");
    site.run();
    let f = site.dir.path().join("a/data.txt");
    let text = std::fs::read(&f).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&f, &text).unwrap(); // same bytes, new mtime
    let r = site.run();
    assert!(ran(&r).is_empty(), "{:?}", ran(&r));
    std::fs::write(&f, "changed;").unwrap();
    let dry = site
        .run_with(RunOptions {
            dry_run: true,
            ..RunOptions::default()
        })
        .unwrap();
    let why: Vec<String> = dry
        .nodes
        .iter()
        .filter(|n| n.outcome == Outcome::WouldRun)
        .map(|n| format!("{} {}", n.status.id, n.status.why))
        .collect();
    assert_eq!(
        why,
        vec![
            "read[a] input changed: a/data.txt".to_string(),
            "combine[site] upstream changed: read[a]".to_string()
        ]
    );
    let r = site.run();
    assert_eq!(ran(&r), vec!["read[a]", "combine[site]"]);
}

fn artifacts_of(out: &Path, stage: &str) -> Vec<PathBuf> {
    let root = out.join(".cache/artifacts").join(stage);
    let mut v = Vec::new();
    for scope in std::fs::read_dir(root).into_iter().flatten().flatten() {
        for k in std::fs::read_dir(scope.path())
            .into_iter()
            .flatten()
            .flatten()
        {
            v.push(k.path());
        }
    }
    v
}

#[test]
fn failing_or_panicking_stage_leaves_no_artifact_and_rerun_completes() {
    for what in ["fail", "panic"] {
        let site = Site::new(&format!("\n[read]\n{what} = true\n"));
        let e = site.run_with(RunOptions::default()).unwrap_err();
        assert_eq!(e.exit_code(), 1);
        assert!(e.to_string().contains("read[a]"), "{e}");
        assert!(artifacts_of(&site.out(), "read").is_empty());
        assert!(!site.out().join("all.txt").exists());
        let tmp = site.out().join(".cache/tmp");
        let leftovers = std::fs::read_dir(&tmp).map(|d| d.count()).unwrap_or(0);
        assert_eq!(leftovers, 0, "temporary folders left behind");
        site.write_config("");
        let r = site.run();
        assert_eq!(ran(&r).len(), 3);
    }
}

#[test]
fn interrupted_run_leftovers_are_ignored_and_cleaned() {
    let site = Site::new("");
    // What a kill -9 mid-stage leaves: a temporary folder with partial output.
    let tmp = site.out().join(".cache/tmp/read-a-0123-999");
    std::fs::create_dir_all(&tmp).unwrap();
    std::fs::write(tmp.join("out.txt"), "partial").unwrap();
    let r = site.run();
    assert_eq!(ran(&r).len(), 3);
    assert!(!tmp.exists());
    assert_eq!(
        std::fs::read_to_string(site.out().join("sessions/a/out.txt")).unwrap(),
        "data-a;"
    );
}

#[test]
fn two_fresh_runs_give_identical_bytes() {
    let a = Site::new("");
    let b = Site::new("");
    a.run();
    b.run();
    for f in [
        "all.txt",
        "summary.json",
        "sessions/a/out.txt",
        "sessions/b/out.txt",
    ] {
        assert_eq!(
            std::fs::read(a.out().join(f)).unwrap(),
            std::fs::read(b.out().join(f)).unwrap(),
            "{f} differs"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.out().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["sessions"]["a"]["bytes"], 7);
    assert_eq!(summary["sessions_combined"], 2);
    let prov: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.out().join("provenance.json")).unwrap()).unwrap();
    assert_eq!(prov["stages"][0]["outcome"], "ran");
    assert!(prov["input_files"]["a/data.txt"].is_string());
}

#[test]
fn forced_stage_reruns() {
    let site = Site::new("");
    site.run();
    let r = site
        .run_with(RunOptions {
            force: vec!["read".into()],
            ..RunOptions::default()
        })
        .unwrap();
    assert_eq!(ran(&r), vec!["read[a]", "read[b]"]);
    let e = site
        .run_with(RunOptions {
            force: vec!["nope".into()],
            ..RunOptions::default()
        })
        .unwrap_err();
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn template_lists_every_key_and_parses() {
    let st = stages();
    let text = seachange_pipeline::init::template(&st);
    assert!(text.contains("repeat = 1"), "{text}");
    let doc = ConfigDoc::from_text(Path::new("/x/seachange.toml"), &text);
    let p = plan::plan(&doc, &st).unwrap();
    assert_eq!(p.params[0]["repeat"], 1);
}
