//! The `report` stage: reads every session's ingest, navigation, slam and grid artifacts,
//! draws the figures and writes `report.html` (the page is assembled in `build_report.rs`).

use crate::build_report::build_report;
use crate::navigation_accuracy::NAVIGATION_ACCURACY_FILE;
use crate::params::{DOCS, ReportParams};
use crate::session_data::UPSTREAM;
use seachange_core::change_pairs::SERIES_SCOPE;
use seachange_core::config::{ConfigDoc, ConfigError, SiteConfig};
use seachange_core::methods::{NAV_METHODS, epoch_grid_scope};
use seachange_core::stage::{
    Instance, NodeId, ParamDoc, Stage, StageContext, StageError, default_typed, resolve_typed,
};

/// The report stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReportStage;

impl Stage for ReportStage {
    fn package(&self) -> &'static str {
        env!("CARGO_PKG_NAME")
    }
    fn name(&self) -> &'static str {
        "report"
    }
    fn version(&self) -> u32 {
        12
    }
    fn about(&self) -> &'static str {
        "HTML report with maps, consistency, trajectory, factor graph and tables"
    }
    fn section(&self) -> Option<&'static str> {
        Some("report")
    }
    fn default_params(&self) -> serde_json::Value {
        default_typed::<ReportParams>()
    }
    fn param_docs(&self) -> &'static [ParamDoc] {
        DOCS
    }
    fn resolve_params(&self, doc: &ConfigDoc) -> Result<serde_json::Value, ConfigError> {
        resolve_typed::<ReportParams>(doc, "report", DOCS)
    }
    fn instances(&self, site: &SiteConfig) -> Result<Vec<Instance>, ConfigError> {
        let mut inputs = Vec::new();
        let mut optional = Vec::new();
        for s in &site.sessions {
            for st in UPSTREAM {
                inputs.push(NodeId::new(st, s.name()));
            }
            for m in NAV_METHODS.iter().filter(|m| m.site_wide) {
                optional.push(NodeId::new("grid", &m.grid_scope(s.name())));
                let node = NodeId::new(m.stage, &m.nav_scope(s.name()));
                if !optional.contains(&node) {
                    optional.push(node);
                }
            }
        }
        for s in &site.sessions {
            optional.push(NodeId::new("matchability", s.name()));
        }
        for c in &site.changes {
            optional.push(NodeId::new("change", &c.scope()));
        }
        for e in site.epochs() {
            optional.push(NodeId::new("grid", &epoch_grid_scope(&e)));
        }
        optional.push(NodeId::new("change", SERIES_SCOPE));
        let mut instance = Instance::site(inputs).with_optional(optional);
        // `seachange evaluate`'s navigation accuracy, when written: a keyed input file, so
        // the next run rebuilds the report (and only the report) to show it.
        let accuracy = site.output_dir.join(NAVIGATION_ACCURACY_FILE);
        if accuracy.is_file() {
            instance.input_files.push(accuracy);
        }
        Ok(vec![instance])
    }
    fn run(&self, ctx: &mut StageContext<'_>) -> Result<(), StageError> {
        let p: ReportParams = ctx.params()?;
        p.check().map_err(|e| StageError::Params(e.to_string()))?;
        let out = build_report(ctx, &p)?;
        for w in out.warnings {
            ctx.warn(w);
        }
        ctx.publish("report.html", "report.html");
        for f in &out.files {
            ctx.publish(f, f);
        }
        ctx.summary("report_figures", serde_json::json!(out.files.len()));
        Ok(())
    }
}
