//! The report's **Merge** section: the anchors (offset, depth bias and heading of every
//! session in the common frame), the shared LBL beacons, the session-pair links, per session
//! pair a plan view of the accepted and rejected inter-session submap links, and the merged
//! navigation's relative uncertainty over the site (the dissertation's Fig. 39). Everything is
//! read from the merge stage's artifact (`anchors.csv`, `beacons.csv`, `links.csv`,
//! `submap_links.csv`, `navigation_merged.csv` per session) and slam's `submaps.csv`.

use crate::charts::{Legend, Series, XyChart, palette};
use crate::colormap::Rgb;
use crate::figures::Builder;
use crate::html::{Page, Table};
use crate::inputs::{CsvTable, fmt_num};
use seachange_core::layout::{merge_beacons as mb, merge_links as ml};
use seachange_core::layout::{merge_submap_links as msl, slam_submaps as ss};
use seachange_core::methods::MERGED;
use seachange_core::navtable::NavTable;
use seachange_core::stage::{SITE_SCOPE, StageContext};
use std::collections::BTreeMap;
use std::path::Path;

/// Classes of the relative-σ map: upper bounds (cm) and colours (light to dark).
const SIGMA_CLASSES_CM: [(f64, Rgb); 5] = [
    (1.0, [0xFD, 0xE7, 0x25]),
    (2.0, [0x5E, 0xC9, 0x62]),
    (5.0, [0x21, 0x91, 0x8C]),
    (10.0, [0x3B, 0x52, 0x8B]),
    (f64::INFINITY, [0x44, 0x01, 0x54]),
];
/// Track points drawn per session (every k-th ping).
const TRACK_POINTS: usize = 1500;
/// Light grey for context tracks.
const TRACK_GREY: Rgb = [0xB0, 0xB0, 0xB0];

/// The merge section (nothing without a merge).
pub(crate) fn merge_section(ctx: &StageContext<'_>, page: &mut Page, b: &mut Builder<'_>) {
    let Ok(dir) = ctx.input_of("merge", SITE_SCOPE) else {
        return;
    };
    page.section("merge", "Merge");
    page.paragraph("All sessions in one frame (docs/merge.md): each session's map registered to the others with changed ground masked, one anchor per session, then the non-rigid solve over every session's submaps. The anchors' σ is absolute (the sessions' USBL and depth biases average in the common frame); what change detection needs is the relative placement, shown by the links and the relative-σ map.");
    crate::changes::depth_bias_table(page, ctx);
    beacon_table(page, dir);
    pair_link_table(page, dir);
    let names: Vec<String> = ctx
        .site
        .sessions
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    let navs: BTreeMap<String, NavTable> = names
        .iter()
        .filter_map(|n| {
            let nav = NavTable::read_csv(&dir.join(MERGED.nav_file_in_artifact(n))).ok()?;
            Some((n.clone(), nav))
        })
        .collect();
    link_maps(ctx, page, b, dir, &navs);
    sigma_map(page, b, &navs);
}

fn beacon_table(page: &mut Page, dir: &Path) {
    let Ok(t) = CsvTable::read(&dir.join(mb::FILE)) else {
        return;
    };
    let mut out = Table::new(
        "Shared LBL beacons: one unknown per beacon, tied to every session that ranged it by the session's estimate relative to its own map; residual = that estimate minus the solved beacon (session frame), χ² against its relative covariance (3 dof; rejected above 16.27).",
        &[
            "beacon",
            "session",
            "status",
            "residual N / E / D (cm)",
            "χ²",
        ],
    );
    for r in 0..t.rows.len() {
        let text = |k: &str| t.col(k).and_then(|c| t.text(r, c)).unwrap_or("?");
        let cm = |k: &str| {
            t.col(k)
                .and_then(|c| t.f64(r, c))
                .map_or("–".into(), |v| fmt_num(100.0 * v))
        };
        out.row(vec![
            text(mb::ID).to_string(),
            text(mb::SESSION).to_string(),
            text(mb::STATUS).to_string(),
            format!(
                "{} / {} / {}",
                cm(mb::RESIDUAL_NORTH_M),
                cm(mb::RESIDUAL_EAST_M),
                cm(mb::RESIDUAL_DOWN_M)
            ),
            t.col(mb::CHI2)
                .and_then(|c| t.f64(r, c))
                .map_or("–".into(), fmt_num),
        ]);
    }
    page.table(&out);
}

fn pair_link_table(page: &mut Page, dir: &Path) {
    let Ok(t) = CsvTable::read(&dir.join(ml::FILE)) else {
        return;
    };
    let mut out = Table::new(
        "Session-pair links (rigid): a_from_b offset ±1σ, ground kept out as changed, χ² after the joint solve.",
        &[
            "pair",
            "status",
            "reason",
            "offset N / E (m)",
            "σ N / E (cm)",
            "masked (m²)",
            "χ²",
        ],
    );
    for r in 0..t.rows.len() {
        let text = |k: &str| t.col(k).and_then(|c| t.text(r, c)).unwrap_or("?");
        let f = |k: &str, s: f64| {
            t.col(k)
                .and_then(|c| t.f64(r, c))
                .map_or("–".into(), |v| fmt_num(s * v))
        };
        out.row(vec![
            format!("{} / {}", text(ml::SESSION_A), text(ml::SESSION_B)),
            text(ml::STATUS).to_string(),
            text(ml::REASON).to_string(),
            format!("{} / {}", f(ml::NORTH_M, 1.0), f(ml::EAST_M, 1.0)),
            format!(
                "{} / {}",
                f(ml::SIGMA_NORTH_M, 100.0),
                f(ml::SIGMA_EAST_M, 100.0)
            ),
            f(ml::MASKED_AREA_M2, 1.0),
            f(ml::CHI2, 1.0),
        ]);
    }
    page.table(&out);
}

/// Each submap's mean merged position (east, north), by submap id.
fn submap_positions(submaps: &CsvTable, nav: &NavTable) -> Vec<Option<(f64, f64)>> {
    let (Some(cf), Some(cn)) = (submaps.col(ss::FIRST_PING), submaps.col(ss::PINGS)) else {
        return Vec::new();
    };
    (0..submaps.rows.len())
        .map(|r| {
            let first = submaps.f64(r, cf)? as usize;
            let n = submaps.f64(r, cn)? as usize;
            let idx: Vec<usize> = (first..(first + n).min(nav.len()))
                .filter(|&i| nav.north_m[i].is_finite() && nav.east_m[i].is_finite())
                .collect();
            if idx.is_empty() {
                return None;
            }
            let k = idx.len() as f64;
            let e = idx.iter().map(|&i| nav.east_m[i]).sum::<f64>() / k;
            let nn = idx.iter().map(|&i| nav.north_m[i]).sum::<f64>() / k;
            Some((e, nn))
        })
        .collect()
}

fn track(nav: &NavTable) -> Vec<(f64, f64)> {
    let step = (nav.len() / TRACK_POINTS).max(1);
    (0..nav.len())
        .step_by(step)
        .filter(|&i| nav.east_m[i].is_finite() && nav.north_m[i].is_finite())
        .map(|i| (nav.east_m[i], nav.north_m[i]))
        .collect()
}

/// Per session pair, the inter-session submap links at submap `a`'s mean position.
fn link_maps(
    ctx: &StageContext<'_>,
    page: &mut Page,
    b: &mut Builder<'_>,
    dir: &Path,
    navs: &BTreeMap<String, NavTable>,
) {
    let Ok(links) = CsvTable::read(&dir.join(msl::FILE)) else {
        return;
    };
    let mut positions: BTreeMap<String, Vec<Option<(f64, f64)>>> = BTreeMap::new();
    for (name, nav) in navs {
        let Ok(slam) = ctx.input_of("slam", name) else {
            continue;
        };
        if let Ok(s) = CsvTable::read(&slam.join(ss::FILE)) {
            positions.insert(name.clone(), submap_positions(&s, nav));
        }
    }
    let cols = [msl::SESSION_A, msl::SUBMAP_A, msl::SESSION_B, msl::STATUS].map(|k| links.col(k));
    let [Some(ca), Some(ka), Some(cb), Some(cs)] = cols else {
        return;
    };
    // (a, b) → (accepted points, rejected points)
    type Points = Vec<(f64, f64)>;
    let mut pairs: BTreeMap<(String, String), (Points, Points)> = BTreeMap::new();
    for r in 0..links.rows.len() {
        let (Some(a), Some(bn), Some(st), Some(k)) = (
            links.text(r, ca),
            links.text(r, cb),
            links.text(r, cs),
            links.f64(r, ka),
        ) else {
            continue;
        };
        let Some(p) = positions
            .get(a)
            .and_then(|v| v.get(k as usize).copied().flatten())
        else {
            continue;
        };
        let e = pairs.entry((a.to_string(), bn.to_string())).or_default();
        if st == "accepted" { &mut e.0 } else { &mut e.1 }.push(p);
    }
    if pairs.is_empty() {
        return;
    }
    page.subsection("Inter-session submap links");
    for ((a, bn), (ok, bad)) in pairs {
        let mut series = Vec::new();
        for (name, colour) in [(&a, palette::SKY), (&bn, TRACK_GREY)] {
            if let Some(nav) = navs.get(name) {
                let mut s = Series::line(Some(&format!("track {name}")), colour, track(nav));
                s.width = 1.5;
                series.push(s);
            }
        }
        for (label, colour, pts) in [
            ("accepted", palette::GREEN, &ok),
            ("rejected", palette::VERMILLION, &bad),
        ] {
            let mut s = Series::line(
                Some(&format!("{label} ({})", pts.len())),
                colour,
                pts.clone(),
            );
            s.dots = true;
            s.width = 6.0;
            series.push(s);
        }
        let mut chart = XyChart::plan_view(format!("Submap links {bn} → {a} (merged)"), series);
        chart.legend = Legend::UpperRight;
        let stem = format!("merge_links_{}__{}", slug(&a), slug(&bn));
        b.chart(page, &stem, &chart, "submap links", &format!("Each dot is one registration of a submap of `{bn}` onto a submap of `{a}` in the common frame, drawn at the `{a}` submap's mean vehicle position: green kept by the joint solve, red rejected by its χ² gate (docs/merge.md). Ground in merge/mask.tif (changed) was left out of both clouds."));
    }
}

/// The merged navigation's horizontal 1-σ relative to the common frame, over every session's
/// track, in classes.
fn sigma_map(page: &mut Page, b: &mut Builder<'_>, navs: &BTreeMap<String, NavTable>) {
    let sigma = |nav: &NavTable, i: usize| nav.sigma_north_m[i].hypot(nav.sigma_east_m[i]);
    let floor = navs
        .values()
        .flat_map(|nav| (0..nav.len()).map(move |i| sigma(nav, i)))
        .filter(|s| s.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !floor.is_finite() {
        return;
    }
    let mut classes: Vec<Vec<(f64, f64)>> = vec![Vec::new(); SIGMA_CLASSES_CM.len()];
    for nav in navs.values() {
        let step = (nav.len() / (4 * TRACK_POINTS)).max(1);
        for i in (0..nav.len()).step_by(step) {
            let s = sigma(nav, i);
            if !(s.is_finite() && nav.east_m[i].is_finite() && nav.north_m[i].is_finite()) {
                continue;
            }
            let rel_cm = 100.0 * (s * s - floor * floor).max(0.0).sqrt();
            let k = SIGMA_CLASSES_CM
                .iter()
                .position(|(hi, _)| rel_cm < *hi)
                .unwrap_or(SIGMA_CLASSES_CM.len() - 1);
            classes[k].push((nav.east_m[i], nav.north_m[i]));
        }
    }
    let mut lo = 0.0;
    let series: Vec<Series> = SIGMA_CLASSES_CM
        .iter()
        .zip(classes)
        .map(|((hi, colour), pts)| {
            let label = if hi.is_finite() {
                format!("{lo}–{hi} cm")
            } else {
                format!("≥ {lo} cm")
            };
            lo = *hi;
            let mut s = Series::line(Some(&label), *colour, pts);
            s.dots = true;
            s.width = 3.0;
            s
        })
        .collect();
    page.subsection("Merged navigation uncertainty");
    let chart = XyChart::plan_view(
        "Merged navigation: horizontal 1-σ relative to the common frame".into(),
        series,
    );
    b.chart(page, "merge_sigma", &chart, "merged navigation uncertainty", &format!("Every session's merged track coloured by its horizontal 1-σ less the part shared by the whole site (√(σ² − σ₀²), σ₀ = {} m, the smallest σ anywhere: the common frame's absolute uncertainty, which moves every map together and cannot show as change). Where sessions overlap, the relative σ is what a difference of their maps inherits.", fmt_num(floor)));
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}
