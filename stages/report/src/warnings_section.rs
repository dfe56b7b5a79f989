//! The "Data-quality warnings" section: every warning the upstream stages recorded (ingest
//! first, cut at `max_table_rows`), then the report's own warnings with absolute folder
//! paths replaced by node names so the page stays relocatable.

use crate::html::{Page, Table};
use crate::session_data::SessionData;
use seachange_core::stage::{StageContext, Warning};
use std::path::Path;

/// The whole section; `dir` is the report's artifact folder.
pub(crate) fn warnings_section(
    ctx: &StageContext<'_>,
    page: &mut Page,
    sessions: &[SessionData],
    report_warnings: &[Warning],
    dir: &Path,
    max_rows: usize,
) {
    page.section("warnings", "Data-quality warnings");
    let (t, total) = upstream_warnings_table(sessions, max_rows);
    if total == 0 {
        page.paragraph("No warnings were recorded by the upstream stages.");
    } else {
        page.table(&t);
    }
    if !report_warnings.is_empty() {
        let t = report_warnings_table(report_warnings, &path_names(ctx, dir));
        page.warning(&format!("{} report input(s) were missing or unreadable; the affected figures say \"not available\".", report_warnings.len()));
        page.table(&t);
    }
}

/// The upstream warnings of every session (first `max_rows`, the rest counted in a note)
/// and their total.
fn upstream_warnings_table(sessions: &[SessionData], max_rows: usize) -> (Table, usize) {
    let mut t = Table::new(
        "Warnings recorded by upstream stages (ingest first)",
        &[
            "session",
            "stage",
            "code",
            "message",
            "file",
            "count",
            "first lines",
        ],
    );
    let mut total = 0usize;
    for s in sessions {
        for (st, m) in &s.manifests {
            for w in &m.record.warnings {
                total += 1;
                if t.rows.len() < max_rows {
                    let lines: Vec<String> = w.first_lines.iter().map(u64::to_string).collect();
                    t.row(vec![
                        s.name.clone(),
                        st.clone(),
                        w.code.clone(),
                        w.message.clone(),
                        w.file.clone().unwrap_or_default(),
                        w.count.to_string(),
                        lines.join(", "),
                    ]);
                }
            }
        }
    }
    if total > t.rows.len() {
        t.note = Some(format!(
            "First {} of {total} warnings; all are in the artifacts' manifest.json.",
            t.rows.len()
        ));
    }
    (t, total)
}

/// Absolute folders and the names that replace them in the page: every input folder by its
/// node name, the report's own folder (with a trailing `/`: nothing; without: `report`).
fn path_names(ctx: &StageContext<'_>, dir: &Path) -> Vec<(String, String)> {
    let mut subs: Vec<(String, String)> = ctx
        .inputs
        .iter()
        .map(|(n, d)| (d.display().to_string(), n.to_string()))
        .collect();
    subs.push((format!("{}/", dir.display()), String::new()));
    subs.push((dir.display().to_string(), "report".into()));
    subs
}

/// The report's own warnings, with the folders of `subs` replaced in order.
fn report_warnings_table(warnings: &[Warning], subs: &[(String, String)]) -> Table {
    let mut t = Table::new(
        "Report warnings (missing or unreadable inputs)",
        &["code", "message"],
    );
    for w in warnings {
        let mut m = w.message.clone();
        for (from, to) in subs {
            m = m.replace(from.as_str(), to.as_str());
        }
        t.row(vec![w.code.clone(), m]);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::stage::{Manifest, StageRecord};
    use std::collections::BTreeMap;

    fn manifest(warnings: Vec<Warning>) -> Manifest {
        Manifest {
            stage: "ingest".into(),
            version: 1,
            scope: "pre".into(),
            key: "k".into(),
            wall_s: 0.0,
            cpu_s: None,
            peak_rss_bytes: None,
            record: StageRecord {
                warnings,
                ..StageRecord::default()
            },
            files: BTreeMap::new(),
        }
    }

    #[test]
    fn upstream_warnings_are_cut_and_counted() {
        let mut s = SessionData::empty("pre", String::new());
        let w = Warning::new("gap", "a gap")
            .in_file("pings.csv")
            .with_lines(3, vec![10, 20]);
        s.manifests = vec![("ingest".into(), manifest(vec![w.clone(), w.clone(), w]))];
        let (t, total) = upstream_warnings_table(std::slice::from_ref(&s), 2);
        assert_eq!(total, 3);
        assert_eq!(t.rows.len(), 2);
        assert_eq!(
            t.rows[0],
            ["pre", "ingest", "gap", "a gap", "pings.csv", "3", "10, 20"]
        );
        assert_eq!(
            t.note.as_deref(),
            Some("First 2 of 3 warnings; all are in the artifacts' manifest.json.")
        );
        let (t, total) = upstream_warnings_table(&[s], 10);
        assert_eq!((t.rows.len(), total, t.note), (3, 3, None));
    }

    #[test]
    fn report_warnings_name_folders_not_paths() {
        let subs = vec![
            ("/cache/slam/pre-abc".to_string(), "slam[pre]".to_string()),
            ("/cache/report/x/".to_string(), String::new()),
            ("/cache/report/x".to_string(), "report".to_string()),
        ];
        let w = [
            Warning::new(
                "report_input_missing",
                "/cache/slam/pre-abc/links.csv: no such file",
            ),
            Warning::new(
                "report_figure_failed",
                "/cache/report/x/figures/a.png: failed in /cache/report/x",
            ),
        ];
        let t = report_warnings_table(&w, &subs);
        assert_eq!(t.rows[0][1], "slam[pre]/links.csv: no such file");
        assert_eq!(t.rows[1][1], "figures/a.png: failed in report");
    }
}
