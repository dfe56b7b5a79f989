//! Terrain matchability in the report (issue 13): per session the metric maps of
//! `matchability.tif` (weak-direction σ, z-variance, rugosity, ambiguous), the comparison of
//! autoregistration with z-variance and normal projection (scatter of the map's windows with
//! Spearman rank correlations), the predicted-vs-achieved σ per submap of
//! `information_<method>.csv`, and a short generated reading of the map. Everything is read
//! from the matchability stage's artifact (declared optional inputs); nothing is recomputed
//! but the figures' statistics.

use crate::charts::{Legend, Series, XyChart, palette};
use crate::colormap::Colormap;
use crate::figures::{Builder, site_map};
use crate::gridview::GridView;
use crate::html::{Page, Table};
use crate::inputs::CsvTable;
use crate::map::Overlay;
use crate::subtle::num;
use seachange_core::stage::{Manifest, StageContext};
use serde_json::Value;
use std::path::Path;

/// The σ_weak below which a window counts as "registers well", m.
const GOOD_SIGMA_M: f64 = 0.05;

/// Ranks (1-based, ties averaged).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = 0.5 * ((i + 1) + (j + 1)) as f64;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation of the pairs (Pearson of the tie-averaged ranks); NaN for
/// fewer than 3 pairs or a constant side.
pub(crate) fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    if n < 3 {
        return f64::NAN;
    }
    let (rx, ry) = (ranks(&x[..n]), ranks(&y[..n]));
    let m = (n as f64 + 1.0) / 2.0;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - m) * (b - m);
        sxx += (a - m) * (a - m);
        syy += (b - m) * (b - m);
    }
    if sxx > 0.0 && syy > 0.0 {
        sxy / (sxx * syy).sqrt()
    } else {
        f64::NAN
    }
}

/// The metrics of every scored window of a map: (σ_weak, z-variance, normal_weak, ambiguous).
struct Windows {
    sigma_weak_m: Vec<f64>,
    z_variance_m2: Vec<f64>,
    normal_weak: Vec<f64>,
    ambiguous: usize,
    /// Constrained in one horizontal direction only (σ_weak at the cap).
    one_direction: usize,
    /// Of the scored windows: constrained both ways with σ_weak below [`GOOD_SIGMA_M`].
    good: usize,
    unconstrained: usize,
    cell_area_m2: f64,
}

fn windows(
    sigma: &GridView,
    strong: &GridView,
    zvar: &GridView,
    normal: &GridView,
    amb: &GridView,
) -> Windows {
    let mut w = Windows {
        sigma_weak_m: Vec::new(),
        z_variance_m2: Vec::new(),
        normal_weak: Vec::new(),
        ambiguous: 0,
        one_direction: 0,
        good: 0,
        unconstrained: 0,
        cell_area_m2: sigma.cell_m * sigma.cell_m,
    };
    let cap = sigma.sorted_finite().last().copied().unwrap_or(f64::NAN);
    for (i, s) in sigma.values.iter().enumerate() {
        let (z, n) = (zvar.values.get(i), normal.values.get(i));
        let (Some(&z), Some(&n)) = (z, n) else {
            continue;
        };
        if !(s.is_finite() && z.is_finite() && n.is_finite()) {
            continue;
        }
        let s = f64::from(*s);
        w.sigma_weak_m.push(s);
        w.z_variance_m2.push(f64::from(z));
        w.normal_weak.push(f64::from(n));
        if amb.values.get(i).is_some_and(|a| *a >= 0.5) {
            w.ambiguous += 1;
        }
        if s < GOOD_SIGMA_M {
            w.good += 1;
        }
        if s >= cap && cap >= 1.0 {
            let st = strong.values.get(i).map_or(f64::NAN, |v| f64::from(*v));
            if st >= cap {
                w.unconstrained += 1;
            } else {
                w.one_direction += 1;
            }
        }
    }
    w
}

/// What one session's figures need.
struct SessionMaps {
    name: String,
    method: String,
    dir: std::path::PathBuf,
    bands: [GridView; 4],
    windows: Windows,
}

fn percent(k: usize, n: usize) -> String {
    if n == 0 {
        "–".into()
    } else {
        format!("{:.0} %", 100.0 * k as f64 / n as f64)
    }
}

fn rho(v: f64) -> String {
    if v.is_finite() {
        format!("{v:+.2}")
    } else {
        "–".into()
    }
}

/// The "Matchability" section: one subsection per session with a matchability artifact.
pub(crate) fn matchability_section(ctx: &StageContext<'_>, page: &mut Page, b: &mut Builder<'_>) {
    let sessions = matchability_inputs(ctx);
    if sessions.is_empty() {
        return;
    }
    page.section("matchability", "Matchability");
    page.paragraph("How well the seafloor registers (docs/matchability.md): for a window of a typical submap footprint centred on each cell, the 1-σ that SLAM's registration of two surveys of it would achieve along its weakest horizontal direction (σ_weak; the cap, 10 m by default, where the terrain gives no horizontal constraint), with the dissertation's comparison metrics. The information view puts the links' predicted information into the session's dead-reckoning chain of submaps and compares the predicted SLAM σ with dead reckoning, with the registrations' own σ and, on simulated data, with the true error (all offset removed: what a rigid shift of the whole session cannot explain; each σ also carries the session-wide rotation and scale of the track that no terrain link observes, from the heading, DVL-alignment and DVL-scale σ; USBL/LBL are not in the predicted graph).");
    let mut t = session_table();
    let mut readings = Vec::new();
    let mut figures = Vec::new();
    for (name, dir) in &sessions {
        let Some((sm, info)) = read_session_maps(name, dir) else {
            page.not_available(
                &format!("Matchability of {name}"),
                "matchability.tif unreadable",
            );
            continue;
        };
        t.row(session_row(name, &sm.windows, &info));
        readings.push(reading(name, &sm.windows, &info));
        figures.push(sm);
    }
    page.table(&t);
    for r in &readings {
        page.paragraph(r);
    }
    for f in figures {
        session_figures(b, page, f);
    }
}

/// The sessions (config order) whose matchability artifact has a `matchability.tif`.
fn matchability_inputs<'a>(ctx: &StageContext<'a>) -> Vec<(String, &'a Path)> {
    ctx.site
        .sessions
        .iter()
        .filter_map(|s| {
            let d = ctx.input_of("matchability", s.name()).ok()?;
            d.join(seachange_core::layout::products::MATCHABILITY_TIF)
                .is_file()
                .then(|| (s.name().to_string(), d))
        })
        .collect()
}

/// The per-session table, without rows.
fn session_table() -> Table {
    Table::new(
        "Matchability per session: windows of the map scored; fraction constrained with σ_weak < 5 cm; ambiguous (a second minimum of the registration cost, e.g. ripples) and unconstrained windows; Spearman rank correlations over the scored windows of σ_weak with z-variance and with the weak normal-projection eigenvalue, and of those two; the information view's medians over the submaps (offset removed) and, with truth, the mean NEES (2 dof, 2 when calibrated) of SLAM's offset-removed error against the predicted and the registered graph and of DR's against the DR chain",
        &[
            "session",
            "windows scored",
            "σ_weak < 5 cm",
            "ambiguous (m²)",
            "unconstrained / one direction",
            "ρ(σ_weak, z-var)",
            "ρ(σ_weak, normal)",
            "ρ(z-var, normal)",
            "DR / predicted / registered σ (cm)",
            "SLAM error RMS (cm)",
            "NEES predicted / registered / DR",
        ],
    )
}

/// One session's bands of `matchability.tif`, its scored windows and the summary's
/// `matchability.information` entry; `None` when a band cannot be read.
fn read_session_maps(name: &str, dir: &Path) -> Option<(SessionMaps, Value)> {
    let summary = Manifest::read(dir)
        .map(|m| Value::Object(m.record.summary.into_iter().collect()))
        .unwrap_or(Value::Null);
    let entry = &summary["matchability"];
    let method = entry["method"].as_str().unwrap_or("slam").to_string();
    let tif = dir.join(seachange_core::layout::products::MATCHABILITY_TIF);
    let band = |k: usize| GridView::read_geotiff(&tif, k).ok();
    let (Some(sigma), Some(strong), Some(zvar), Some(rug), Some(amb), Some(normal)) =
        (band(1), band(2), band(4), band(5), band(6), band(7))
    else {
        return None;
    };
    let windows = windows(&sigma, &strong, &zvar, &normal, &amb);
    let maps = SessionMaps {
        name: name.to_string(),
        method,
        dir: dir.to_path_buf(),
        bands: [sigma, zvar, rug, amb],
        windows,
    };
    Some((maps, entry["information"].clone()))
}

/// The table row of one session: window fractions and areas, rank correlations and the
/// information view's figures.
fn session_row(name: &str, w: &Windows, info: &Value) -> Vec<String> {
    let n = w.sigma_weak_m.len();
    let r_z = spearman(&w.sigma_weak_m, &w.z_variance_m2);
    let r_n = spearman(&w.sigma_weak_m, &w.normal_weak);
    let r_zn = spearman(&w.z_variance_m2, &w.normal_weak);
    let cm3 = format!(
        "{} / {} / {}",
        num(&info["median_dr_relative_sigma_m"], 100.0, 1),
        num(&info["median_predicted_relative_sigma_m"], 100.0, 1),
        num(&info["median_registered_relative_sigma_m"], 100.0, 1)
    );
    vec![
        name.to_string(),
        n.to_string(),
        percent(w.good, n),
        format!("{:.0}", w.ambiguous as f64 * w.cell_area_m2),
        format!(
            "{} / {}",
            percent(w.unconstrained, n),
            percent(w.one_direction, n)
        ),
        rho(r_z),
        rho(r_n),
        rho(r_zn),
        cm3,
        num(&info["slam_rms_error_m"], 100.0, 1),
        format!(
            "{} / {} / {}",
            num(&info["nees_mean"], 1.0, 2),
            num(&info["registered_nees_mean"], 1.0, 2),
            num(&info["dr_nees_mean"], 1.0, 2)
        ),
    ]
}

/// One session's subsection: metric maps, the comparison scatter and predicted vs achieved.
fn session_figures(b: &mut Builder<'_>, page: &mut Page, f: SessionMaps) {
    let SessionMaps {
        name,
        method,
        dir,
        bands,
        windows: w,
    } = f;
    let slug: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    page.subsection(&format!("{name} — matchability"));
    let [sigma, zvar, rug, amb] = &bands;
    maps(b, page, &slug, &name, [sigma, zvar, rug, amb]);
    comparison(b, page, &slug, &name, &w);
    predicted_vs_achieved(
        b,
        page,
        &slug,
        &name,
        &dir.join(format!("information_{method}.csv")),
    );
}

/// The generated reading of one session's map.
fn reading(name: &str, w: &Windows, info: &Value) -> String {
    let n = w.sigma_weak_m.len();
    if n == 0 {
        return format!("{name}: no window of the map is covered well enough to be scored.");
    }
    let area = |k: usize| k as f64 * w.cell_area_m2;
    let mut s = format!(
        "{name}: of the {:.0} m² scored, {:.0} m² ({}) would register to better than 5 cm in the weakest direction — revisits and cross-lines pay off there; {:.0} m² ({}) gives no horizontal constraint at all (flat sediment: SLAM cannot help there), {:.0} m² ({}) constrains one direction only, and {:.0} m² ({}) is ambiguous (periodic terrain such as ripples, where a registration can lock onto the wrong crest).",
        area(n),
        area(w.good),
        percent(w.good, n),
        area(w.unconstrained),
        percent(w.unconstrained, n),
        area(w.one_direction),
        percent(w.one_direction, n),
        area(w.ambiguous),
        percent(w.ambiguous, n)
    );
    let f = |k: &str| info[k].as_f64().filter(|v| v.is_finite());
    if let (Some(d), Some(p)) = (
        f("median_dr_relative_sigma_m"),
        f("median_predicted_relative_sigma_m"),
    ) {
        s.push_str(&format!(
            " With its {} accepted links at the predicted quality, SLAM should hold the session to {:.1} cm (median offset-removed 1-σ per axis) against dead reckoning's {:.1} cm.",
            info["links_predicted"].as_u64().unwrap_or(0),
            100.0 * p,
            100.0 * d
        ));
    }
    if let (Some(e), Some(nees)) = (f("slam_rms_error_m"), f("nees_mean")) {
        let verdict = if nees > 4.0 {
            "the prediction is optimistic"
        } else if nees < 1.0 {
            "the prediction is pessimistic"
        } else {
            "the prediction is consistent within a factor √2 in σ"
        };
        s.push_str(&format!(
            " Against truth SLAM achieved {:.1} cm RMS per axis; mean NEES {nees:.2} (2 when calibrated): {verdict}.",
            100.0 * e
        ));
    }
    s
}

/// One metric map: file stem, title, colour map, range, colour-bar label, caption.
type MapSpec = (
    &'static str,
    String,
    Colormap,
    Range,
    &'static str,
    &'static str,
);
/// A colour range.
type Range = (f64, f64);

/// The four metric maps, side by side.
fn maps(b: &mut Builder<'_>, page: &mut Page, slug: &str, name: &str, g: [&GridView; 4]) {
    let p98 = |v: &GridView| {
        let s = v.sorted_finite();
        s.get(s.len().saturating_sub(1) * 98 / 100).copied()
    };
    let origin = (g[0].west_m, g[0].south_m());
    let z = p98(g[1]).unwrap_or(1e-3).max(1e-6);
    let r = p98(g[2]).unwrap_or(1.1).max(1.001);
    let specs: [MapSpec; 4] = [
        (
            "sigma_weak",
            format!("{name} — predicted σ_weak"),
            Colormap::Viridis,
            (0.0, GOOD_SIGMA_M),
            "σ_weak (m)",
            "Predicted registration 1-σ along the weakest horizontal direction of a submap centred on each cell (band 1 of matchability.tif); 5 cm and above (incl. the 10 m cap of unconstrained windows) at the top of the scale.",
        ),
        (
            "z_variance",
            format!("{name} — z-variance"),
            Colormap::Viridis,
            (0.0, z),
            "z-variance (m²)",
            "Detrended z-variance of each window (band 4), up to its 98th percentile.",
        ),
        (
            "rugosity",
            format!("{name} — rugosity"),
            Colormap::Viridis,
            (1.0, r),
            "rugosity",
            "Rugosity: surface over plane area of each window (band 5), up to its 98th percentile.",
        ),
        (
            "ambiguous",
            format!("{name} — ambiguous"),
            Colormap::Cividis,
            (0.0, 1.0),
            "ambiguous (0/1)",
            "Windows whose self-registration cost has a second minimum within the search radius (band 6, e.g. ripples): yellow = ambiguous.",
        ),
    ];
    page.begin_row();
    for (k, (stem, title, cmap, range, label, caption)) in specs.into_iter().enumerate() {
        let style = site_map(
            b.p.figure_width_px / 2,
            origin,
            title,
            cmap,
            range,
            label,
            None,
        );
        b.map_with(
            page,
            &format!("matchability_{slug}_{stem}"),
            g[k],
            &style,
            &Overlay::default(),
            caption,
        );
    }
    page.end_row();
}

/// Autoregistration against z-variance and normal projection (log–log scatter).
fn comparison(b: &mut Builder<'_>, page: &mut Page, slug: &str, name: &str, w: &Windows) {
    let pts = |x: &[f64]| -> Vec<(f64, f64)> {
        x.iter()
            .zip(&w.sigma_weak_m)
            .filter(|(a, s)| **a > 0.0 && **s > 0.0)
            .map(|(a, s)| (a.log10(), *s))
            .collect()
    };
    let (z, nrm) = (pts(&w.z_variance_m2), pts(&w.normal_weak));
    if z.is_empty() && nrm.is_empty() {
        return;
    }
    let rz = spearman(&w.sigma_weak_m, &w.z_variance_m2);
    let rn = spearman(&w.sigma_weak_m, &w.normal_weak);
    let dots = |label: String, colour, p| Series {
        dots: true,
        width: 3.0,
        ..Series::line(Some(&label), colour, p)
    };
    let chart = XyChart {
        title: format!("{name} — autoregistration vs z-variance and normal projection"),
        x_label: "log10 of the metric (z-variance m²; normal-projection weak eigenvalue)".into(),
        y_label: "predicted σ_weak (m)".into(),
        log_y: true,
        equal_aspect: false,
        aspect: 0.6,
        series: vec![
            dots(format!("z-variance (ρ = {})", rho(rz)), palette::BLUE, z),
            dots(
                format!("normal projection (ρ = {})", rho(rn)),
                palette::VERMILLION,
                nrm,
            ),
        ],
        legend: Legend::UpperRight,
    };
    b.chart(
        page,
        &format!("matchability_{slug}_comparison"),
        &chart,
        "Matchability metrics compared",
        &format!("Every scored window of the map: the autoregistration prediction σ_weak against the detrended z-variance (blue) and against the smaller eigenvalue of the normal-projection covariance (vermillion). Spearman rank correlations over {} windows: σ_weak with z-variance {}, with normal projection {}; the cheap metrics rank the terrain like the registration model only as far as these say (the 10 m cap is the unconstrained windows).", w.sigma_weak_m.len(), rho(rz), rho(rn)),
    );
}

/// σ per submap over time: DR, predicted, registered (offset removed) and |true error|.
fn predicted_vs_achieved(b: &mut Builder<'_>, page: &mut Page, slug: &str, name: &str, csv: &Path) {
    let Ok(t) = CsvTable::read(csv) else {
        page.not_available(
            &format!("Predicted vs achieved σ of {name}"),
            "no information view",
        );
        return;
    };
    let Some(tc) = t.col("time_s") else {
        return;
    };
    let t0 = (0..t.rows.len())
        .filter_map(|r| t.f64(r, tc))
        .fold(f64::INFINITY, f64::min);
    let series_of = |col: &str| -> Vec<(f64, f64)> {
        let Some(c) = t.col(col) else {
            return Vec::new();
        };
        (0..t.rows.len())
            .filter_map(|r| Some((t.f64(r, tc)? - t0, t.f64(r, c)?)))
            .filter(|(_, v)| *v > 0.0)
            .collect()
    };
    let mut series = vec![
        Series::line(
            Some("DR chain σ"),
            palette::ORANGE,
            series_of("dr_relative_sigma_m"),
        ),
        Series::line(
            Some("predicted SLAM σ"),
            palette::GREEN,
            series_of("predicted_relative_sigma_m"),
        ),
        Series {
            dashed: true,
            ..Series::line(
                Some("registered links σ"),
                palette::BLUE,
                series_of("registered_relative_sigma_m"),
            )
        },
    ];
    let err = series_of("slam_error_m");
    let has_truth = !err.is_empty();
    if has_truth {
        series.push(Series {
            dots: true,
            width: 4.0,
            ..Series::line(Some("|SLAM error| (truth)"), palette::BLACK, err)
        });
    }
    let chart = XyChart {
        title: format!("{name} — predicted vs achieved σ per submap (offset removed)"),
        x_label: "time since first submap (s)".into(),
        y_label: "1-σ per axis / |error| (m)".into(),
        log_y: true,
        equal_aspect: false,
        aspect: 0.5,
        series,
        legend: Legend::UpperRight,
    };
    let truth = if has_truth {
        " Dots: |SLAM error| against the simulator's truth at each submap's middle time, offset removed (a 2-D error of a calibrated σ exceeds 1.18σ half of the time)."
    } else {
        ""
    };
    b.chart(
        page,
        &format!("matchability_{slug}_information"),
        &chart,
        "Predicted vs achieved σ",
        &format!("{}: per submap, the offset-removed 1-σ (RMS per axis) of the dead-reckoning chain (orange), of the chain with every accepted link at the information matchability predicts for the two submaps' windows (green) and with the registrations' own σ (dashed blue). The absolute σ (DR, SLAM's marginals with USBL/LBL, the predicted graph under the DR prior) are columns of the CSV.{truth}", csv.file_name().and_then(|f| f.to_str()).unwrap_or("csv")),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_of_monotone_ties_and_reversed() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert!((spearman(&x, &[10.0, 20.0, 30.0, 40.0, 1e9]) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
        assert!(spearman(&x, &[1.0; 5]).is_nan());
        assert!(spearman(&x[..2], &x[..2]).is_nan());
    }

    #[test]
    fn session_row_reports_fractions_areas_correlations_and_information() {
        let w = Windows {
            sigma_weak_m: vec![0.01, 0.02, 0.2, 10.0],
            z_variance_m2: vec![4.0, 3.0, 2.0, 1.0],
            normal_weak: vec![1.0, 2.0, 3.0, 4.0],
            ambiguous: 1,
            one_direction: 0,
            good: 2,
            unconstrained: 1,
            cell_area_m2: 0.25,
        };
        let info = serde_json::json!({
            "median_dr_relative_sigma_m": 0.123,
            "median_predicted_relative_sigma_m": 0.05,
            "nees_mean": 2.5,
            "dr_nees_mean": null,
        });
        let row = session_row("pre", &w, &info);
        assert_eq!(
            row,
            [
                "pre",
                "4",
                "50 %",
                "0",
                "25 % / 0 %",
                "-1.00",
                "+1.00",
                "-1.00",
                "12.3 / 5.0 / –",
                "–",
                "2.50 / – / –"
            ]
        );
    }
}
