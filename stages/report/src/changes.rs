//! The report's "Changes" section: one subsection per `[[changes]]` pair with the methods'
//! change maps at one diverging colour scale over a hillshade of `from` (significant change
//! outlined), the probability map, the elevation-change distributions of all methods on one
//! figure, the statistics and budget tables, the minimum-detectable-change map and multi-scale
//! tables (crate::subtle), the merge's depth-bias table and the environmental error budget.

use crate::charts::{Legend, Series, XyChart, palette};
use crate::colormap::Colormap;
use crate::figures::{Builder, site_map};
use crate::gridview::{GridView, quantile};
use crate::hillshade::Sun;
use crate::html::{Page, Table};
use crate::inputs::{CsvTable, fmt_num};
use crate::map::Overlay;
use seachange_core::change_pairs::{ChangePair, PairKind};
use seachange_core::config::Session;
use seachange_core::methods::NAV_METHODS;
use seachange_core::methods::epoch_grid_scope;
use seachange_core::stage::{Manifest, SITE_SCOPE, StageContext};
use std::path::Path;

fn colour(i: usize) -> [u8; 3] {
    [
        palette::BLUE,
        palette::VERMILLION,
        palette::GREEN,
        palette::PURPLE,
    ][i % 4]
}

fn cm(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{:.2}", 100.0 * x))
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{:.2}", 100.0 * x))
}

/// Statistics and budget tables from statistics.csv (with the `interpolated_cells` column
/// when the change stage was allowed gap-filled cells).
fn tables(page: &mut Page, stats: &CsvTable) {
    let filled = stats.col("interpolated_cells");
    let mut headers = vec![
        "method",
        "alignment shift N/E/D",
        "compared cells",
        "flagged %",
        "|Δ| median",
        "|Δ| p95",
        "NMAD",
        "σ_Δ median",
        "beyond 1.96σ %",
        "model only %",
        "within IHO TVU %",
    ];
    if filled.is_some() {
        headers.insert(3, "of which interpolated");
    }
    let mut t = Table::new(
        "Stable ground (cells not flagged) and detection, per method (cm unless noted)",
        &headers,
    );
    let mut bt = Table::new(
        "Budget of significant change (patches grown by half a coherence window; ±1σ)",
        &["method", "lowering (m³)", "raising (m³)", "net (m³)"],
    );
    for r in 0..stats.rows.len() {
        let f = |k: &str| stats.col(k).and_then(|c| stats.f64(r, c));
        let m = stats
            .col("method")
            .and_then(|c| stats.text(r, c))
            .unwrap_or("?")
            .to_string();
        let mut row = vec![
            m.clone(),
            format!(
                "{} / {} / {} ({})",
                cm(f("shift_north_m")),
                cm(f("shift_east_m")),
                cm(f("shift_down_m")),
                stats
                    .col("alignment")
                    .and_then(|c| stats.text(r, c))
                    .unwrap_or("")
            ),
            f("compared_cells").map_or("–".into(), |v| format!("{v:.0}")),
            pct(f("flagged_fraction")),
            cm(f("stable_abs_median_m")),
            cm(f("stable_abs_p95_m")),
            cm(f("stable_nmad_m")),
            cm(f("stable_sigma_median_m")),
            pct(f("beyond_1_96_sigma")),
            pct(f("beyond_1_96_sigma_model")),
            pct(f("within_tvu")),
        ];
        if let Some(c) = filled {
            let n = stats.f64(r, c).map_or("–".into(), |v| format!("{v:.0}"));
            row.insert(3, n);
        }
        t.row(row);
        let pm = |v: &str, s: &str| match (f(v), f(s)) {
            (Some(a), Some(b)) => format!("{} ± {}", fmt_num(a), fmt_num(b)),
            _ => "–".into(),
        };
        bt.row(vec![
            m,
            pm("lowering_m3", "lowering_sigma_m3"),
            pm("raising_m3", "raising_sigma_m3"),
            pm("net_m3", "net_sigma_m3"),
        ]);
    }
    page.table(&t);
    page.table(&bt);
}

/// Areal elevation-change distributions of every method, one line each.
fn histogram_chart(
    b: &mut Builder<'_>,
    page: &mut Page,
    dir: &Path,
    methods: &[&str],
    stem: &str,
    pair: &str,
) {
    let mut series = Vec::new();
    for (i, m) in methods.iter().enumerate() {
        let Ok(h) = CsvTable::read(&dir.join(seachange_core::layout::products::histogram_csv(m)))
        else {
            continue;
        };
        let (Some(lo), Some(hi), Some(a)) = (
            h.col("bin_low_m"),
            h.col("bin_high_m"),
            h.col("area_raw_m2"),
        ) else {
            continue;
        };
        let pts: Vec<(f64, f64)> = (0..h.rows.len())
            .filter_map(|r| Some((50.0 * (h.f64(r, lo)? + h.f64(r, hi)?), h.f64(r, a)?)))
            .filter(|(x, y)| *y > 0.0 && x.abs() <= 60.0)
            .collect();
        series.push(Series::line(Some(m), colour(i), pts));
    }
    if series.is_empty() {
        page.not_available("elevation-change distribution", "no histogram files");
        return;
    }
    let chart = XyChart {
        title: format!("Elevation-change distribution, {pair}"),
        x_label: "elevation change to − from (cm; + = raising)".into(),
        y_label: "area (m²)".into(),
        log_y: true,
        equal_aspect: false,
        aspect: 0.5,
        series,
        legend: Legend::UpperRight,
    };
    b.chart(page, stem, &chart, "elevation-change distribution", "Areal distribution of Δ over all compared cells, per method (log scale; ±60 cm shown). Navigation artifacts widen the central peak and add shoulders; real change sits in the tails.");
}

pub(crate) fn depth_bias_table(page: &mut Page, ctx: &StageContext<'_>) {
    use seachange_core::layout::merge_anchors as an;
    let Ok(dir) = ctx.input_of("merge", SITE_SCOPE) else {
        return;
    };
    let Ok(a) = CsvTable::read(&dir.join(an::FILE)) else {
        return;
    };
    let mut t = Table::new(
        "Merge anchors: per-session offset, depth bias and heading in the common frame (±1σ absolute)",
        &[
            "session",
            "north (m)",
            "east (m)",
            "depth bias (cm)",
            "heading (°)",
        ],
    );
    for r in 0..a.rows.len() {
        let f = |k: &str| a.col(k).and_then(|c| a.f64(r, c));
        let pm = |v: &str, s: &str, k: f64| match (f(v), f(s)) {
            (Some(x), Some(y)) => format!("{} ± {}", fmt_num(k * x), fmt_num(k * y)),
            _ => "–".into(),
        };
        t.row(vec![
            a.col(an::SESSION)
                .and_then(|c| a.text(r, c))
                .unwrap_or("?")
                .to_string(),
            pm(an::NORTH_M, an::SIGMA_NORTH_M, 1.0),
            pm(an::EAST_M, an::SIGMA_EAST_M, 1.0),
            pm(an::DOWN_M, an::SIGMA_DOWN_M, 100.0),
            pm(an::HEADING_DEG, an::SIGMA_HEADING_DEG, 1.0),
        ]);
    }
    page.table(&t);
}

fn environment_table(page: &mut Page, dir: &Path, scope: &str) {
    let Ok(m) = Manifest::read(dir) else { return };
    let env = &m.record.summary.get("changes").cloned().unwrap_or_default()[scope]["environment"];
    let mut t = Table::new(
        "Environmental error budget (cm): the corrections' range over each dive (what an uncorrected survey would carry) and the residual assumed within a session",
        &[
            "session",
            "tide range",
            "barometric range",
            "water-column (density) range",
        ],
    );
    if let Some(o) = env["sessions"].as_object() {
        for (s, v) in o {
            t.row(vec![
                s.clone(),
                cm(v["tide_range_m"].as_f64()),
                cm(v["barometric_range_m"].as_f64()),
                cm(v["density_range_m"].as_f64()),
            ]);
        }
    }
    page.table(&t);
    page.paragraph(&format!(
        "Residuals assumed in σ_Δ: tide {} cm, barometer {} hPa (≈ {} cm) per session; constant offsets are removed by the vertical alignment (rigid methods) or the merge's depth bias (merged).",
        cm(env["tide_residual_m"].as_f64()),
        env["barometer_residual_hpa"].as_f64().map_or("–".into(), |v| format!("{v:.2}")),
        cm(env["barometer_residual_hpa"].as_f64().map(|v| 0.01 * v)),
    ));
}

fn from_surface(ctx: &StageContext<'_>, pair: &ChangePair, method: &str) -> Option<GridView> {
    let m = NAV_METHODS.iter().find(|x| x.name == method)?;
    let scope = match pair.kind {
        PairKind::Sessions => m.grid_scope(pair.from()),
        PairKind::Epochs => epoch_grid_scope(pair.from()),
    };
    let dir = ctx.input_of("grid", &scope).ok()?;
    GridView::read_geotiff(
        &dir.join(seachange_core::layout::products::bathymetry_tif(method)),
        1,
    )
    .ok()
}

/// Vehicle occupancy of both sessions (log-scaled seconds) with `method`'s significant change
/// outlined (the dissertation's Fig. 36).
fn occupancy_map(b: &mut Builder<'_>, page: &mut Page, dir: &Path, method: &str, slug: &str) {
    let path = dir.join(seachange_core::layout::products::occupancy_tif(method));
    let (Ok(mut g), Ok(to)) = (
        GridView::read_geotiff(&path, 1),
        GridView::read_geotiff(&path, 2),
    ) else {
        return;
    };
    for (v, w) in g.values.iter_mut().zip(&to.values) {
        let s = *v + *w;
        *v = if s > 0.0 { s.log10() } else { f32::NAN };
    }
    let top = g
        .sorted_finite()
        .last()
        .copied()
        .unwrap_or(1.0)
        .max(0.5)
        .ceil();
    let class = GridView::read_geotiff(
        &dir.join(seachange_core::layout::products::difference_tif(method)),
        3,
    )
    .ok();
    let style = site_map(
        b.p.figure_width_px,
        (g.west_m, g.south_m()),
        format!("Vehicle occupancy near the seabed ({method})"),
        Colormap::Viridis,
        (-0.5, top),
        "log10 time over the cell (s)",
        None,
    );
    let overlay = Overlay {
        shade_source: None,
        outline: class.as_ref(),
    };
    b.map_with(page, &format!("occupancy_{slug}_{method}"), &g, &style, &overlay, "Time the vehicle of both sessions spent over each cell within `occupancy_max_altitude_m` of the seabed (footprint radius `occupancy_radius_m`), log scale; grey: never. Black outlines: significant change — change under long hovering may be thruster wash rather than excavation.");
}

/// The ± colour range shared by several change maps: the 99th percentile of |Δ| over all of
/// them, within [0.02, 2] m.
pub(crate) fn shared_change_range_m<'a>(grids: impl Iterator<Item = &'a GridView>) -> f64 {
    let mut abs: Vec<f64> = grids
        .flat_map(|g| g.sorted_finite())
        .map(f64::abs)
        .collect();
    abs.sort_by(f64::total_cmp);
    quantile(&abs, 0.99).clamp(0.02, 2.0)
}

/// The whole section (nothing when the config has no `[[changes]]`).
pub(crate) fn changes_section(ctx: &StageContext<'_>, page: &mut Page, b: &mut Builder<'_>) {
    if ctx.site.changes.is_empty() {
        return;
    }
    page.section("changes", "Changes");
    page.paragraph("Δ = elevation(to) − elevation(from); blue = lowering (excavation, scour), red = raising (spoil, deposit). dr, aided and slam maps are first aligned rigidly (3-D translation) on stable ground, so they show each navigation's internal artifacts; merged is used as merged. σ_Δ is the relative uncertainty of the two maps (docs/change.md); significant change (posterior ≥ confidence after the spatial-coherence filter and the minimum area) is outlined in black.");
    for pair in &ctx.site.changes {
        pair_subsection(ctx, page, b, pair);
    }
}

/// The subsection of one change pair.
fn pair_subsection(
    ctx: &StageContext<'_>,
    page: &mut Page,
    b: &mut Builder<'_>,
    pair: &ChangePair,
) {
    let scope = pair.scope();
    page.subsection(&pair_title(&ctx.site.sessions, pair));
    let Ok(dir) = ctx.input_of("change", &scope) else {
        page.not_available(&scope, "the change stage did not run for this pair");
        return;
    };
    let methods = difference_methods(dir);
    let views = difference_views(dir, &methods);
    let slug = crate::session_data::slug(&scope);
    page.begin_row();
    change_maps(ctx, page, b, pair, &views, &slug);
    page.end_row();
    page.begin_row();
    if let Some(m) = methods.last() {
        probability_map(b, page, dir, m, &slug);
    }
    if let Some(m) = methods.last() {
        occupancy_map(b, page, dir, m, &slug);
        crate::subtle::mdc_map(b, page, dir, m, &slug);
    }
    page.end_row();
    histogram_chart(b, page, dir, &methods, &format!("histogram_{slug}"), &scope);
    match CsvTable::read(&dir.join(seachange_core::layout::products::STATISTICS_CSV)) {
        Ok(stats) => tables(page, &stats),
        Err(e) => {
            page.not_available("statistics", &e.to_string());
        }
    }
    crate::subtle::multiscale_tables(page, dir, &methods);
    depth_bias_table(page, ctx);
    environment_table(page, dir, &scope);
}

/// "from → to" for a session pair; "epoch a → epoch b (sessions → sessions)" for epochs.
fn pair_title(sessions: &[Session], pair: &ChangePair) -> String {
    match pair.kind {
        PairKind::Sessions => format!("{} → {}", pair.from(), pair.to()),
        PairKind::Epochs => {
            let [f, t] = pair
                .sides(sessions)
                .map(|v| v.iter().map(|s| s.name()).collect::<Vec<_>>().join(", "));
            format!("epoch {} → epoch {} ({f} → {t})", pair.from(), pair.to())
        }
    }
}

/// The methods (in NAV_METHODS order) with a `difference_<m>.tif` in the change folder.
fn difference_methods(dir: &Path) -> Vec<&'static str> {
    NAV_METHODS
        .iter()
        .map(|m| m.name)
        .filter(|m| {
            dir.join(seachange_core::layout::products::difference_tif(m))
                .is_file()
        })
        .collect()
}

/// Per method: the change (band 1) and, when readable, the significance class (band 3);
/// methods whose band 1 cannot be read are left out.
fn difference_views(
    dir: &Path,
    methods: &[&'static str],
) -> Vec<(&'static str, GridView, Option<GridView>)> {
    methods
        .iter()
        .filter_map(|m| {
            let p = dir.join(seachange_core::layout::products::difference_tif(m));
            Some((
                *m,
                GridView::read_geotiff(&p, 1).ok()?,
                GridView::read_geotiff(&p, 3).ok(),
            ))
        })
        .collect()
}

/// One change map per method on the pair's shared ± range, over a hillshade of `from`.
fn change_maps(
    ctx: &StageContext<'_>,
    page: &mut Page,
    b: &mut Builder<'_>,
    pair: &ChangePair,
    views: &[(&str, GridView, Option<GridView>)],
    slug: &str,
) {
    let r = shared_change_range_m(views.iter().map(|(_, g, _)| g));
    for (m, g, class) in views {
        let shade = from_surface(ctx, pair, m);
        let style = site_map(
            b.p.figure_width_px,
            (g.west_m, g.south_m()),
            format!("Change {} → {} ({m})", pair.from(), pair.to()),
            Colormap::RdBu,
            (-r, r),
            "elevation change (m)",
            Some(Sun::default()),
        );
        let overlay = Overlay {
            shade_source: shade.as_ref(),
            outline: class.as_ref(),
        };
        b.map_with(page, &format!("change_{slug}_{m}"), g, &style, &overlay, &format!("Δ under {m} navigation, ±{r:.2} m colour scale shared by all methods of this pair, over a hillshade of `{}`; black outlines: significant change.", pair.from()));
    }
}

/// The posterior probability of real change of method `m` (band 4), when readable.
fn probability_map(b: &mut Builder<'_>, page: &mut Page, dir: &Path, m: &str, slug: &str) {
    let Ok(prob) = GridView::read_geotiff(
        &dir.join(seachange_core::layout::products::difference_tif(m)),
        4,
    ) else {
        return;
    };
    let style = site_map(
        b.p.figure_width_px,
        (prob.west_m, prob.south_m()),
        format!("Probability of real change ({m})"),
        Colormap::Cividis,
        (0.0, 1.0),
        "posterior probability",
        None,
    );
    b.map_with(
        page,
        &format!("probability_{slug}_{m}"),
        &prob,
        &style,
        &Overlay::default(),
        "Posterior probability of real change after the Bayesian spatial-coherence update.",
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::config::{ConfigDoc, SiteConfig};

    const CONFIG: &str = r#"
[site]
name = "s"
origin_lat_deg = 27.5
origin_lon_deg = -93.4
crs = "EPSG:32615"

[[sessions]]
name = "a"
path = "b/a"
epoch = "e1"

[[sessions]]
name = "b"
path = "b/b"
epoch = "e1"

[[sessions]]
name = "c"
path = "b/c"
epoch = "e2"

[[changes]]
from = "a"
to = "c"

[[changes]]
from_epoch = "e1"
to_epoch = "e2"

[output]
dir = "out"
"#;

    #[test]
    fn pairs_are_titled_by_sessions_or_by_epochs_with_their_sessions() {
        let d = tempfile::tempdir().unwrap();
        let doc = ConfigDoc::from_text(&d.path().join("c.toml"), CONFIG);
        let site = SiteConfig::from_doc(&doc).unwrap();
        assert_eq!(pair_title(&site.sessions, &site.changes[0]), "a → c");
        assert_eq!(
            pair_title(&site.sessions, &site.changes[1]),
            "epoch e1 → epoch e2 (a, b → c)"
        );
    }

    #[test]
    fn difference_files_by_method_in_method_order() {
        let d = tempfile::tempdir().unwrap();
        for m in ["slam", "dr"] {
            std::fs::write(d.path().join(format!("difference_{m}.tif")), b"not a tiff").unwrap();
        }
        std::fs::write(d.path().join("difference_other.tif"), b"").unwrap();
        let methods = difference_methods(d.path());
        assert_eq!(methods, ["dr", "slam"]);
        // Unreadable rasters give no view (and no error).
        assert!(difference_views(d.path(), &methods).is_empty());
    }
}
