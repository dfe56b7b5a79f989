//! Epochs in the report: the epoch surfaces' between-session consistency beside the sessions'
//! own, the consistency map of every multi-session epoch, and the monitoring series (cumulative
//! volumes with 1-σ bars against time, and small multiples of the consecutive change maps).

use crate::charts::{Legend, Series, XyChart, palette};
use crate::colormap::Colormap;
use crate::figures::{Builder, site_map};
use crate::gridview::GridView;
use crate::html::{Page, Table};
use crate::map::Overlay;
use seachange_core::change_pairs::{SERIES_SCOPE, series_of};
use seachange_core::methods::{MERGED, NAV_METHODS, epoch_grid_scope};
use seachange_core::stage::{Manifest, StageContext};
use serde_json::Value;

fn summary_of(ctx: &StageContext<'_>, stage: &str, scope: &str) -> Value {
    ctx.input_of(stage, scope)
        .ok()
        .and_then(|d| Manifest::read(d).ok())
        .map(|m| Value::Object(m.record.summary.into_iter().collect()))
        .unwrap_or(Value::Null)
}

fn cm(v: &Value) -> String {
    crate::subtle::num(v, 100.0, 1)
}

/// The epoch table and the consistency maps.
fn epoch_surfaces(ctx: &StageContext<'_>, page: &mut Page, b: &mut Builder<'_>) {
    let mut t = Table::new(
        "Epoch surfaces (epochs/<epoch>/): all sessions of an epoch gridded together. Between-session consistency = the worst-case disagreement of two sessions covering a cell (the session-level version of the self-consistency metric, cm); within an epoch nothing changed, so it shows how well the sessions share one frame. The last column is the sessions' own (between-submap) consistency under merged.",
        &[
            "epoch",
            "sessions",
            "cells (merged)",
            "between-session median / p95, dr (cm)",
            "… merged (cm)",
            "sessions' own, merged (cm)",
        ],
    );
    let mut maps = Vec::new();
    for e in ctx.site.epochs() {
        let s = summary_of(ctx, "grid", &epoch_grid_scope(&e));
        let entry = &s["epochs"][&e];
        if entry.is_null() {
            continue;
        }
        let sessions: Vec<String> = ctx
            .site
            .epoch_sessions(&e)
            .iter()
            .map(|s| s.name().to_string())
            .collect();
        let own: Vec<String> = sessions
            .iter()
            .map(|n| {
                let g = summary_of(ctx, "grid", &MERGED.grid_scope(n));
                cm(&g["consistency_m"]["merged"]["median"])
            })
            .collect();
        let c = &entry["between_session_consistency_m"];
        let pair = |m: &str| format!("{} / {}", cm(&c[m]["median"]), cm(&c[m]["p95"]));
        t.row(vec![
            e.clone(),
            sessions.join(", "),
            entry["grid_cells"]["merged"]["occupied"]
                .as_u64()
                .map_or("–".into(), |v| v.to_string()),
            pair("dr"),
            pair("merged"),
            own.join(", "),
        ]);
        if sessions.len() >= 2 {
            maps.push((e.clone(), sessions));
        }
    }
    page.table_or_not_available(&t, "epoch surfaces", "the site has fewer than two sessions");
    for (e, sessions) in maps {
        let Ok(dir) = ctx.input_of("grid", &epoch_grid_scope(&e)) else {
            continue;
        };
        let Ok(g) = GridView::read_geotiff(
            &dir.join(seachange_core::layout::products::consistency_tif("merged")),
            1,
        ) else {
            continue;
        };
        let style = site_map(
            b.p.figure_width_px,
            (g.west_m, g.south_m()),
            format!("Between-session consistency, epoch {e} (merged)"),
            Colormap::Viridis,
            (0.0, 0.1),
            "consistency (m)",
            None,
        );
        b.map_with(page, &format!("epoch_consistency_{e}"), &g, &style, &Overlay::default(), &format!("Worst-case disagreement between the sessions of epoch `{e}` ({}) where two of them cover a cell, after the merge; grey: one session only.", sessions.join(", ")));
    }
}

/// Rows of `changes/series.csv` for one method: (kind, to_epoch, time_s, columns by name).
fn series_rows(text: &str, method: &str) -> Vec<(String, String, f64, Vec<f64>)> {
    let mut lines = text.lines();
    let _header = lines.next();
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            if f.first() != Some(&method) || f.len() < 18 {
                return None;
            }
            let nums: Vec<f64> = f[6..]
                .iter()
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect();
            Some((f[1].to_string(), f[4].to_string(), f[5].parse().ok()?, nums))
        })
        .collect()
}

/// One cumulative series with ±1σ bars (each bar a two-point line).
fn with_bars(label: &str, colour: [u8; 3], pts: &[(f64, f64, f64)]) -> Vec<Series> {
    let mut out = vec![Series::line(
        Some(label),
        colour,
        pts.iter().map(|&(x, y, _)| (x, y)).collect(),
    )];
    for &(x, y, s) in pts {
        out.push(Series::line(None, colour, vec![(x, y - s), (x, y + s)]));
    }
    out
}

/// The cumulative-volume chart and table of `method`.
fn series_chart(page: &mut Page, b: &mut Builder<'_>, text: &str, method: &str) {
    let rows = series_rows(text, method);
    let cumulative: Vec<_> = rows.iter().filter(|r| r.0 != "direct").collect();
    let Some(t0) = cumulative.first().map(|r| r.2) else {
        return;
    };
    let day = |t: f64| (t - t0) / 86_400.0;
    // Columns after the first six: pair lowering, σ, raising, σ, net, σ, then cumulative.
    let pick = |k: usize| -> Vec<(f64, f64, f64)> {
        cumulative
            .iter()
            .map(|r| (day(r.2), r.3[k], r.3[k + 1]))
            .collect()
    };
    let mut series = with_bars("cumulative lowering", palette::BLUE, &pick(6));
    series.extend(with_bars(
        "cumulative raising",
        palette::VERMILLION,
        &pick(8),
    ));
    series.extend(with_bars("cumulative net", palette::BLACK, &pick(10)));
    let chart = XyChart {
        title: format!("Cumulative change since the first epoch ({method})"),
        x_label: "days since the first epoch".into(),
        y_label: "volume (m³)".into(),
        log_y: false,
        equal_aspect: false,
        aspect: 0.5,
        series,
        legend: Legend::UpperLeft,
    };
    b.chart(page, &format!("series_{method}"), &chart, "cumulative volumes", "Region volumes (cells significant at any scale) summed over the consecutive epoch pairs; bars ±1σ (pairs combined in quadrature, docs/change.md). Lowering and raising are gross sums: a pit dug and backfilled counts in both.");
    let mut t = Table::new(
        &format!(
            "Monitoring series ({method}): each consecutive pair and the cumulative volumes (m³ ± 1σ); `direct` compares the first epoch with the last in one step"
        ),
        &[
            "kind",
            "epoch",
            "lowering",
            "raising",
            "net",
            "cumulative lowering",
            "cumulative raising",
            "cumulative net",
        ],
    );
    let pm = |v: &[f64], k: usize| format!("{:.3} ± {:.3}", v[k], v[k + 1]);
    for r in &rows {
        t.row(vec![
            r.0.clone(),
            r.1.clone(),
            pm(&r.3, 0),
            pm(&r.3, 2),
            pm(&r.3, 4),
            pm(&r.3, 6),
            pm(&r.3, 8),
            pm(&r.3, 10),
        ]);
    }
    page.table(&t);
}

/// Small multiples: the merged change map of every consecutive epoch pair, one colour scale.
fn small_multiples(ctx: &StageContext<'_>, page: &mut Page, b: &mut Builder<'_>) {
    let epochs = ctx.site.epochs();
    let pairs = series_of(&ctx.site.changes, &epochs);
    let views: Vec<(String, GridView, Option<GridView>)> = pairs
        .iter()
        .take(epochs.len().saturating_sub(1))
        .filter_map(|p| {
            let dir = ctx.input_of("change", &p.scope()).ok()?;
            let path = dir.join(seachange_core::layout::products::difference_tif("merged"));
            Some((
                p.scope(),
                GridView::read_geotiff(&path, 1).ok()?,
                GridView::read_geotiff(&path, 3).ok(),
            ))
        })
        .collect();
    let r = crate::changes::shared_change_range_m(views.iter().map(|(_, g, _)| g));
    page.begin_row();
    for (scope, g, class) in &views {
        let style = site_map(
            b.p.figure_width_px / 2,
            (g.west_m, g.south_m()),
            scope.replace("__", " → "),
            Colormap::RdBu,
            (-r, r),
            "Δ (m)",
            None,
        );
        let overlay = Overlay {
            shade_source: None,
            outline: class.as_ref(),
        };
        b.map_with(
            page,
            &format!("series_map_{scope}"),
            g,
            &style,
            &overlay,
            &format!(
                "{} (merged), ±{r:.2} m shared by all panels; outlines: significant change.",
                scope.replace("__", " → ")
            ),
        );
    }
    page.end_row();
}

/// The whole section (nothing on a single-session site).
pub(crate) fn epochs_section(ctx: &StageContext<'_>, page: &mut Page, b: &mut Builder<'_>) {
    let epochs = ctx.site.epochs();
    if epochs
        .iter()
        .all(|e| ctx.input_of("grid", &epoch_grid_scope(e)).is_err())
    {
        return;
    }
    page.section("epochs", "Epochs");
    page.paragraph("An epoch is every session with one `epoch` label (e.g. all pre-excavation dives). After the merge its sessions share one frame and are gridded together; [[changes]] with `from_epoch`/`to_epoch` difference epoch surfaces, and `[change] series = true` compares every consecutive epoch pair (epochs in order of their first pings).");
    epoch_surfaces(ctx, page, b);
    let Some(text) = ctx.input_of("change", SERIES_SCOPE).ok().and_then(|d| {
        std::fs::read_to_string(d.join(seachange_core::layout::products::SERIES_CSV)).ok()
    }) else {
        return;
    };
    page.subsection("Monitoring series");
    for m in NAV_METHODS.iter().filter(|m| m.site_wide) {
        series_chart(page, b, &text, m.name);
    }
    small_multiples(ctx, page, b);
}
