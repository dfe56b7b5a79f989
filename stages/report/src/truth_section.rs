//! The "Accuracy against simulated truth" section: navigation metrics of every method for
//! the sessions whose bundle carries `truth/`.

use crate::html::{Page, Table};
use crate::session_data::SessionData;
use seachange_core::stage::StageContext;

/// "Accuracy against simulated truth": navigation metrics of every method for the sessions
/// whose bundle carries `truth/` (docs/evaluation.md). Sessions without truth are listed as such.
pub(crate) fn truth_section(ctx: &StageContext<'_>, page: &mut Page, sessions: &[SessionData]) {
    let ingest = ctx.inputs_of("ingest");
    let mut t = Table::new(
        "Navigation error against simulated truth (offset = best constant horizontal offset removed; depth around its constant bias)",
        &[
            "session",
            "method",
            "horizontal RMS (m)",
            "horizontal RMS, offset removed (m)",
            "depth RMS (m)",
            "heading RMS (°)",
            "mean horizontal NEES",
        ],
    );
    let mut without = Vec::new();
    for s in sessions {
        let truth = ingest
            .iter()
            .find(|(scope, _)| *scope == s.name)
            .and_then(|(_, dir)| seachange_survey::artifact::ingested_bundle_dir(dir).ok())
            .map(|b| b.join("truth"))
            .filter(|d| d.is_dir())
            .and_then(|d| seachange_sim::Truth::read(&d).ok());
        let Some(truth) = truth else {
            without.push(s.name.clone());
            continue;
        };
        for (method, table) in &s.nav {
            if let Ok(m) = seachange_sim::evaluate::nav_metrics(&truth, table) {
                t.row(vec![
                    s.name.clone(),
                    method.to_string(),
                    format!("{:.3}", m.horizontal_rms_m),
                    format!("{:.3}", m.horizontal_rms_offset_removed_m),
                    format!("{:.4}", m.depth_rms_bias_removed_m),
                    format!("{:.3}", m.heading_rms_deg),
                    format!("{:.2}", m.horizontal_nees_mean),
                ]);
            }
        }
    }
    if t.rows.is_empty() {
        return;
    }
    page.section("truth", "Accuracy against simulated truth");
    page.table(&t);
    if !without.is_empty() {
        page.paragraph(&format!("No truth for: {}.", without.join(", ")));
    }
}
