//! The "Accuracy against simulated truth" section. The comparison itself is `seachange
//! evaluate`'s (docs/evaluation.md); the report shows its `evaluation_report.json` when that
//! file is one of its input files, and otherwise, for a site with simulated sessions, a
//! one-line note saying how to get it.

use crate::html::{Page, Table};
use crate::navigation_accuracy::{NAVIGATION_ACCURACY_FILE, NavigationAccuracy};
use crate::notes::Notes;
use crate::session_data::SessionData;
use seachange_core::methods::NAV_METHODS;
use seachange_core::stage::{Manifest, StageContext};
use seachange_survey::artifact::ingested_bundle_dir;
use seachange_survey::layout::TRUTH_DIR;

const TITLE: &str = "Accuracy against simulated truth";

/// The whole section (nothing for a site without simulated sessions and no evaluation).
pub(crate) fn truth_section(
    ctx: &StageContext<'_>,
    page: &mut Page,
    sessions: &[SessionData],
    notes: &mut Notes,
) {
    let file = ctx
        .input_files
        .iter()
        .find(|p| p.file_name().is_some_and(|n| n == NAVIGATION_ACCURACY_FILE));
    let accuracy = match file.map(|p| NavigationAccuracy::read(p)) {
        Some(Ok(a)) => a,
        Some(Err(e)) => {
            notes.warnings.push(
                seachange_core::stage::Warning::new("report_input_missing", e.to_string())
                    .in_file(NAVIGATION_ACCURACY_FILE),
            );
            return;
        }
        None => {
            not_evaluated_note(ctx, page, sessions);
            return;
        }
    };
    let keys = |s: &SessionData, m: &str| navigation_key(ctx, &s.name, m);
    let shown = accuracy_rows(&accuracy, sessions, keys);
    if shown.table.rows.is_empty() && shown.outdated.is_empty() {
        return;
    }
    page.section("truth", TITLE);
    page.table(&shown.table);
    if !shown.without.is_empty() {
        page.paragraph(&format!("No truth for: {}.", shown.without.join(", ")));
    }
    if !shown.outdated.is_empty() {
        page.paragraph(&format!(
            "Not shown, evaluated on an earlier run (run `seachange evaluate` and `seachange run` again): {}.",
            shown.outdated.join(", ")
        ));
    }
}

/// For a site with simulated sessions and no evaluation: the section with one line on how to
/// get it.
fn not_evaluated_note(ctx: &StageContext<'_>, page: &mut Page, sessions: &[SessionData]) {
    let ingest = ctx.inputs_of("ingest");
    let simulated: Vec<&str> = sessions
        .iter()
        .filter(|s| {
            ingest
                .iter()
                .find(|(scope, _)| *scope == s.name)
                .and_then(|(_, dir)| ingested_bundle_dir(dir).ok())
                .is_some_and(|b| b.join(TRUTH_DIR).is_dir())
        })
        .map(|s| s.name.as_str())
        .collect();
    if simulated.is_empty() {
        return;
    }
    page.section("truth", TITLE);
    page.paragraph(&format!(
        "Sessions {} are simulated: `seachange evaluate` compares them with their truth (docs/evaluation.md) and writes {NAVIGATION_ACCURACY_FILE}; `seachange run` then shows it here.",
        simulated.join(", ")
    ));
}

/// The cache key of the artifact the report read method `method`'s navigation of `session`
/// from.
fn navigation_key(ctx: &StageContext<'_>, session: &str, method: &str) -> Option<String> {
    let m = NAV_METHODS.iter().find(|m| m.name == method)?;
    let dir = ctx.input_of(m.stage, &m.nav_scope(session)).ok()?;
    Manifest::read(dir).ok().map(|m| m.key)
}

/// What the section shows.
struct Shown {
    table: Table,
    /// Sessions the evaluation found no truth for.
    without: Vec<String>,
    /// `session (method)` evaluated on another artifact than the one the report read, or
    /// sessions the evaluation does not know.
    outdated: Vec<String>,
}

/// One row per session (page order) and method the report has navigation for (method name
/// order) that the evaluation compared on the same artifact (`key` gives the report's).
fn accuracy_rows(
    accuracy: &NavigationAccuracy,
    sessions: &[SessionData],
    key: impl Fn(&SessionData, &str) -> Option<String>,
) -> Shown {
    let mut shown = Shown {
        table: Table::new(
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
        ),
        without: Vec::new(),
        outdated: Vec::new(),
    };
    for s in sessions {
        let Some(ev) = accuracy.session(&s.name) else {
            shown.outdated.push(s.name.clone());
            continue;
        };
        if ev.skipped.is_some() {
            shown.without.push(s.name.clone());
            continue;
        }
        for method in s.nav.keys() {
            let Some(m) = ev.methods.iter().find(|m| m.method == *method) else {
                continue;
            };
            if key(s, method).as_deref() != Some(m.navigation_key.as_str()) {
                shown.outdated.push(format!("{} ({method})", s.name));
                continue;
            }
            shown.table.row(vec![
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
    shown
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation_accuracy::{MethodAccuracy, SessionAccuracy};
    use seachange_core::navtable::NavTable;

    fn method(name: &str, key: &str, rms: f64) -> MethodAccuracy {
        MethodAccuracy {
            method: name.into(),
            navigation_key: key.into(),
            horizontal_rms_m: rms,
            horizontal_rms_offset_removed_m: 0.0771,
            depth_rms_bias_removed_m: 0.00612,
            heading_rms_deg: 0.168,
            horizontal_nees_mean: f64::NAN,
        }
    }

    fn session(name: &str, methods: &[&'static str]) -> SessionData {
        let mut s = SessionData::empty(name, String::new());
        for m in methods {
            s.nav.insert(m, NavTable::default());
        }
        s
    }

    #[test]
    fn rows_for_the_same_artifacts_in_method_name_order() {
        let acc = NavigationAccuracy {
            sessions: vec![
                SessionAccuracy {
                    session: "pre".into(),
                    skipped: None,
                    methods: vec![
                        method("dr", "k-dr", 0.8264),
                        method("slam", "k-slam-old", 0.4),
                        method("aided", "k-aided", 0.348),
                    ],
                },
                SessionAccuracy {
                    session: "real".into(),
                    skipped: Some("not simulated".into()),
                    methods: Vec::new(),
                },
            ],
        };
        let sessions = [
            session("pre", &["dr", "aided", "slam", "merged"]),
            session("real", &["dr"]),
            session("new", &["dr"]),
        ];
        let key = |s: &SessionData, m: &str| Some(format!("k-{m}")).filter(|_| s.name == "pre");
        let shown = accuracy_rows(&acc, &sessions, key);
        // aided before dr (name order, as the report's navigation map); slam's evaluation is of
        // another artifact; merged was not compared.
        assert_eq!(
            shown.table.rows,
            vec![
                vec!["pre", "aided", "0.348", "0.077", "0.0061", "0.168", "NaN"],
                vec!["pre", "dr", "0.826", "0.077", "0.0061", "0.168", "NaN"],
            ]
        );
        assert_eq!(shown.without, ["real"]);
        assert_eq!(shown.outdated, ["pre (slam)", "new"]);
    }
}
