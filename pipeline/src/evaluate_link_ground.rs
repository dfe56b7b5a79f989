//! The merge's inter-session links over truly changed ground (`evaluation_links.json` →
//! `changed_ground`): does changed ground pull the alignment?
//!
//! `merge/submap_links.csv` gives each link's overlap — the 0.1 m cells both submaps cover —
//! as a cell count and bounds in site NED. Inside the bounds, at the centres of that lattice
//! where both sessions' merged maps have data, the true change (as [`crate::evaluate_mask`]
//! samples it) is read: `|Δ| ≥ 5 cm` is changed ground, and the merge's mask says whether the
//! cell was left out of the registration. A link is **on changed ground** when at least one of
//! its cells changed, and **protected** when the joint solve rejected it or at least
//! [`PROTECTED_MASKED_FRACTION`] of its changed cells were masked (the registration never saw
//! them: down-weighted to zero). The bounds are a box about the true overlap, so a link's cells
//! are a superset of its overlap and the count of links on changed ground errs high.

use crate::evaluate_mask::{CHANGED_M, MaskTruth, PairTruth};
use crate::plan::Plan;
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_merge::link_overlap::OVERLAP_CELL_M;
use serde::Serialize;

/// Share of a link's truly changed cells that must be masked for it to count as protected.
pub const PROTECTED_MASKED_FRACTION: f64 = 0.95;

/// The links' changed ground against truth.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ChangedGround {
    /// Links scored (both sessions with truth and merged maps, a non-empty overlap).
    pub links_scored: usize,
    /// Of them, on truly changed ground (≥ 1 cell with |Δ| ≥ 5 cm).
    pub on_changed_ground: usize,
    /// Of those, rejected by the joint solve's gate.
    pub rejected: usize,
    /// Of those, kept with ≥ [`PROTECTED_MASKED_FRACTION`] of their changed cells masked.
    pub masked: usize,
    /// Of those kept, every changed cell masked.
    pub fully_masked: usize,
    /// `(rejected + masked) / on_changed_ground` (NaN without such links).
    pub protected_fraction: f64,
    /// Largest share of an accepted link's cells that is changed and unmasked (what could
    /// pull it).
    pub worst_unmasked_changed_share: f64,
    /// The unprotected links, for inspection.
    pub unprotected: Vec<UnprotectedLink>,
}

/// A link on changed ground that was neither rejected nor masked enough.
#[derive(Debug, Clone, Serialize)]
pub struct UnprotectedLink {
    /// Session a and its submap.
    pub session_a: String,
    /// Submap id in session a.
    pub submap_a: u32,
    /// Session b.
    pub session_b: String,
    /// Submap id in session b.
    pub submap_b: u32,
    /// Cells sampled in the link's bounds.
    pub cells: u32,
    /// Of them truly changed.
    pub changed: u32,
    /// Of the changed, masked.
    pub changed_masked: u32,
}

/// One link's cells: `(sampled, changed, changed and masked)`.
fn link_cells(mt: &MaskTruth, pair: &PairTruth, bounds: [f64; 4]) -> (u32, u32, u32) {
    let steps = |lo: f64, hi: f64| ((hi - lo) / OVERLAP_CELL_M).round().max(0.0) as usize;
    let (rows, cols) = (steps(bounds[0], bounds[2]), steps(bounds[1], bounds[3]));
    let (mut cells, mut changed, mut masked) = (0, 0, 0);
    for i in 0..rows {
        for j in 0..cols {
            let n = bounds[0] + (i as f64 + 0.5) * OVERLAP_CELL_M;
            let e = bounds[1] + (j as f64 + 0.5) * OVERLAP_CELL_M;
            let (easting, northing) = pair.frame.to_projected(n, e);
            if !pair.in_both(northing, easting) {
                continue;
            }
            let Some(t) = pair.change_at(northing, easting) else {
                continue;
            };
            cells += 1;
            if t.abs() >= CHANGED_M {
                changed += 1;
                masked += u32::from(mt.masked(northing, easting));
            }
        }
    }
    (cells, changed, masked)
}

/// Score every link of `merge/submap_links.csv` on the ground under it; `None` without the
/// file's overlap columns, a mask or truth.
pub fn changed_ground(plan: &Plan, mt: &MaskTruth) -> Option<ChangedGround> {
    use seachange_core::layout::merge_submap_links as l;
    let rows = read_csv_columns(
        &plan.site.output_dir.join("merge").join(l::FILE),
        &[
            l::SESSION_A,
            l::SUBMAP_A,
            l::SESSION_B,
            l::SUBMAP_B,
            l::STATUS,
            l::OVERLAP_NORTH_MIN_M,
            l::OVERLAP_EAST_MIN_M,
            l::OVERLAP_NORTH_MAX_M,
            l::OVERLAP_EAST_MAX_M,
        ],
    )
    .ok()?;
    let mut g = ChangedGround::default();
    for r in &rows {
        let Some(pair) = mt
            .pairs
            .iter()
            .find(|p| (p.a == r[0] && p.b == r[2]) || (p.a == r[2] && p.b == r[0]))
        else {
            continue;
        };
        let bounds = [number(&r[5]), number(&r[6]), number(&r[7]), number(&r[8])];
        if !bounds.iter().all(|v| v.is_finite()) {
            continue;
        }
        let (cells, changed, masked) = link_cells(mt, pair, bounds);
        if cells == 0 {
            continue;
        }
        g.links_scored += 1;
        let accepted = r[4] == "accepted";
        if accepted {
            let share = f64::from(changed - masked) / f64::from(cells);
            g.worst_unmasked_changed_share = g.worst_unmasked_changed_share.max(share);
        }
        if changed == 0 {
            continue;
        }
        g.on_changed_ground += 1;
        if !accepted {
            g.rejected += 1;
        } else if f64::from(masked) >= PROTECTED_MASKED_FRACTION * f64::from(changed) {
            g.masked += 1;
            g.fully_masked += usize::from(masked == changed);
        } else {
            g.unprotected.push(UnprotectedLink {
                session_a: r[0].clone(),
                submap_a: number(&r[1]) as u32,
                session_b: r[2].clone(),
                submap_b: number(&r[3]) as u32,
                cells,
                changed,
                changed_masked: masked,
            });
        }
    }
    g.protected_fraction = if g.on_changed_ground > 0 {
        (g.rejected + g.masked) as f64 / g.on_changed_ground as f64
    } else {
        f64::NAN
    };
    Some(g)
}

/// One line of text.
pub fn format_changed_ground(g: &ChangedGround) -> String {
    format!(
        "merge submap links on truly changed ground (|Δ| ≥ 5 cm): {} of {} scored; rejected {}, masked ≥ {:.0} % {} (all {}): protected {:.1} %; worst unmasked changed share of an accepted link {:.2} %\n",
        g.on_changed_ground,
        g.links_scored,
        g.rejected,
        100.0 * PROTECTED_MASKED_FRACTION,
        g.masked,
        g.fully_masked,
        100.0 * g.protected_fraction,
        100.0 * g.worst_unmasked_changed_share
    )
}
