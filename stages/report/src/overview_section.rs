//! The "Overview" section: the site paragraph and the tables of sessions, of soundings and
//! grids per method, and of consistency statistics per method.

use crate::gridview::quantile;
use crate::html::{Page, Table};
use crate::inputs::fmt_num;
use crate::session_data::SessionData;
use seachange_core::navtable::NavTable;
use seachange_core::stage::StageContext;

/// The whole section.
pub(crate) fn overview_section(ctx: &StageContext<'_>, page: &mut Page, sessions: &[SessionData]) {
    page.section("overview", "Overview");
    page.paragraph(&format!(
        "Site {} (origin {:.6}°, {:.6}°; CRS {}), {} session(s). Methods: dr = dead reckoning, aided = navigation filter with absolute aiding, slam = bathymetric SLAM, merged = all sessions in one frame (merge anchors).",
        ctx.site.site.name, ctx.site.site.origin_lat_deg, ctx.site.site.origin_lon_deg, ctx.site.site.crs, sessions.len()
    ));
    page.table(&sessions_table(sessions));
    page.table_or_not_available(
        &soundings_table(sessions),
        "Soundings and grids",
        "no bathymetry grids",
    );
    page.table_or_not_available(
        &consistency_table(sessions),
        "Consistency statistics",
        "no consistency grids",
    );
}

/// One row per session: epoch, pings, duration and track length of its best navigation,
/// submaps, accepted and rejected links, ingest warnings ("–" where unknown).
fn sessions_table(sessions: &[SessionData]) -> Table {
    let mut t = Table::new(
        "Sessions",
        &[
            "session",
            "epoch",
            "pings",
            "duration (s)",
            "track length (m)",
            "submaps",
            "links accepted",
            "links rejected",
            "ingest warnings",
        ],
    );
    for s in sessions {
        let (pings, dur, len) = match s.best_nav() {
            Some(n) => (
                n.len().to_string(),
                fmt_num(
                    n.time_s.last().copied().unwrap_or(f64::NAN)
                        - n.time_s.first().copied().unwrap_or(f64::NAN),
                ),
                fmt_num(track_length_m(n)),
            ),
            None => ("–".into(), "–".into(), "–".into()),
        };
        let (acc, rej) = match &s.links {
            Some(l) => {
                let c = l.col(seachange_core::layout::slam_links::ACCEPTED);
                let acc = (0..l.rows.len())
                    .filter(|&r| c.and_then(|c| l.bool(r, c)) == Some(true))
                    .count();
                (acc.to_string(), (l.rows.len() - acc).to_string())
            }
            None => ("–".into(), "–".into()),
        };
        let iw = s
            .manifests
            .iter()
            .find(|(st, _)| st == "ingest")
            .map(|(_, m)| m.record.warnings.len().to_string())
            .unwrap_or_else(|| "–".into());
        t.row(vec![
            s.name.clone(),
            s.epoch.clone(),
            pings,
            dur,
            len,
            s.submaps
                .as_ref()
                .map(|x| x.rows.len().to_string())
                .unwrap_or_else(|| "–".into()),
            acc,
            rej,
            iw,
        ]);
    }
    t
}

/// One row per session and method with a bathymetry grid.
fn soundings_table(sessions: &[SessionData]) -> Table {
    let mut t = Table::new(
        "Soundings and grids",
        &[
            "session",
            "method",
            "soundings",
            "cells with data",
            "cell (m)",
            "grid (cols × rows)",
            "covered area (m²)",
            "elevation p2 (m)",
            "median (m)",
            "p98 (m)",
        ],
    );
    for s in sessions {
        for (m, g) in &s.bathy {
            let v = g.sorted_finite();
            t.row(vec![
                s.name.clone(),
                m.to_string(),
                s.soundings
                    .get(m)
                    .map(|&n| fmt_num(n))
                    .unwrap_or_else(|| "–".into()),
                v.len().to_string(),
                fmt_num(g.cell_m),
                format!("{} × {}", g.cols, g.rows),
                fmt_num(v.len() as f64 * g.cell_m * g.cell_m),
                format!("{:.3}", quantile(&v, 0.02)),
                format!("{:.3}", quantile(&v, 0.5)),
                format!("{:.3}", quantile(&v, 0.98)),
            ]);
        }
    }
    t
}

/// One row per session and method with a consistency grid.
fn consistency_table(sessions: &[SessionData]) -> Table {
    let mut t = Table::new(
        "Consistency statistics (m)",
        &["session", "method", "cells", "median", "rms", "p95", "max"],
    );
    for s in sessions {
        for (m, g) in &s.consistency {
            let v = g.sorted_finite();
            let [med, rms, p95, max] = consistency_stats(&v);
            t.row(vec![
                s.name.clone(),
                m.to_string(),
                v.len().to_string(),
                fmt_num(med),
                fmt_num(rms),
                fmt_num(p95),
                fmt_num(max),
            ]);
        }
    }
    t
}

/// Horizontal length of a track, m (steps with a NaN position left out).
fn track_length_m(t: &NavTable) -> f64 {
    t.north_m
        .windows(2)
        .zip(t.east_m.windows(2))
        .map(|(n, e)| match (n, e) {
            ([n0, n1], [e0, e1]) => ((n1 - n0).powi(2) + (e1 - e0).powi(2)).sqrt(),
            _ => 0.0,
        })
        .filter(|d| d.is_finite())
        .sum()
}

/// Median, RMS, p95 and max of sorted values (NaN when empty).
fn consistency_stats(v: &[f64]) -> [f64; 4] {
    let rms = if v.is_empty() {
        f64::NAN
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    };
    [
        quantile(v, 0.5),
        rms,
        quantile(v, 0.95),
        v.last().copied().unwrap_or(f64::NAN),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridview::GridView;
    use crate::inputs::CsvTable;

    #[test]
    fn track_length_sums_steps_and_skips_nan() {
        let t = NavTable {
            north_m: vec![0.0, 3.0, f64::NAN, 3.0, 3.0],
            east_m: vec![0.0, 4.0, 4.0, 4.0, 6.0],
            ..NavTable::default()
        };
        assert_eq!(track_length_m(&t), 5.0 + 2.0);
        assert_eq!(track_length_m(&NavTable::default()), 0.0);
    }

    #[test]
    fn consistency_stats_of_sorted_values() {
        let [med, rms, p95, max] = consistency_stats(&[1.0, 1.0, 1.0, 1.0, 3.0]);
        assert_eq!((med, max), (1.0, 3.0));
        assert_eq!(rms, (13.0f64 / 5.0).sqrt());
        assert!((p95 - 2.6).abs() < 1e-12, "{p95}");
        assert!(consistency_stats(&[]).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn sessions_table_counts_links_and_dashes_what_is_unknown() {
        let mut s = SessionData::empty("pre", "e1".into());
        s.nav.insert(
            "slam",
            NavTable {
                time_s: vec![100.0, 101.0, 112.5],
                north_m: vec![0.0, 0.0, 0.0],
                east_m: vec![0.0, 1.0, 3.0],
                ..NavTable::default()
            },
        );
        s.links = Some(CsvTable {
            path: "links.csv".into(),
            headers: vec!["accepted".into()],
            rows: vec![vec!["true".into()], vec!["false".into()], vec!["x".into()]],
        });
        let empty = SessionData::empty("post", String::new());
        let t = sessions_table(&[s, empty]);
        assert_eq!(
            t.rows[0],
            ["pre", "e1", "3", "12.5", "3", "–", "1", "2", "–"]
        );
        assert_eq!(t.rows[1], ["post", "", "–", "–", "–", "–", "–", "–", "–"]);
    }

    #[test]
    fn grid_tables_have_a_row_per_session_and_method() {
        let mut s = SessionData::empty("pre", String::new());
        let g = GridView {
            cols: 2,
            rows: 2,
            west_m: 0.0,
            north_m: 0.0,
            cell_m: 0.5,
            values: vec![-10.0, -11.0, f32::NAN, -12.0],
        };
        s.bathy.insert("dr", g.clone());
        s.soundings.insert("dr", 12.0);
        s.bathy.insert("slam", g.clone());
        s.consistency.insert("slam", g);
        let t = soundings_table(std::slice::from_ref(&s));
        assert_eq!(
            t.rows[0],
            [
                "pre", "dr", "12", "3", "0.5", "2 × 2", "0.75", "-11.960", "-11.000", "-10.040"
            ]
        );
        assert_eq!(t.rows[1][2], "–");
        let c = consistency_table(&[s]);
        assert_eq!(c.rows.len(), 1);
        assert_eq!(c.rows[0][..3], ["pre", "slam", "3"]);
    }
}
