//! The "Provenance" section: the version and cache key of every upstream artifact, where
//! timings are kept, and the report's own version and main parameters.

use crate::html::{Page, Table};
use crate::params::ReportParams;
use crate::session_data::SessionData;
use crate::stage::ReportStage;
use seachange_core::stage::Stage;

/// The whole section.
pub(crate) fn provenance_section(page: &mut Page, sessions: &[SessionData], p: &ReportParams) {
    page.section("provenance", "Provenance");
    page.table(&upstream_artifacts_table(sessions));
    page.paragraph("Per-stage wall time, CPU time and peak memory of the run are in provenance.json (`stages[].wall_s`, `cpu_s`, `peak_rss_bytes`; the latter two only for stages that ran alone). They are left out of this page so that the same config and inputs give the same bytes.");
    page.paragraph(&format!("Report stage version {}; parameters: figure width {} px, bathymetry colour map {}, consistency colour map {}.", ReportStage.version(), p.figure_width_px, p.bathymetry_colormap, p.consistency_colormap));
}

/// Per session and upstream stage: version and the first 12 characters of the cache key.
fn upstream_artifacts_table(sessions: &[SessionData]) -> Table {
    let mut t = Table::new(
        "Upstream artifacts",
        &["session", "stage", "version", "cache key"],
    );
    for s in sessions {
        for (st, m) in &s.manifests {
            let key: String = m.key.chars().take(12).collect();
            t.row(vec![s.name.clone(), st.clone(), m.version.to_string(), key]);
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::stage::Manifest;

    #[test]
    fn keys_are_shortened_to_twelve_characters() {
        let mut s = SessionData::empty("pre", String::new());
        let m: Manifest = serde_json::from_value(serde_json::json!({
            "stage": "slam", "version": 7, "scope": "pre",
            "key": "0123456789abcdef0123", "wall_s": 1.0,
            "record": {"warnings": [], "publish": [], "summary": {}}
        }))
        .unwrap();
        s.manifests = vec![("slam".into(), m)];
        let t = upstream_artifacts_table(&[s]);
        assert_eq!(t.rows, vec![vec!["pre", "slam", "7", "0123456789ab"]]);
    }
}
