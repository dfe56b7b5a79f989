//! Subtle change in the report: the minimum-detectable-change map of one scale with the
//! significant change outlined, and the multi-scale test table (thresholds, calibration, the
//! MDC's own injection check) with the region-based volumes, from `mdc_<method>.tif` and
//! `budget_<method>.json`.

use crate::colormap::Colormap;
use crate::figures::{Builder, site_map};
use crate::gridview::GridView;
use crate::html::{Page, Table};
use crate::map::Overlay;
use std::path::Path;

/// The MDC band shown: the block scale nearest 1 m (band 1 is the cell scale).
fn band_near_one_metre(scales: &[serde_json::Value]) -> Option<(usize, f64)> {
    scales
        .iter()
        .enumerate()
        .filter_map(|(k, t)| t["scale_m"].as_f64().map(|s| (k + 2, s)))
        .min_by(|a, b| (a.1.ln().abs()).total_cmp(&b.1.ln().abs()))
}

fn read_budget(dir: &Path, method: &str) -> Option<serde_json::Value> {
    let text =
        std::fs::read_to_string(dir.join(seachange_core::layout::products::budget_json(method)))
            .ok()?;
    serde_json::from_str(&text).ok()
}

/// The MDC map of `method` at the scale nearest 1 m.
pub(crate) fn mdc_map(b: &mut Builder<'_>, page: &mut Page, dir: &Path, method: &str, slug: &str) {
    let Some(budget) = read_budget(dir, method) else {
        return;
    };
    let scales = budget["multiscale"].as_array().cloned().unwrap_or_default();
    let (band, scale) = band_near_one_metre(&scales).unwrap_or((1, f64::NAN));
    let Ok(g) = GridView::read_geotiff(
        &dir.join(seachange_core::layout::products::mdc_tif(method)),
        band,
    ) else {
        return;
    };
    let sorted = g.sorted_finite();
    let Some(&p95) = sorted.get(sorted.len().saturating_sub(1) * 95 / 100) else {
        return;
    };
    let class = GridView::read_geotiff(
        &dir.join(seachange_core::layout::products::difference_tif(method)),
        3,
    )
    .ok();
    let what = if scale.is_finite() {
        format!("{scale:.2} m blocks")
    } else {
        "cells".to_string()
    };
    let style = site_map(
        b.p.figure_width_px,
        (g.west_m, g.south_m()),
        format!("Minimum detectable change, {what} ({method})"),
        Colormap::Viridis,
        (0.0, p95.max(1e-3)),
        "MDC (m)",
        None,
    );
    let overlay = Overlay {
        shade_source: None,
        outline: class.as_ref(),
    };
    b.map_with(page, &format!("mdc_{slug}_{method}"), &g, &style, &overlay, &format!("The smallest mean change over a block ({what}) centred on each cell that the block test would detect with probability `mdc_power`; other scales are bands of mdc_{method}.tif. Black outlines: change found at any scale."));
}

/// A JSON number scaled and formatted with `digits` decimals, `–` when missing or not finite.
pub(crate) fn num(v: &serde_json::Value, scale: f64, digits: usize) -> String {
    v.as_f64()
        .filter(|x| x.is_finite())
        .map_or_else(|| "–".into(), |x| format!("{:.*}", digits, scale * x))
}

/// The multi-scale table and region volumes of every method.
pub(crate) fn multiscale_tables(page: &mut Page, dir: &Path, methods: &[&str]) {
    let mut t = Table::new(
        "Multi-scale significance: block tests with a spatially correlated σ (family-wise false-alarm rate `multiscale_alpha` over all blocks, Bonferroni), and each scale's MDC checked by injection on its stable blocks",
        &[
            "method",
            "scale (m)",
            "blocks",
            "z",
            "calibration k",
            "significant blocks",
            "cells flagged",
            "median MDC (cm)",
            "detected at MDC %",
            "at MDC/2 % (Gaussian)",
        ],
    );
    let mut v = Table::new(
        "Region-based volumes: Δ summed over the change found at any scale (grown by half a coherence window), beside the per-cell-thresholded ones (±1σ, m³)",
        &[
            "method",
            "lowering, regions",
            "raising, regions",
            "lowering, per-cell",
            "raising, per-cell",
        ],
    );
    for m in methods {
        let Some(budget) = read_budget(dir, m) else {
            continue;
        };
        for s in budget["multiscale"].as_array().into_iter().flatten() {
            t.row(vec![
                m.to_string(),
                num(&s["scale_m"], 1.0, 2),
                num(&s["blocks"], 1.0, 0),
                num(&s["z_threshold"], 1.0, 2),
                num(&s["calibration"], 1.0, 2),
                num(&s["significant_blocks"], 1.0, 0),
                num(&s["flagged_cells"], 1.0, 0),
                num(&s["mdc_median_m"], 100.0, 2),
                num(&s["detected_at_mdc"], 100.0, 1),
                format!(
                    "{} ({})",
                    num(&s["detected_at_half_mdc"], 100.0, 1),
                    num(&s["expected_at_half_mdc"], 100.0, 1)
                ),
            ]);
        }
        let pm = |which: &str, part: &str| {
            let p = &budget[which][part];
            format!(
                "{} ± {}",
                num(&p["volume_m3"], 1.0, 3),
                num(&p["volume_sigma_m3"], 1.0, 3)
            )
        };
        v.row(vec![
            m.to_string(),
            pm("regions", "lowering"),
            pm("regions", "raising"),
            pm("thresholded", "lowering"),
            pm("thresholded", "raising"),
        ]);
    }
    page.table(&t);
    page.table(&v);
}
