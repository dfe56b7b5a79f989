//! The `simulate` pipeline stage and the `seachange simulate` command.
//!
//! One instance per config session with `simulate = { scenario, session, seed }` (scope = the
//! config session name). A scenario that is a file (resolved against the config folder) is a
//! declared input file, so editing it reruns the stage; the built-in scenarios' texts are
//! fingerprinted into the stage parameters, so changing them invalidates cached bundles too.
//! The run writes a complete bundle folder (Parquet pings) with `truth/` to
//! `<artifact>/bundle/`.

use crate::error::SimError;
use crate::scenario::{BUILTIN_SCENARIOS, Scenario};
use crate::simulate::{SimSummary, simulate_session, simulate_to_dir};
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::stage::{Instance, Stage, StageContext, StageError, Warning};
use seachange_survey::PingFormat;
use std::path::{Path, PathBuf};

/// Artifact sub-folder holding the bundle.
pub const BUNDLE_DIR: &str = "bundle";

/// The `simulate` stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimulateStage;

fn fnv_hex(text: &str) -> String {
    let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{h:016x}")
}

fn builtin_fingerprints() -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for name in BUILTIN_SCENARIOS {
        let text = crate::scenario::builtin_text(name).unwrap_or_default();
        m.insert(name.to_string(), serde_json::Value::String(fnv_hex(text)));
    }
    serde_json::json!({ "builtin_scenarios": m })
}

/// Where a config's `scenario` value points: a file (relative to the config folder) or a built-in.
pub fn resolve_scenario(base_dir: &Path, scenario: &str) -> Option<PathBuf> {
    let p = base_dir.join(scenario);
    (scenario.ends_with(".toml") || p.is_file()).then_some(p)
}

fn load(base_dir: &Path, scenario: &str) -> Result<Scenario, SimError> {
    match resolve_scenario(base_dir, scenario) {
        Some(p) => Scenario::from_file(&p),
        None => Scenario::builtin(scenario),
    }
}

impl Stage for SimulateStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "simulate"
    }

    fn version(&self) -> u32 {
        4
    }

    fn about(&self) -> &'static str {
        "Simulate a survey session (bundle + truth) from a scenario"
    }

    fn default_params(&self) -> serde_json::Value {
        builtin_fingerprints()
    }

    fn resolve_params(&self, _doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        Ok(builtin_fingerprints())
    }

    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let base = site.doc.base_dir();
        let mut out = Vec::new();
        for s in &site.sessions {
            let Some(spec) = &s.simulate else { continue };
            let files = match resolve_scenario(&base, &spec.scenario) {
                Some(p) => vec![p],
                None => {
                    if !BUILTIN_SCENARIOS.contains(&spec.scenario.as_str()) {
                        return Err(site.doc.error_at(
                            s.name.span().start,
                            format!(
                                "session `{}`: scenario `{}` is neither a file nor a built-in ({})",
                                s.name(),
                                spec.scenario,
                                BUILTIN_SCENARIOS.join(", ")
                            ),
                        ));
                    }
                    Vec::new()
                }
            };
            out.push(Instance::session(s.name(), Vec::new(), files));
        }
        Ok(out)
    }

    fn validate(
        &self,
        site: &SiteConfig,
        instance: &Instance,
        _params: &serde_json::Value,
    ) -> Result<Vec<Warning>, StageError> {
        let Some(session) = instance.session.as_deref().and_then(|n| site.session(n)) else {
            return Ok(Vec::new());
        };
        let Some(spec) = &session.simulate else {
            return Ok(Vec::new());
        };
        let scenario = load(&site.doc.base_dir(), &spec.scenario).map_err(StageError::failed)?;
        scenario
            .session(&spec.session)
            .map_err(StageError::failed)?;
        Ok(origin_warning(site, &scenario).into_iter().collect())
    }

    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let session = ctx.session()?;
        let spec = session.simulate.as_ref().ok_or_else(|| {
            StageError::Wiring(format!(
                "session `{}` has no `simulate` entry",
                session.name()
            ))
        })?;
        let scenario =
            load(&ctx.site.doc.base_dir(), &spec.scenario).map_err(StageError::failed)?;
        if let Some(w) = origin_warning(ctx.site, &scenario) {
            ctx.warn(w);
        }
        ctx.progress(0, 2);
        let (mut bundle, truth) =
            simulate_session(&scenario, &spec.session, spec.seed).map_err(StageError::failed)?;
        ctx.progress(1, 2);
        bundle.meta.name = session.name().to_string();
        let dir = ctx.artifact_dir.join(BUNDLE_DIR);
        seachange_survey::write_bundle(&bundle, &dir, PingFormat::Parquet)
            .map_err(|e| StageError::failed(SimError::Bundle(e.to_string())))?;
        truth
            .write(&dir.join("truth"))
            .map_err(StageError::failed)?;
        ctx.summary(
            "simulate",
            serde_json::json!({
                "scenario": scenario.name,
                "scenario_session": spec.session,
                "seed": spec.seed,
                "epoch": truth.meta.epoch,
                "pings": truth.meta.pings,
                "soundings": truth.meta.soundings,
                "duration_s": truth.meta.end_time_s - truth.meta.start_time_s,
                "biases": truth.biases,
            }),
        );
        ctx.progress(2, 2);
        Ok(())
    }
}

fn origin_warning(site: &SiteConfig, scenario: &Scenario) -> Option<Warning> {
    let dlat = (site.site.origin_lat_deg - scenario.site.origin_lat_deg).abs();
    let dlon = (site.site.origin_lon_deg - scenario.site.origin_lon_deg).abs();
    (dlat > 1e-9 || dlon > 1e-9).then(|| {
        Warning::new(
            "sim-origin-mismatch",
            format!(
                "[site] origin ({}, {}) differs from scenario `{}` origin ({}, {}); truth is in the scenario's frame, so evaluation against truth will be offset — use the scenario origin",
                site.site.origin_lat_deg,
                site.site.origin_lon_deg,
                scenario.name,
                scenario.site.origin_lat_deg,
                scenario.site.origin_lon_deg
            ),
        )
    })
}

/// `seachange simulate SCENARIO --out DIR [--seed N]`: every session of the scenario into
/// `DIR/<session>/` (Parquet pings, with `truth/`).
pub fn simulate_cli(
    scenario_path_or_name: &str,
    out_dir: &Path,
    seed: u64,
) -> Result<Vec<SimSummary>, SimError> {
    let scenario = Scenario::load(scenario_path_or_name)?;
    let mut out = Vec::new();
    for s in &scenario.sessions {
        out.push(simulate_to_dir(
            &scenario,
            &s.name,
            seed,
            &out_dir.join(&s.name),
            PingFormat::Parquet,
        )?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: &str = r#"
[site]
name = "demo"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "a"
simulate = { scenario = "demo", session = "pre-small", seed = 2 }
epoch = "pre"

[[sessions]]
name = "real"
path = "bundles/real"
epoch = "pre"

[output]
dir = "out"
"#;

    #[test]
    fn instances_only_for_simulated_sessions_and_unknown_scenario_is_an_error() {
        let doc = ConfigDoc::from_text(Path::new("/nonexistent/site.toml"), CFG);
        let site = SiteConfig::from_doc(&doc).unwrap();
        let inst = SimulateStage.instances(&site).unwrap();
        assert_eq!(inst.len(), 1);
        assert_eq!(inst[0].scope, "a");
        assert!(inst[0].input_files.is_empty());
        assert!(
            SimulateStage
                .validate(&site, &inst[0], &serde_json::Value::Null)
                .unwrap()
                .is_empty()
        );
        let bad = CFG.replace("scenario = \"demo\"", "scenario = \"nope\"");
        let doc = ConfigDoc::from_text(Path::new("/nonexistent/site.toml"), &bad);
        let site = SiteConfig::from_doc(&doc).unwrap();
        let e = SimulateStage.instances(&site).unwrap_err().to_string();
        assert!(e.contains("nope") && e.contains("demo"), "{e}");
        let files = CFG.replace("scenario = \"demo\"", "scenario = \"my.toml\"");
        let doc = ConfigDoc::from_text(Path::new("/cfg/site.toml"), &files);
        let site = SiteConfig::from_doc(&doc).unwrap();
        let inst = SimulateStage.instances(&site).unwrap();
        assert_eq!(inst[0].input_files, vec![PathBuf::from("/cfg/my.toml")]);
        assert_ne!(SimulateStage.default_params(), serde_json::Value::Null);
    }

    #[test]
    fn run_writes_a_readable_bundle_with_truth() {
        let dir = tempfile::tempdir().unwrap();
        let mut sc = crate::scenario::builtin_text("demo").unwrap().to_string();
        // Shrink pre-small to two 5 m lines.
        sc = sc
            .replacen("line_length_m = 22.0", "line_length_m = 5.0", 1)
            .replacen("lines = 6", "lines = 2", 1);
        std::fs::write(dir.path().join("tiny.toml"), sc).unwrap();
        let cfg = CFG.replace("scenario = \"demo\"", "scenario = \"tiny.toml\"");
        let doc = ConfigDoc::from_text(&dir.path().join("site.toml"), &cfg);
        let site = SiteConfig::from_doc(&doc).unwrap();
        let inst = SimulateStage.instances(&site).unwrap();
        assert_eq!(inst[0].input_files, vec![dir.path().join("tiny.toml")]);
        let art = dir.path().join("artifact");
        std::fs::create_dir_all(&art).unwrap();
        let params = SimulateStage.default_params();
        let progress = |_: u64, _: u64| {};
        let mut ctx = StageContext::new(
            &site,
            "a",
            site.session("a"),
            &params,
            &[],
            &inst[0].input_files,
            &art,
            &progress,
        );
        SimulateStage.run(&mut ctx).unwrap();
        assert!(ctx.record().warnings.is_empty());
        assert!(ctx.record().summary.contains_key("simulate"));
        let b = seachange_survey::read_bundle(&art.join(BUNDLE_DIR)).unwrap();
        assert_eq!(b.meta.name, "a");
        assert!(b.pings.soundings() > 1000);
        let t = crate::truth::Truth::read(&art.join(BUNDLE_DIR).join("truth")).unwrap();
        assert_eq!(t.meta.soundings as usize, b.pings.soundings());
    }

    #[test]
    fn cli_writes_every_session_of_a_scenario_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut sc = crate::scenario::builtin_text("demo").unwrap().to_string();
        for (a, b) in [
            ("line_length_m = 32.0", "line_length_m = 4.0"),
            ("lines = 12", "lines = 1"),
            ("line_length_m = 22.0", "line_length_m = 4.0"),
            ("lines = 6", "lines = 1"),
            ("line_length_m = 20.0", "line_length_m = 4.0"),
            ("lines = 7", "lines = 1"),
        ] {
            sc = sc.replacen(a, b, 1);
        }
        let path = dir.path().join("mini.toml");
        std::fs::write(&path, sc).unwrap();
        let out = dir.path().join("out");
        let sums = simulate_cli(path.to_str().unwrap(), &out, 1).unwrap();
        let names: Vec<&str> = sums.iter().map(|s| s.session.as_str()).collect();
        assert_eq!(names, ["pre-large", "pre-small", "post"]);
        for s in &sums {
            assert!(out.join(&s.session).join("session.toml").is_file());
            assert!(
                out.join(&s.session)
                    .join("truth")
                    .join("truth.json")
                    .is_file()
            );
            assert!(s.soundings > 0);
        }
        assert!(simulate_cli("no-such-scenario", &out, 1).is_err());
    }
}
