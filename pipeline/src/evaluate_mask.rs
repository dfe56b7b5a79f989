//! Does changed ground stay out of the merge's alignment? (`evaluation_mask.json`)
//!
//! Every registration the merge makes — the rigid session-pair links and the non-rigid
//! inter-session submap links — leaves out the cells of `merge/mask.tif` (band 1: the
//! iterative change mask, band 2: the user's zones). So a link over truly changed ground is
//! protected exactly where that ground is masked. Per pair of sessions, over the cells of the
//! mask's lattice where both sessions' merged bathymetry has data, with the true change
//! `Δ = terrain(epoch b) − terrain(epoch a)` sampled at the cell (moved by the merged frame's
//! mean offset from truth, as the change evaluation does):
//!
//! * `changed_cells` (|Δ| ≥ [`CHANGED_M`], the threshold) and the fraction of them
//!   masked — what the alignment could have been pulled by and was not;
//! * `stable_cells` (|Δ| < [`STABLE_M`]) and the fraction of them masked — stable ground the
//!   alignment gave up.

use crate::cache::StatCache;
use crate::engine;
use crate::evaluate::{SessionEvaluation, session_truth, truth_frame};
use crate::plan::Plan;
use serde::Serialize;

/// True change counted as changed ground, m.
pub const CHANGED_M: f64 = 0.05;
/// True change below which ground is stable, m.
pub const STABLE_M: f64 = 0.01;

/// One session pair's mask against truth.
#[derive(Debug, Clone, Serialize)]
pub struct MaskMetrics {
    /// Session a.
    pub a: String,
    /// Session b.
    pub b: String,
    /// Mask cells where both sessions' merged maps have data.
    pub overlap_cells: u64,
    /// Of them, truly changed by at least [`CHANGED_M`].
    pub changed_cells: u64,
    /// Fraction of the changed cells that are masked (NaN without changed cells).
    pub changed_masked_fraction: f64,
    /// Of the overlap, truly stable (below [`STABLE_M`]).
    pub stable_cells: u64,
    /// Fraction of the stable cells that are masked.
    pub stable_masked_fraction: f64,
}

/// Band 1 of a bathymetry GeoTIFF as a has-data test on projected coordinates.
pub struct Coverage(seachange_grid::RasterBands);

impl Coverage {
    /// Band 1 of the GeoTIFF at `path`; `None` when it does not read.
    pub fn read(path: &std::path::Path) -> Option<Coverage> {
        seachange_grid::read_geotiff(path).ok().map(Coverage)
    }
    /// The raster has a finite value at site-CRS `(northing, easting)`.
    pub fn has_data(&self, northing: f64, easting: f64) -> bool {
        self.0
            .spec
            .index(northing, easting)
            .and_then(|i| self.0.bands.first()?.get(i))
            .is_some_and(|v| v.is_finite())
    }
}

/// The merge's mask raster and, per session pair, what truly changed: the shared context of
/// the mask's and the links' scores against truth.
pub struct MaskTruth {
    /// `merge/mask.tif` (band 1 changed, band 2 user zones).
    pub mask: seachange_grid::RasterBands,
    /// Every session pair with truth and merged grids.
    pub pairs: Vec<PairTruth>,
}

/// One session pair: both merged maps' coverage and the true change between their epochs.
pub struct PairTruth {
    /// Session a.
    pub a: String,
    /// Session b.
    pub b: String,
    /// Has-data of a's and b's merged bathymetry.
    grids: [Coverage; 2],
    before: seachange_core::grid::Grid<f64>,
    after: seachange_core::grid::Grid<f64>,
    /// The truth's NED ↔ site CRS.
    pub frame: seachange_grid::ProjectedFrame,
    offset_m: [f64; 2],
}

impl PairTruth {
    /// True change `terrain(epoch b) − terrain(epoch a)` at site-CRS `(northing, easting)`,
    /// moved by the merged frame's mean offset from truth (as the change evaluation does).
    pub fn change_at(&self, northing: f64, easting: f64) -> Option<f64> {
        let (n, e) = self.frame.to_ned(easting, northing)?;
        let (n, e) = (n - self.offset_m[0], e - self.offset_m[1]);
        let t = self.after.sample_bilinear(n, e) - self.before.sample_bilinear(n, e);
        t.is_finite().then_some(t)
    }
    /// Both merged maps have data at `(northing, easting)`.
    pub fn in_both(&self, northing: f64, easting: f64) -> bool {
        self.grids.iter().all(|g| g.has_data(northing, easting))
    }
}

impl MaskTruth {
    /// `None` without a mask or engine state; pairs without truth or grids are left out.
    pub fn load(plan: &Plan, evals: &[SessionEvaluation]) -> Option<MaskTruth> {
        let out = &plan.site.output_dir;
        let mask = seachange_grid::read_geotiff(
            &out.join("merge")
                .join(seachange_core::layout::products::MERGE_MASK_TIF),
        )
        .ok()?;
        let stat = StatCache::load(out);
        let statuses = engine::decide(plan, &stat, &[]).ok()?;
        let sessions = &plan.site.sessions;
        let mut pairs = Vec::new();
        for (i, sa) in sessions.iter().enumerate() {
            for sb in &sessions[i + 1..] {
                if let Some(p) = pair_truth(plan, &statuses, evals, sa, sb) {
                    pairs.push(p);
                }
            }
        }
        Some(MaskTruth { mask, pairs })
    }

    /// The mask flags site-CRS `(northing, easting)` (either band).
    pub fn masked(&self, northing: f64, easting: f64) -> bool {
        self.mask
            .spec
            .index(northing, easting)
            .is_some_and(|k| masked_cell(&self.mask, k))
    }
}

fn pair_truth(
    plan: &Plan,
    statuses: &[engine::NodeStatus],
    evals: &[SessionEvaluation],
    sa: &seachange_core::config::Session,
    sb: &seachange_core::config::Session,
) -> Option<PairTruth> {
    let out = &plan.site.output_dir;
    let ta = session_truth(plan, statuses, sa.name()).ok()?;
    let tb = session_truth(plan, statuses, sb.name()).ok()?;
    let before = tb.terrain(&ta.meta.epoch).ok()?.clone();
    let after = tb.terrain(&tb.meta.epoch).ok()?.clone();
    let frame = truth_frame(plan, &before).ok()?;
    let grid = |s: &str| {
        Coverage::read(
            &out.join("sessions")
                .join(s)
                .join(seachange_core::layout::products::bathymetry_tif("merged")),
        )
    };
    Some(PairTruth {
        a: sa.name().to_string(),
        b: sb.name().to_string(),
        grids: [grid(sa.name())?, grid(sb.name())?],
        before,
        after,
        frame,
        offset_m: crate::evaluate_change::side_offset(evals, &[sa], "merged"),
    })
}

/// Score the merge's mask for every session pair of `mt`.
pub fn evaluate_mask(mt: &MaskTruth) -> Vec<MaskMetrics> {
    mt.pairs
        .iter()
        .map(|p| {
            let truth = |northing: f64, easting: f64| p.change_at(northing, easting);
            score(&p.a, &p.b, &mt.mask, [&p.grids[0], &p.grids[1]], &truth)
        })
        .collect()
}

/// Cell `k` of `merge/mask.tif` is masked (either band: changed ground or a user zone).
fn masked_cell(mask: &seachange_grid::RasterBands, k: usize) -> bool {
    mask.bands.iter().any(|band| band.get(k) == Some(&1.0))
}

fn score(
    a: &str,
    b: &str,
    mask: &seachange_grid::RasterBands,
    grids: [&Coverage; 2],
    truth: &dyn Fn(f64, f64) -> Option<f64>,
) -> MaskMetrics {
    let s = mask.spec;
    let (mut overlap, mut changed, mut changed_masked, mut stable, mut stable_masked) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    for row in 0..s.rows {
        for col in 0..s.cols {
            let (northing, easting) = s.center(row, col);
            if !grids.iter().all(|g| g.has_data(northing, easting)) {
                continue;
            }
            let Some(t) = truth(northing, easting) else {
                continue;
            };
            let k = row * s.cols + col;
            let masked = masked_cell(mask, k);
            overlap += 1;
            if t.abs() >= CHANGED_M {
                changed += 1;
                changed_masked += u64::from(masked);
            } else if t.abs() < STABLE_M {
                stable += 1;
                stable_masked += u64::from(masked);
            }
        }
    }
    let frac = |k: u64, n: u64| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
    MaskMetrics {
        a: a.to_string(),
        b: b.to_string(),
        overlap_cells: overlap,
        changed_cells: changed,
        changed_masked_fraction: frac(changed_masked, changed),
        stable_cells: stable,
        stable_masked_fraction: frac(stable_masked, stable),
    }
}

/// A plain-text table.
pub fn format_mask(rows: &[MaskMetrics]) -> String {
    let mut s = String::from(
        "merge change mask against truth (changed = |Δ| ≥ 5 cm, stable = |Δ| < 1 cm):\n  pair                         overlap   changed  masked   stable  masked\n",
    );
    for r in rows {
        s.push_str(&format!(
            "  {:<28} {:>8} {:>8} {:>6.1}% {:>8} {:>6.2}%\n",
            format!("{} / {}", r.a, r.b),
            r.overlap_cells,
            r.changed_cells,
            100.0 * r.changed_masked_fraction,
            r.stable_cells,
            100.0 * r.stable_masked_fraction
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::grid::GridSpec;

    fn raster(value: f32, bands: usize) -> seachange_grid::RasterBands {
        let spec = GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 1.0,
            rows: 4,
            cols: 4,
        };
        seachange_grid::RasterBands {
            spec,
            crs_wkt: String::new(),
            descriptions: vec![String::new(); bands],
            bands: vec![vec![value; 16]; bands],
        }
    }

    #[test]
    fn counts_masked_change_inside_both_maps_only() {
        // Mask: cells of column 0 flagged changed (band 1), column 3 in a user zone (band 2).
        let mut mask = raster(0.0, 2);
        for r in 0..4 {
            mask.bands[0][r * 4] = 1.0;
            mask.bands[1][r * 4 + 3] = 1.0;
        }
        let ga = Coverage(raster(5.0, 1));
        let mut gb = Coverage(raster(5.0, 1));
        // Session b has no data in row 3.
        for c in 0..4 {
            gb.0.bands[0][12 + c] = f32::NAN;
        }
        // Truth: columns 0 and 1 changed by 10 cm, 2 and 3 stable.
        let truth = |_n: f64, e: f64| Some(if e < 2.0 { 0.1 } else { 0.0 });
        let m = score("a", "b", &mask, [&ga, &gb], &truth);
        assert_eq!(m.overlap_cells, 12);
        assert_eq!(m.changed_cells, 6);
        assert!((m.changed_masked_fraction - 0.5).abs() < 1e-12);
        assert_eq!(m.stable_cells, 6);
        assert!((m.stable_masked_fraction - 0.5).abs() < 1e-12);
    }
}
