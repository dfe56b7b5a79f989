//! The `ingest` pipeline stage: per session, read and validate the bundle (from the
//! session's `path`, or from the `simulate` artifact's `bundle/`), record the warnings and
//! write the [`crate::artifact`] column files.

use crate::artifact::write_ingested;
use crate::read::{IngestOptions, read_bundle_with};
use crate::types::Bundle;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::params::Allowed;
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, Warning, default_typed,
    resolve_typed,
};
use std::path::{Path, PathBuf};

/// The ingest stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct IngestStage;

/// `[ingest]` parameter documentation.
pub const PARAM_DOCS: [ParamDoc; 8] = [
    ParamDoc {
        key: "attitude_gap_s",
        unit: "s",
        help: "nav/attitude.csv: list gaps between consecutive records longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "dvl_gap_s",
        unit: "s",
        help: "nav/dvl.csv: list gaps between consecutive records longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "depth_gap_s",
        unit: "s",
        help: "nav/depth.csv: list gaps between consecutive records longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "usbl_gap_s",
        unit: "s",
        help: "nav/usbl.csv: list gaps between consecutive fixes longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "lbl_gap_s",
        unit: "s",
        help: "nav/lbl.csv: list gaps between consecutive ranges longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "pings_gap_s",
        unit: "s",
        help: "sonar/pings.*: list gaps between consecutive pings longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "tide_gap_s",
        unit: "s",
        help: "env/tide.csv: list gaps between consecutive records longer than this",
        allowed: Allowed::positive(604_800.0),
    },
    ParamDoc {
        key: "barometer_gap_s",
        unit: "s",
        help: "env/barometer.csv: list gaps between consecutive records longer than this",
        allowed: Allowed::positive(604_800.0),
    },
];

fn list_files(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let p = e.path();
        if e.file_type()?.is_dir() {
            if dir == root && e.file_name() == crate::layout::TRUTH_DIR {
                continue;
            }
            list_files(root, &p, out)?;
        } else {
            out.push(p);
        }
    }
    Ok(())
}

/// All files of a bundle folder except `truth/`, sorted.
pub fn bundle_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut v = Vec::new();
    list_files(dir, dir, &mut v)?;
    v.sort();
    Ok(v)
}

/// Seconds spanned by the navigation series and pings of a bundle.
pub fn duration_s(b: &Bundle) -> f64 {
    let series = [
        &b.attitude.time_s,
        &b.dvl.time_s,
        &b.depth.time_s,
        &b.pings.ping_time_s,
    ];
    let lo = series
        .iter()
        .filter_map(|s| s.first())
        .fold(f64::INFINITY, |a, &x| a.min(x));
    let hi = series
        .iter()
        .filter_map(|s| s.last())
        .fold(f64::NEG_INFINITY, |a, &x| a.max(x));
    if hi >= lo { hi - lo } else { 0.0 }
}

impl Stage for IngestStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "ingest"
    }

    fn version(&self) -> u32 {
        2
    }

    fn about(&self) -> &'static str {
        "read and validate each session's survey bundle (warnings for repaired problems) into column files"
    }

    fn section(&self) -> Option<&'static str> {
        Some("ingest")
    }

    fn default_params(&self) -> serde_json::Value {
        default_typed::<IngestOptions>()
    }

    fn param_docs(&self) -> &'static [ParamDoc] {
        &PARAM_DOCS
    }

    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<IngestOptions>(doc, "ingest", &PARAM_DOCS)
    }

    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let mut out = Vec::new();
        for s in &site.sessions {
            let name = s.name();
            if let Some(p) = &s.path {
                let dir = p.get_ref();
                let files = bundle_files(dir).map_err(|e| {
                    site.doc.error_at(
                        p.span().start,
                        format!(
                            "session `{name}`: cannot list the bundle folder {}: {e}",
                            dir.display()
                        ),
                    )
                })?;
                out.push(Instance::session(name, vec![], files));
            } else {
                out.push(Instance::session(
                    name,
                    vec![NodeId::new("simulate", name)],
                    vec![],
                ));
            }
        }
        Ok(out)
    }

    fn validate(
        &self,
        site: &SiteConfig,
        instance: &Instance,
        params: &serde_json::Value,
    ) -> Result<Vec<Warning>, StageError> {
        let opts: IngestOptions = serde_json::from_value(params.clone())
            .map_err(|e| StageError::Params(e.to_string()))?;
        let Some(session) = instance.session.as_deref().and_then(|n| site.session(n)) else {
            return Err(StageError::Wiring(format!(
                "ingest instance `{}` has no session",
                instance.scope
            )));
        };
        match &session.path {
            Some(p) => read_bundle_with(p.get_ref(), &opts)
                .map(|b| b.warnings)
                .map_err(StageError::failed),
            // A simulated bundle does not exist before the simulate stage runs.
            None => Ok(Vec::new()),
        }
    }

    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let session = ctx.session()?;
        let opts: IngestOptions = ctx.params()?;
        let bundle_dir = match &session.path {
            Some(p) => p.get_ref().clone(),
            None => ctx.input("simulate")?.join("bundle"),
        };
        ctx.progress(0, 2);
        let bundle = read_bundle_with(&bundle_dir, &opts).map_err(StageError::failed)?;
        ctx.progress(1, 2);
        for w in &bundle.warnings {
            ctx.warn(w.clone());
        }
        write_ingested(&bundle, ctx.artifact_dir, &bundle_dir).map_err(StageError::failed)?;
        ctx.summary("pings", serde_json::json!(bundle.pings.len()));
        ctx.summary("soundings", serde_json::json!(bundle.pings.soundings()));
        ctx.summary("duration_s", serde_json::json!(duration_s(&bundle)));
        ctx.summary("ingest_warnings", serde_json::json!(bundle.warnings.len()));
        ctx.progress(2, 2);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::{ingested_bundle_dir, read_ingested};
    use crate::write::{PingFormat, write_bundle};

    fn site(dir: &Path) -> SiteConfig {
        let text = r#"
[site]
name = "t"
origin_lat_deg = 27.52
origin_lon_deg = -93.47
crs = "EPSG:32615"

[[sessions]]
name = "pre"
path = "bundle"
epoch = "pre"

[[sessions]]
name = "sim"
simulate = { scenario = "demo", session = "pre-large", seed = 1 }
epoch = "post"

[output]
dir = "out"
"#;
        SiteConfig::from_doc(&ConfigDoc::from_text(&dir.join("site.toml"), text)).unwrap()
    }

    #[test]
    fn instances_validate_and_run() {
        let d = tempfile::tempdir().unwrap();
        let bdir = d.path().join("bundle");
        let b = crate::sample::small_bundle();
        write_bundle(&b, &bdir, PingFormat::Parquet).unwrap();
        std::fs::create_dir_all(bdir.join("truth")).unwrap();
        std::fs::write(bdir.join("truth/terrain.csv"), "x\n").unwrap();
        // A depth row repeated at the end: out of order, then an exact duplicate.
        let depth = std::fs::read_to_string(bdir.join("nav/depth.csv")).unwrap();
        let second = depth.lines().nth(1).unwrap().to_string();
        std::fs::write(bdir.join("nav/depth.csv"), format!("{depth}{second}\n")).unwrap();

        let site = site(d.path());
        let st = IngestStage;
        let inst = st.instances(&site).unwrap();
        assert_eq!(inst.len(), 2);
        assert_eq!(inst[0].input_files.len(), 10);
        assert!(inst[0].input_files.windows(2).all(|w| w[0] < w[1]));
        assert!(
            inst[0]
                .input_files
                .iter()
                .all(|p| !p.starts_with(bdir.join("truth")))
        );
        assert_eq!(inst[1].inputs, vec![NodeId::new("simulate", "sim")]);

        let params = st.default_params();
        assert_eq!(params["attitude_gap_s"], serde_json::json!(1.0));
        let keys: Vec<&str> = params
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        let mut doc_keys: Vec<&str> = st.param_docs().iter().map(|p| p.key).collect();
        let mut keys_sorted = keys.clone();
        keys_sorted.sort();
        doc_keys.sort();
        assert_eq!(keys_sorted, doc_keys);

        let warnings = st.validate(&site, &inst[0], &params).unwrap();
        let codes: Vec<&str> = warnings.iter().map(|w| w.code.as_str()).collect();
        assert_eq!(codes, vec!["rows_out_of_order", "duplicate_rows"]);
        assert!(st.validate(&site, &inst[1], &params).unwrap().is_empty());

        let art = d.path().join("artifact");
        std::fs::create_dir_all(&art).unwrap();
        let session = site.session("pre").unwrap();
        let progress = |_: u64, _: u64| {};
        let mut ctx = StageContext::new(
            &site,
            "pre",
            Some(session),
            &params,
            &[],
            &inst[0].input_files,
            &art,
            &progress,
        );
        st.run(&mut ctx).unwrap();
        let rec = ctx.into_record();
        assert_eq!(rec.warnings, warnings);
        assert_eq!(rec.summary["pings"], serde_json::json!(20));
        assert_eq!(
            rec.summary["soundings"],
            serde_json::json!(b.pings.soundings())
        );
        let dur = rec.summary["duration_s"].as_f64().unwrap();
        assert!((dur - 4.9).abs() < 0.1, "{dur}");
        let back = read_ingested(&art).unwrap();
        assert_eq!(back.pings, b.pings);
        assert_eq!(back.depth, b.depth);
        assert_eq!(ingested_bundle_dir(&art).unwrap(), bdir);
    }

    #[test]
    fn simulated_session_reads_the_simulate_artifact() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("bundle")).unwrap();
        let sim_art = d.path().join("simulate-art");
        let b = crate::sample::small_bundle();
        write_bundle(&b, &sim_art.join("bundle"), PingFormat::Csv).unwrap();
        let site = site(d.path());
        let session = site.session("sim").unwrap();
        let params = IngestStage.default_params();
        let inputs = vec![(NodeId::new("simulate", "sim"), sim_art.clone())];
        let art = d.path().join("art");
        std::fs::create_dir_all(&art).unwrap();
        let progress = |_: u64, _: u64| {};
        let mut ctx = StageContext::new(
            &site,
            "sim",
            Some(session),
            &params,
            &inputs,
            &[],
            &art,
            &progress,
        );
        IngestStage.run(&mut ctx).unwrap();
        assert!(ctx.record().warnings.is_empty());
        assert_eq!(ingested_bundle_dir(&art).unwrap(), sim_art.join("bundle"));
        let back = read_ingested(&art).unwrap();
        assert_eq!(format!("{back:?}"), format!("{b:?}"));
    }

    #[test]
    fn bad_params_are_rejected() {
        let doc = ConfigDoc::from_text(Path::new("c.toml"), "[ingest]\npings_gap = 3.0\n");
        let e = IngestStage.resolve_params(&doc).unwrap_err().to_string();
        assert!(e.contains("c.toml:2:1"), "{e}");
        assert!(e.contains("did you mean `pings_gap_s`"), "{e}");
        let doc = ConfigDoc::from_text(Path::new("c.toml"), "[ingest]\npings_gap_s = -1.0\n");
        let e = IngestStage.resolve_params(&doc).unwrap_err().to_string();
        assert!(
            e.starts_with("c.toml:2:1: [ingest] pings_gap_s = -1.0"),
            "{e}"
        );
    }
}
