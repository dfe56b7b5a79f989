//! The slam tables of one session: submaps (times from the first ping, origin shift of the
//! solve), registration links (the chosen columns) and the links counted by outcome and
//! reason; long tables are cut at `max_table_rows` with a note.

use crate::figures::Builder;
use crate::html::{Page, Table};
use crate::inputs::{CsvTable, display_cell, fmt_num};
use crate::session_data::SessionData;
use seachange_core::layout::{slam_links as sl, slam_submaps as ss};
use std::collections::BTreeMap;

/// Columns of links.csv shown (when present); the rest stay in the CSV.
const LINK_COLUMNS: [&str; 16] = [
    sl::A,
    sl::B,
    sl::ACCEPTED,
    sl::REASON,
    sl::ROUND,
    sl::X_M,
    sl::Y_M,
    sl::Z_M,
    sl::YAW_DEG,
    sl::SIGMA_X_M,
    sl::SIGMA_Y_M,
    sl::SIGMA_Z_M,
    sl::SIGMA_YAW_DEG,
    sl::RESIDUAL_RMS_M,
    sl::OVERLAP_FRACTION,
    sl::SOLVER_WEIGHT,
];
/// Columns of submaps.csv shown (when present).
const SUBMAP_COLUMNS: [&str; 7] = [
    ss::ID,
    ss::FIRST_PING_TIME,
    ss::LAST_PING_TIME,
    ss::PINGS,
    ss::SOUNDINGS,
    ss::END_REASON,
    ss::REGISTRABLE,
];

impl Builder<'_> {
    /// The submaps table, then the links summary and table (a note for each one missing).
    pub(crate) fn csv_tables(&mut self, page: &mut Page, s: &SessionData) {
        for (what, t) in [("Submaps", &s.submaps), ("Registration links", &s.links)] {
            let Some(t) = t else {
                page.not_available(what, "missing from the slam stage");
                continue;
            };
            let t0 = s.t0();
            let tab_rows = self.p.max_table_rows;
            let mut tab = if what == "Submaps" {
                submap_table(t, t0, tab_rows)
            } else {
                column_table(t, &LINK_COLUMNS, tab_rows)
            };
            tab.caption = format!("{what} of {} ({})", s.name, t.rows.len());
            if t.rows.len() > self.p.max_table_rows {
                tab.note = Some(format!(
                    "First {} of {} rows; the full table is the slam artifact's CSV.",
                    self.p.max_table_rows,
                    t.rows.len()
                ));
            }
            if what == "Registration links" {
                page.table(&links_by_outcome(t, &s.name));
            }
            page.table(&tab);
        }
    }
}

/// The links of `links.csv` counted by outcome (accepted / rejected / ?) and reason, sorted.
fn links_by_outcome(t: &CsvTable, session: &str) -> Table {
    let (cacc, creason) = (t.col(sl::ACCEPTED), t.col(sl::REASON));
    let mut by: BTreeMap<(String, String), usize> = BTreeMap::new();
    for r in 0..t.rows.len() {
        let acc = match cacc.and_then(|c| t.bool(r, c)) {
            Some(true) => "accepted",
            Some(false) => "rejected",
            None => "?",
        };
        let reason = creason.and_then(|c| t.text(r, c)).unwrap_or("").to_string();
        *by.entry((acc.to_string(), reason)).or_default() += 1;
    }
    let mut sum = Table::new(
        &format!("Links of {session} by outcome"),
        &["outcome", "reason", "links"],
    );
    for ((a, r), n) in by {
        sum.row(vec![a, r, n.to_string()]);
    }
    sum
}

/// The `wanted` columns present in `t` (all columns when none is), first `max_rows` rows.
fn column_table(t: &CsvTable, wanted: &[&str], max_rows: usize) -> Table {
    let mut cols: Vec<usize> = wanted.iter().filter_map(|w| t.col(w)).collect();
    if cols.is_empty() {
        cols = (0..t.headers.len()).collect();
    }
    let headers: Vec<&str> = cols
        .iter()
        .filter_map(|&c| t.headers.get(c).map(String::as_str))
        .collect();
    let mut tab = Table::new("", &headers);
    for r in 0..t.rows.len().min(max_rows) {
        tab.row(
            cols.iter()
                .map(|&c| t.text(r, c).map(display_cell).unwrap_or_default())
                .collect(),
        );
    }
    let hidden = t.headers.len().saturating_sub(cols.len());
    if hidden > 0 {
        tab.note = Some(format!(
            "{hidden} further column(s) are in {}.",
            t.path
                .file_name()
                .map(|f| f.to_string_lossy().to_string())
                .unwrap_or_default()
        ));
    }
    tab
}

/// Submaps: times relative to the first ping, and the origin shift of the SLAM solve.
fn submap_table(t: &CsvTable, t0: f64, max_rows: usize) -> Table {
    let mut cols: Vec<usize> = SUBMAP_COLUMNS.iter().filter_map(|w| t.col(w)).collect();
    if cols.is_empty() {
        return column_table(t, &[], max_rows);
    }
    cols.sort_unstable();
    let shift: Vec<(&str, Option<usize>, Option<usize>)> = ["north", "east", "down"]
        .iter()
        .map(|a| {
            (
                *a,
                t.col_like(&[], &[a, "before"]),
                t.col_like(&[], &[a, "after"]),
            )
        })
        .filter(|(_, b, a)| b.is_some() && a.is_some())
        .collect();
    let relative = t0.is_finite();
    let mut headers: Vec<String> = cols
        .iter()
        .filter_map(|&c| t.headers.get(c))
        .map(|h| {
            if relative && h.ends_with("_ping_time") {
                format!("{} (s from first ping)", h.trim_end_matches("_ping_time"))
            } else {
                h.clone()
            }
        })
        .collect();
    for (a, _, _) in &shift {
        headers.push(format!("Δ{a} after − before (m)"));
    }
    let hrefs: Vec<&str> = headers.iter().map(String::as_str).collect();
    let mut tab = Table::new("", &hrefs);
    for r in 0..t.rows.len().min(max_rows) {
        let mut row: Vec<String> = cols
            .iter()
            .map(|&c| {
                let is_time = t.headers.get(c).is_some_and(|h| h.ends_with("_ping_time"));
                match (is_time && relative, t.f64(r, c)) {
                    (true, Some(v)) => fmt_num(v - t0),
                    _ => t.text(r, c).map(display_cell).unwrap_or_default(),
                }
            })
            .collect();
        for (_, b, a) in &shift {
            let d = match (b.and_then(|c| t.f64(r, c)), a.and_then(|c| t.f64(r, c))) {
                (Some(b), Some(a)) => fmt_num(a - b),
                _ => String::new(),
            };
            row.push(d);
        }
        tab.row(row);
    }
    tab
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn table(headers: &[&str], rows: &[&[&str]]) -> CsvTable {
        CsvTable {
            path: PathBuf::from("/some/slam/links.csv"),
            headers: headers.iter().map(|h| h.to_string()).collect(),
            rows: rows
                .iter()
                .map(|r| r.iter().map(|c| c.to_string()).collect())
                .collect(),
        }
    }

    #[test]
    fn links_counted_by_outcome_and_reason() {
        let t = table(
            &["a", "b", "accepted", "reason"],
            &[
                &["0", "1", "true", "ok"],
                &["0", "2", "false", "chi2"],
                &["1", "2", "true", "ok"],
                &["1", "3", "", "chi2"],
            ],
        );
        let s = links_by_outcome(&t, "pre");
        assert_eq!(s.caption, "Links of pre by outcome");
        assert_eq!(
            s.rows,
            vec![
                vec!["?".to_string(), "chi2".into(), "1".into()],
                vec!["accepted".to_string(), "ok".into(), "2".into()],
                vec!["rejected".to_string(), "chi2".into(), "1".into()],
            ]
        );
    }

    #[test]
    fn column_table_keeps_wanted_columns_and_counts_the_rest() {
        let t = table(
            &["b", "extra", "a", "x_m"],
            &[&["1", "e", "0", "0.123456"], &["2", "f", "1", "7"]],
        );
        let tab = column_table(&t, &["a", "b", "missing"], 1);
        assert_eq!(tab.headers, ["a", "b"]);
        assert_eq!(tab.rows, vec![vec!["0".to_string(), "1".into()]]);
        assert_eq!(
            tab.note.as_deref(),
            Some("2 further column(s) are in links.csv.")
        );
        // None of the wanted: every column, numbers to 4 significant digits.
        let all = column_table(&t, &["nope"], 5);
        assert_eq!(all.headers.len(), 4);
        assert_eq!(all.rows[0][3], "0.1235");
        assert_eq!(all.note, None);
    }

    #[test]
    fn submap_table_shows_relative_times_and_the_solve_shift() {
        let t = table(
            &[
                "id",
                "first_ping_time",
                "last_ping_time",
                "origin_north_before_m",
                "origin_north_after_m",
            ],
            &[&["0", "1000.5", "1010", "5.978", "5.878"]],
        );
        let tab = submap_table(&t, 1000.0, 10);
        assert_eq!(
            tab.headers,
            [
                "id",
                "first (s from first ping)",
                "last (s from first ping)",
                "Δnorth after − before (m)"
            ]
        );
        assert_eq!(tab.rows[0], ["0", "0.5", "10", "-0.1"]);
        // Without a time origin the times stay absolute.
        let abs = submap_table(&t, f64::INFINITY, 10);
        assert_eq!(abs.headers[1], "first_ping_time");
        assert_eq!(abs.rows[0][2], "1010");
    }
}
