//! Change maps against simulated truth (`seachange evaluate` → `evaluation_change.json`).
//!
//! For every `[[changes]]` pair whose sessions are simulated and every method with a
//! `difference_<method>.tif`: each cell centre is mapped from the site CRS to NED (the grid
//! stage's fitted projection) and shifted by the `from` session's mean horizontal navigation
//! error of that method (the map lives in `from`'s frame), and the true elevation change is
//! `depth_from_epoch − depth_to_epoch` there (bilinear in the truth terrains; 0 for two
//! sessions of one epoch). An epoch pair uses the first session of each epoch for the truth and
//! the truth and the ping-weighted mean of its sessions' mean navigation errors for the offset
//! (under `merged` all sessions share the common frame; under a single-session method the
//! grid places them rigidly at that mean). Cells count as truly changed at |Δ_true| ≥ 10 cm, as subtly
//! changed at 1.5–10 cm, as truly stable at |Δ_true| < 5 mm.

use crate::cache::StatCache;
use crate::engine;
use crate::evaluate::{SessionEvaluation, session_truth, truth_frame};
use crate::plan::Plan;
use seachange_core::robust::{quantile_sorted, sorted_finite};
use serde::Serialize;

/// Metrics of one method of one pair.
#[derive(Debug, Clone, Serialize)]
pub struct ChangeMetrics {
    /// Pair scope.
    pub pair: String,
    /// Method.
    pub method: String,
    /// Cells compared.
    pub compared_cells: u64,
    /// Cells with |Δ_true| ≥ 10 cm.
    pub changed_cells: u64,
    /// Of those, flagged with the right sign.
    pub detected_fraction: f64,
    /// Cells with 1.5 cm ≤ |Δ_true| < 10 cm.
    pub subtle_cells: u64,
    /// Of those, flagged with the right sign.
    pub subtle_detected_fraction: f64,
    /// Cells with |Δ_true| < 5 mm.
    pub stable_cells: u64,
    /// Of those, flagged (false change).
    pub false_change_fraction: f64,
    /// Of those, |Δ| > 1.96 σ_Δ (calibration, before coherence).
    pub stable_beyond_1_96_sigma: f64,
    /// Median |Δ| on truly stable cells, m.
    pub stable_abs_median_m: f64,
    /// p95 |Δ| on truly stable cells, m.
    pub stable_abs_p95_m: f64,
    /// Median |Δ − Δ_true| on truly changed cells, m.
    pub changed_abs_error_median_m: f64,
    /// True removed volume over compared cells, m³.
    pub true_removed_m3: f64,
    /// True added volume, m³.
    pub true_added_m3: f64,
    /// Reported (thresholded) lowering, m³, and its σ.
    pub removed_m3: f64,
    /// σ of the lowering, m³.
    pub removed_sigma_m3: f64,
    /// Reported raising, m³.
    pub added_m3: f64,
    /// σ of the raising, m³.
    pub added_sigma_m3: f64,
    /// Region-based lowering (cells significant at any scale), m³.
    pub removed_region_m3: f64,
    /// σ of the region-based lowering, m³.
    pub removed_region_sigma_m3: f64,
    /// Region-based raising, m³.
    pub added_region_m3: f64,
    /// σ of the region-based raising, m³.
    pub added_region_sigma_m3: f64,
    /// Fraction of truly stable cells flagged, by the finest scale that flagged them
    /// (difference band 5; keys in m, the cell size = the per-cell test).
    pub false_change_by_scale: std::collections::BTreeMap<String, f64>,
    /// Fraction of subtly changed cells flagged with the right sign, by detection scale.
    pub subtle_detected_by_scale: std::collections::BTreeMap<String, f64>,
    /// |Δ|·area summed over cells flagged as changed where the truth changed by < 1.5 cm, m³:
    /// how much of the reported volumes false change explains.
    pub false_change_m3: f64,
}

fn band_budget(v: &serde_json::Value, which: &str, part: &str) -> (f64, f64) {
    let p = &v[which][part];
    (
        p["volume_m3"].as_f64().unwrap_or(f64::NAN),
        p["volume_sigma_m3"].as_f64().unwrap_or(f64::NAN),
    )
}

/// Where the `from` side's map sits against truth under `method`: the ping-weighted mean of
/// its sessions' mean navigation errors (north, east). One session: its own offset. An epoch
/// under a single-session method is gridded with its sessions placed rigidly at their
/// ping-weighted mean placement (the grid crate's `epoch::placed`), and under `merged` all
/// sessions share the common frame, so the same mean holds for both.
pub(crate) fn side_offset(
    evals: &[SessionEvaluation],
    side: &[&seachange_core::config::Session],
    method: &str,
) -> [f64; 2] {
    let (mut acc, mut n) = ([0.0; 2], 0usize);
    for s in side {
        if let Some(m) = evals
            .iter()
            .find(|e| e.session == s.name())
            .and_then(|e| e.navigation.get(method))
            .filter(|m| m.offset_north_m.is_finite() && m.offset_east_m.is_finite())
        {
            acc[0] += m.offset_north_m * m.samples as f64;
            acc[1] += m.offset_east_m * m.samples as f64;
            n += m.samples;
        }
    }
    if n == 0 {
        return [0.0, 0.0];
    }
    acc.map(|v| v / n as f64)
}

/// Evaluate every change pair against truth; pairs or methods without truth or files are
/// skipped.
pub fn evaluate_changes(plan: &Plan, evals: &[SessionEvaluation]) -> Vec<ChangeMetrics> {
    evaluate_changes_with_truth(plan, evals)
        .into_iter()
        .map(|(m, _)| m)
        .collect()
}

/// The true change on the cells of one method's difference map.
#[derive(Debug, Clone)]
pub struct TruthMap {
    /// The difference map's lattice (site CRS).
    pub spec: seachange_core::grid::GridSpec,
    /// Its projection.
    pub frame: seachange_grid::ProjectedFrame,
    /// True change per cell (elevation to − from), NaN where not compared, m.
    pub change_m: Vec<f32>,
}

/// [`evaluate_changes`] with each method's [`TruthMap`].
pub fn evaluate_changes_with_truth(
    plan: &Plan,
    evals: &[SessionEvaluation],
) -> Vec<(ChangeMetrics, TruthMap)> {
    let stat = StatCache::load(&plan.site.output_dir);
    let Ok(statuses) = engine::decide(plan, &stat, &[]) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for pair in &plan.site.changes {
        // An epoch pair's truth and frame offset come from the first session of each epoch
        // (every session of a scenario carries all its epochs' terrains).
        let [sf, st] = pair.sides(&plan.site.sessions);
        let (Some(from), Some(to)) = (sf.first().map(|s| s.name()), st.first().map(|s| s.name()))
        else {
            continue;
        };
        let (Ok(tf), Ok(tt)) = (
            session_truth(plan, &statuses, from),
            session_truth(plan, &statuses, to),
        ) else {
            continue;
        };
        let (Ok(d_from), Ok(d_to)) = (tt.terrain(&tf.meta.epoch), tt.terrain(&tt.meta.epoch))
        else {
            continue;
        };
        let Ok(frame) = truth_frame(plan, d_from) else {
            continue;
        };
        let dir = plan.site.output_dir.join("changes").join(pair.scope());
        for method in crate::evaluate::METHODS {
            let Ok(r) = seachange_grid::read_geotiff(
                &dir.join(seachange_core::layout::products::difference_tif(method)),
            ) else {
                continue;
            };
            let budget: serde_json::Value = std::fs::read_to_string(
                dir.join(seachange_core::layout::products::budget_json(method)),
            )
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
            let off = side_offset(evals, &sf, method);
            let (m, truth_m) = score(pair.scope(), method, &r, &budget, &frame, off, d_from, d_to);
            let truth = TruthMap {
                spec: r.spec,
                frame: frame.clone(),
                change_m: truth_m,
            };
            out.push((m, truth));
        }
    }
    out
}

/// Writes `evaluation/changes/<pair>/truth_<method>.tif` under the site's output (the true
/// change on the difference map's cells), so false and missed change can be looked at beside
/// `difference_<method>.tif`; returns the path.
///
/// # Errors
/// When the folder or the GeoTIFF cannot be written.
pub fn write_truth_map(
    plan: &Plan,
    m: &ChangeMetrics,
    truth: &TruthMap,
) -> Result<std::path::PathBuf, String> {
    let dir = plan
        .site
        .output_dir
        .join("evaluation")
        .join("changes")
        .join(&m.pair);
    let path = dir.join(format!("truth_{}.tif", m.method));
    let band = seachange_grid::Band {
        description: "true_change_m (elevation to - from, simulated truth at the cell centre)",
        unit: "m",
        data: &truth.change_m,
    };
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    seachange_grid::write_geotiff(&path, &truth.spec, &truth.frame, &[band])
        .map_err(|e| e.to_string())?;
    Ok(path)
}

#[allow(clippy::too_many_arguments)]
fn score(
    pair: String,
    method: &str,
    r: &seachange_grid::RasterBands,
    budget: &serde_json::Value,
    frame: &seachange_grid::ProjectedFrame,
    off: [f64; 2],
    d_from: &seachange_core::grid::Grid<f64>,
    d_to: &seachange_core::grid::Grid<f64>,
) -> (ChangeMetrics, Vec<f32>) {
    let (tally, truth_m) = tally_cells(r, frame, off, d_from, d_to);
    (change_metrics(pair, method, tally, budget), truth_m)
}

/// The true elevation change at cell `(row, col)` of `s` (projected): its centre mapped to
/// NED by `frame`, shifted by `−off` (north, east), `d_from − d_to` there (bilinear); `None`
/// when the frame is singular or a truth terrain does not cover it.
fn true_change_at(
    s: &seachange_core::grid::GridSpec,
    (row, col): (usize, usize),
    frame: &seachange_grid::ProjectedFrame,
    off: [f64; 2],
    d_from: &seachange_core::grid::Grid<f64>,
    d_to: &seachange_core::grid::Grid<f64>,
) -> Option<f64> {
    let (northing, easting) = s.center(row, col);
    let (n, e) = frame.to_ned(easting, northing)?;
    let (n, e) = (n - off[0], e - off[1]);
    let t = d_from.sample_bilinear(n, e) - d_to.sample_bilinear(n, e);
    t.is_finite().then_some(t)
}

/// Counts and sums of a difference map's cells by their true change.
#[derive(Debug, Default, PartialEq)]
struct CellTally {
    /// Cells compared.
    compared: u64,
    /// Cells with |Δ_true| ≥ 10 cm.
    changed: u64,
    /// Of those, flagged with the right sign.
    detected: u64,
    /// Cells with 1.5 cm ≤ |Δ_true| < 10 cm.
    subtle: u64,
    /// Of those, flagged with the right sign.
    subtle_detected: u64,
    /// Cells with |Δ_true| < 5 mm.
    stable: u64,
    /// Of those, flagged (false change).
    false_change: u64,
    /// Of those, with |Δ| > 1.96 σ_Δ.
    beyond: u64,
    /// |Δ| of the stable cells, m.
    stable_abs_m: Vec<f64>,
    /// |Δ − Δ_true| of the changed cells, m.
    changed_err_m: Vec<f64>,
    /// Flagged stable cells by detection scale.
    false_by_scale: std::collections::BTreeMap<String, u64>,
    /// Subtle cells flagged with the right sign by detection scale.
    subtle_by_scale: std::collections::BTreeMap<String, u64>,
    /// True removed volume, m³.
    true_removed_m3: f64,
    /// True added volume, m³.
    true_added_m3: f64,
    /// |Δ|·area of cells flagged where the truth changed by < 1.5 cm, m³.
    false_change_m3: f64,
}

impl CellTally {
    /// One compared cell: the map's change `d_m`, class `class` (−1, 0, 1), σ `sigma_m`,
    /// the true change `t_m`, the cell area and the detection scale band's value (if any).
    fn add(
        &mut self,
        d_m: f64,
        class: f32,
        sigma_m: f32,
        t_m: f64,
        area_m2: f64,
        scale: Option<f32>,
    ) {
        let (d, c, t, a) = (d_m, class, t_m, area_m2);
        let key = || scale.map_or("?".to_string(), |v| format!("{v:.2}"));
        self.compared += 1;
        self.true_removed_m3 += a * (-t).max(0.0);
        self.true_added_m3 += a * t.max(0.0);
        if c != 0.0 && t.abs() < 0.015 {
            self.false_change_m3 += a * d.abs();
        }
        let right_sign = f64::from(c) == t.signum() && c != 0.0;
        if t.abs() >= 0.10 {
            self.changed += 1;
            self.detected += u64::from(right_sign);
            self.changed_err_m.push((d - t).abs());
        } else if t.abs() >= 0.015 {
            self.subtle += 1;
            self.subtle_detected += u64::from(right_sign);
            if right_sign {
                *self.subtle_by_scale.entry(key()).or_default() += 1;
            }
        } else if t.abs() < 0.005 {
            self.stable += 1;
            self.false_change += u64::from(c != 0.0);
            if c != 0.0 {
                *self.false_by_scale.entry(key()).or_default() += 1;
            }
            self.beyond += u64::from(d.abs() > 1.96 * f64::from(sigma_m));
            self.stable_abs_m.push(d.abs());
        }
    }
}

/// Every cell of `r` with a finite change and class and a true change ([`true_change_at`])
/// into a [`CellTally`], and the true change on `r`'s cells (NaN where not compared).
fn tally_cells(
    r: &seachange_grid::RasterBands,
    frame: &seachange_grid::ProjectedFrame,
    off: [f64; 2],
    d_from: &seachange_core::grid::Grid<f64>,
    d_to: &seachange_core::grid::Grid<f64>,
) -> (CellTally, Vec<f32>) {
    let s = r.spec;
    let a = s.cell_m * s.cell_m;
    let (change, sigma, class) = (&r.bands[0], &r.bands[1], &r.bands[2]);
    let scale_band = r.bands.get(4);
    let mut tally = CellTally::default();
    let mut truth_m = vec![f32::NAN; s.len()];
    for row in 0..s.rows {
        for col in 0..s.cols {
            let i = row * s.cols + col;
            let (d, c) = (f64::from(change[i]), class[i]);
            if !d.is_finite() || !c.is_finite() {
                continue;
            }
            let Some(t) = true_change_at(&s, (row, col), frame, off, d_from, d_to) else {
                continue;
            };
            truth_m[i] = t as f32;
            tally.add(d, c, sigma[i], t, a, scale_band.map(|b| b[i]));
        }
    }
    (tally, truth_m)
}

/// The metrics of a tally, with the reported volumes of the map's budget.
fn change_metrics(
    pair: String,
    method: &str,
    t: CellTally,
    budget: &serde_json::Value,
) -> ChangeMetrics {
    let frac = |k: u64, n: u64| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
    let stable_abs = sorted_finite(t.stable_abs_m);
    let changed_err = sorted_finite(t.changed_err_m);
    let (removed_m3, removed_sigma_m3) = band_budget(budget, "thresholded", "lowering");
    let (added_m3, added_sigma_m3) = band_budget(budget, "thresholded", "raising");
    let (removed_region_m3, removed_region_sigma_m3) = band_budget(budget, "regions", "lowering");
    let (added_region_m3, added_region_sigma_m3) = band_budget(budget, "regions", "raising");
    let (stable, subtle) = (t.stable, t.subtle);
    ChangeMetrics {
        pair,
        method: method.to_string(),
        compared_cells: t.compared,
        changed_cells: t.changed,
        detected_fraction: frac(t.detected, t.changed),
        subtle_cells: subtle,
        subtle_detected_fraction: frac(t.subtle_detected, subtle),
        stable_cells: stable,
        false_change_fraction: frac(t.false_change, stable),
        stable_beyond_1_96_sigma: frac(t.beyond, stable),
        stable_abs_median_m: quantile_sorted(&stable_abs, 0.5),
        stable_abs_p95_m: quantile_sorted(&stable_abs, 0.95),
        changed_abs_error_median_m: quantile_sorted(&changed_err, 0.5),
        true_removed_m3: t.true_removed_m3,
        true_added_m3: t.true_added_m3,
        removed_m3,
        removed_sigma_m3,
        added_m3,
        added_sigma_m3,
        removed_region_m3,
        removed_region_sigma_m3,
        added_region_m3,
        added_region_sigma_m3,
        false_change_by_scale: t
            .false_by_scale
            .into_iter()
            .map(|(k, v)| (k, frac(v, stable)))
            .collect(),
        subtle_detected_by_scale: t
            .subtle_by_scale
            .into_iter()
            .map(|(k, v)| (k, frac(v, subtle)))
            .collect(),
        false_change_m3: t.false_change_m3,
    }
}

/// A plain-text table.
pub fn format_changes(rows: &[ChangeMetrics]) -> String {
    let mut t = format!(
        "{:<26} {:<7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>18} {:>18} {:>18} {:>18}\n",
        "pair",
        "method",
        "detect",
        "subtle",
        "false",
        ">1.96σ",
        "stab_med",
        "stab_p95",
        "removed(true)",
        "added(true)",
        "regions removed",
        "regions added"
    );
    for r in rows {
        t.push_str(&format!(
            "{:<26} {:<7} {:>8.3} {:>8.3} {:>8.4} {:>8.3} {:>8.4} {:>8.4} {:>7.3}±{:<5.3}({:.3}) {:>7.3}±{:<5.3}({:.3}) {:>11.3}±{:<5.3} {:>11.3}±{:<5.3}\n",
            r.pair, r.method, r.detected_fraction, r.subtle_detected_fraction, r.false_change_fraction,
            r.stable_beyond_1_96_sigma, r.stable_abs_median_m, r.stable_abs_p95_m,
            r.removed_m3, r.removed_sigma_m3, r.true_removed_m3, r.added_m3, r.added_sigma_m3, r.true_added_m3,
            r.removed_region_m3, r.removed_region_sigma_m3, r.added_region_m3, r.added_region_sigma_m3
        ));
    }
    t
}

/// The monitoring series against truth: per method and epoch, the cumulative region volumes
/// (sums over the consecutive pairs, σ in quadrature, as `changes/series.csv`) beside the
/// cumulative true volumes over each pair's compared cells.
#[derive(Debug, Clone, Serialize)]
pub struct SeriesMetrics {
    /// Method.
    pub method: String,
    /// The epoch the cumulative volumes reach.
    pub epoch: String,
    /// Cumulative true lowering, m³.
    pub true_lowering_m3: f64,
    /// Cumulative reported lowering (regions), m³.
    pub lowering_m3: f64,
    /// Its 1-σ, m³.
    pub lowering_sigma_m3: f64,
    /// Cumulative true raising, m³.
    pub true_raising_m3: f64,
    /// Cumulative reported raising (regions), m³.
    pub raising_m3: f64,
    /// Its 1-σ, m³.
    pub raising_sigma_m3: f64,
    /// (reported − true) / σ for lowering and raising.
    pub z_lowering: f64,
    /// (reported − true) / σ of the raising.
    pub z_raising: f64,
}

/// Cumulative series metrics from the pair metrics of the consecutive epoch pairs.
pub fn evaluate_series(plan: &Plan, pairs: &[ChangeMetrics]) -> Vec<SeriesMetrics> {
    let epochs = plan.site.epochs();
    let series = seachange_core::change_pairs::series_of(&plan.site.changes, &epochs);
    if series.is_empty() || !plan.site.series {
        return Vec::new();
    }
    let consecutive: Vec<String> = series
        .iter()
        .take(epochs.len() - 1)
        .map(|p| p.scope())
        .collect();
    let mut out = Vec::new();
    for method in crate::evaluate::METHODS {
        let (mut acc, mut var) = ([0.0f64; 4], [0.0f64; 2]);
        for (k, scope) in consecutive.iter().enumerate() {
            let Some(r) = pairs
                .iter()
                .find(|r| &r.pair == scope && r.method == method)
            else {
                break;
            };
            acc[0] += r.true_removed_m3;
            acc[1] += r.removed_region_m3;
            acc[2] += r.true_added_m3;
            acc[3] += r.added_region_m3;
            var[0] += r.removed_region_sigma_m3.powi(2);
            var[1] += r.added_region_sigma_m3.powi(2);
            let (sl, sr) = (var[0].sqrt(), var[1].sqrt());
            out.push(SeriesMetrics {
                method: method.to_string(),
                epoch: epochs[k + 1].clone(),
                true_lowering_m3: acc[0],
                lowering_m3: acc[1],
                lowering_sigma_m3: sl,
                true_raising_m3: acc[2],
                raising_m3: acc[3],
                raising_sigma_m3: sr,
                z_lowering: (acc[1] - acc[0]) / sl,
                z_raising: (acc[3] - acc[2]) / sr,
            });
        }
    }
    out
}

/// A plain-text table of the series metrics.
pub fn format_series(rows: &[SeriesMetrics]) -> String {
    let mut t = format!(
        "{:<7} {:<12} {:>24} {:>7} {:>24} {:>7}\n",
        "method", "epoch", "cum. lowering (true)", "z", "cum. raising (true)", "z"
    );
    for r in rows {
        t.push_str(&format!(
            "{:<7} {:<12} {:>8.3}±{:<5.3}({:>7.3}) {:>7.2} {:>8.3}±{:<5.3}({:>7.3}) {:>7.2}\n",
            r.method,
            r.epoch,
            r.lowering_m3,
            r.lowering_sigma_m3,
            r.true_lowering_m3,
            r.z_lowering,
            r.raising_m3,
            r.raising_sigma_m3,
            r.true_raising_m3,
            r.z_raising
        ));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::grid::{Grid, GridSpec};
    use seachange_grid::{ProjectedFrame, RasterBands};

    /// easting = east + 100 m, northing = north + 200 m.
    fn frame() -> ProjectedFrame {
        ProjectedFrame {
            crs: String::new(),
            crs_wkt: String::new(),
            affine: [100.0, 0.0, 1.0, 200.0, 1.0, 0.0],
            residual_m: 0.0,
            extent_m: [0.0; 4],
        }
    }

    /// A 1 m truth terrain over NED [0, 10)² of depth `f(north, east)` at the cell centres.
    fn terrain(f: impl Fn(f64, f64) -> f64) -> Grid<f64> {
        let spec = GridSpec::at_origin(10, 10, 1.0);
        let data = (0..100)
            .map(|i| {
                let (n, e) = spec.center(i / 10, i % 10);
                f(n, e)
            })
            .collect();
        Grid { spec, data }
    }

    /// A projected 3×3 map of 1 m cells whose south-west corner is NED (2, 2).
    fn map_spec() -> GridSpec {
        GridSpec {
            north0_m: 202.0,
            east0_m: 102.0,
            cell_m: 1.0,
            rows: 3,
            cols: 3,
        }
    }

    #[test]
    fn true_change_at_maps_the_cell_centre_to_ned_and_offsets_it() {
        let (from, to) = (terrain(|n, e| 0.1 * n + 0.2 * e), terrain(|_, _| 0.0));
        let t = true_change_at(&map_spec(), (0, 0), &frame(), [0.5, -0.5], &from, &to);
        // Centre (202.5, 102.5) → NED (2.5, 2.5) → minus the offset (2.0, 3.0).
        let want = 0.1 * 2.0 + 0.2 * 3.0;
        assert!(t.is_some_and(|t| (t - want).abs() < 1e-12), "{t:?}");
        let outside = true_change_at(&map_spec(), (2, 2), &frame(), [-9.0, 0.0], &from, &to);
        assert_eq!(outside, None);
        let singular = ProjectedFrame {
            affine: [0.0; 6],
            ..frame()
        };
        assert_eq!(
            true_change_at(&map_spec(), (0, 0), &singular, [0.0; 2], &from, &to),
            None
        );
    }

    #[test]
    fn cell_tally_classifies_by_true_change() {
        let mut t = CellTally::default();
        t.add(0.2, 1.0, 0.01, 0.15, 2.0, Some(0.5)); // changed, detected
        t.add(-0.2, 1.0, 0.01, -0.15, 2.0, None); // changed, wrong sign
        t.add(-0.02, -1.0, 0.01, -0.03, 2.0, Some(1.0)); // subtle, detected
        t.add(0.05, 1.0, 0.01, 0.001, 2.0, None); // stable, false change beyond 1.96 σ
        t.add(0.001, 0.0, 0.01, 0.0, 2.0, None); // stable, quiet
        t.add(0.0, 0.0, 0.01, 0.01, 2.0, None); // between stable and subtle
        assert_eq!(
            (
                t.compared,
                t.changed,
                t.detected,
                t.subtle,
                t.subtle_detected
            ),
            (6, 2, 1, 1, 1)
        );
        assert_eq!((t.stable, t.false_change, t.beyond), (2, 1, 1));
        assert_eq!(t.stable_abs_m, vec![0.05, 0.001]);
        assert_eq!(t.changed_err_m.len(), 2);
        assert!((t.changed_err_m[0] - 0.05).abs() < 1e-12);
        assert!((t.changed_err_m[1] - 0.05).abs() < 1e-12);
        assert_eq!(t.false_by_scale.get("?"), Some(&1));
        assert_eq!(t.subtle_by_scale.get("1.00"), Some(&1));
        assert!((t.true_removed_m3 - 2.0 * (0.15 + 0.03)).abs() < 1e-12);
        assert!((t.true_added_m3 - 2.0 * (0.15 + 0.001 + 0.01)).abs() < 1e-12);
        assert!((t.false_change_m3 - 2.0 * 0.05).abs() < 1e-12);
    }

    #[test]
    fn tally_cells_skips_empty_and_uncovered_cells() {
        let (from, to) = (terrain(|n, _| 0.02 * n), terrain(|_, _| 0.0));
        let s = map_spec();
        let mut change = vec![0.03f32; 9];
        change[4] = f32::NAN;
        let mut class = vec![1.0f32; 9];
        class[1] = f32::NAN;
        let r = RasterBands {
            spec: s,
            crs_wkt: String::new(),
            descriptions: Vec::new(),
            bands: vec![
                change.clone(),
                vec![0.01; 9],
                class.clone(),
                vec![0.0; 9],
                vec![0.5; 9],
            ],
        };
        // Shifted 5.5 m north the top row's centres are beyond the truth's last centre.
        let off = [-5.5, 0.0];
        let (tally, truth) = tally_cells(&r, &frame(), off, &from, &to);
        let mut want = CellTally::default();
        for i in 0..9 {
            let t = true_change_at(&s, (i / 3, i % 3), &frame(), off, &from, &to);
            match t {
                Some(t) if i != 1 && i != 4 => {
                    assert_eq!(truth[i], t as f32);
                    want.add(f64::from(change[i]), class[i], 0.01, t, 1.0, Some(0.5));
                }
                _ => assert!(truth[i].is_nan(), "{i}"),
            }
        }
        assert_eq!(tally.compared, 4);
        assert_eq!(tally, want);
    }

    #[test]
    fn change_metrics_turns_counts_into_fractions() {
        let mut t = CellTally::default();
        t.add(0.2, 1.0, 0.01, 0.15, 2.0, None);
        t.add(0.05, 1.0, 0.01, 0.001, 2.0, Some(0.5));
        t.add(0.001, 0.0, 0.01, 0.0, 2.0, None);
        let budget = serde_json::json!({
            "thresholded": { "lowering": { "volume_m3": 1.5, "volume_sigma_m3": 0.2 } },
            "regions": { "raising": { "volume_m3": 3.0, "volume_sigma_m3": 0.4 } },
        });
        let m = change_metrics("a__b".into(), "slam", t, &budget);
        assert_eq!((m.pair.as_str(), m.method.as_str()), ("a__b", "slam"));
        assert_eq!(
            (m.compared_cells, m.changed_cells, m.stable_cells),
            (3, 1, 2)
        );
        assert_eq!(m.detected_fraction, 1.0);
        assert!(m.subtle_detected_fraction.is_nan(), "no subtle cells");
        assert_eq!(m.false_change_fraction, 0.5);
        assert_eq!(m.stable_beyond_1_96_sigma, 0.5);
        assert_eq!(m.false_change_by_scale.get("0.50"), Some(&0.5));
        assert_eq!((m.removed_m3, m.removed_sigma_m3), (1.5, 0.2));
        assert_eq!((m.added_region_m3, m.added_region_sigma_m3), (3.0, 0.4));
        assert!(m.added_m3.is_nan() && m.removed_region_m3.is_nan());
        assert_eq!(m.stable_abs_p95_m, quantile_sorted(&[0.001, 0.05], 0.95));
        assert!((m.false_change_m3 - 0.1).abs() < 1e-12);
    }
}
