//! How far apart two sessions' maps sit *where they overlap* (`evaluation_relative.json` →
//! `overlap_horizontal_m`).
//!
//! The relative offset of [`crate::evaluate::relative_offsets`] differences whole-dive mean
//! errors. Where one session covers ground the other never saw, its mean error there is its
//! own internal shape, which no inter-session information can observe, and it is not what a
//! change map of the pair shows. The overlap offset differences the mean errors of the pings
//! that lie over the other session's map:
//!
//! ```text
//! ō_a = mean over pings i of a with a position over b's map of (p̂ᵢ − pᵢ)   (north, east)
//! ō_b = likewise for b over a's map;   overlap offset = |ō_b − ō_a|
//! ```
//!
//! with p̂ the method's navigation, p the truth and "over the map" the method's own
//! `bathymetry_<method>.tif` having data at the ping's estimated position (at least
//! [`MIN_PINGS`] pings on each side, else null).

use crate::cache::StatCache;
use crate::engine;
use crate::evaluate::{RelativeOffset, session_truth, truth_frame};
use crate::evaluate_mask::Coverage;
use crate::plan::Plan;
use seachange_core::methods::NavMethod;
use seachange_core::navtable::NavTable;
use seachange_grid::ProjectedFrame;
use seachange_sim::Truth;
use std::collections::BTreeMap;

/// Fewest pings over the other session's map for an overlap offset.
pub const MIN_PINGS: usize = 20;

/// Mean horizontal error of the rows `rows` of `nav` whose estimated position (north, east)
/// is `over` the other map, against `truth_at(time)` → true (north, east); and their count
/// (NaN without any). Rows past the table's end are left out.
pub(crate) fn mean_error_over(
    nav: &NavTable,
    rows: std::ops::Range<usize>,
    truth_at: &dyn Fn(f64) -> Option<[f64; 2]>,
    over: &dyn Fn(f64, f64) -> bool,
) -> ([f64; 2], usize) {
    let (mut acc, mut n) = ([0.0; 2], 0usize);
    for i in rows.start..rows.end.min(nav.len()) {
        let (Some(p), Some(t)) = (nav.pose(i), truth_at(nav.time_s[i])) else {
            continue;
        };
        let e = [p.north_m - t[0], p.east_m - t[1]];
        if e.iter().all(|v| v.is_finite()) && over(p.north_m, p.east_m) {
            acc[0] += e[0];
            acc[1] += e[1];
            n += 1;
        }
    }
    (acc.map(|v| if n > 0 { v / n as f64 } else { f64::NAN }), n)
}

/// [`mean_error_over`] against a simulator truth and a grid's coverage.
fn session_error_over(
    nav: &NavTable,
    truth: &Truth,
    frame: &ProjectedFrame,
    other: &Coverage,
) -> ([f64; 2], usize) {
    let truth_at = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m]);
    let over = |n: f64, e: f64| {
        let (easting, northing) = frame.to_projected(n, e);
        other.has_data(northing, easting)
    };
    mean_error_over(nav, 0..nav.len(), &truth_at, &over)
}

/// Fill `overlap_horizontal_m` and `overlap_pings` of every row of `rel` whose sessions have
/// truth, navigation and a grid under the row's method; the others keep null.
pub fn attach_overlap_offsets(plan: &Plan, rel: &mut [RelativeOffset]) {
    let out = &plan.site.output_dir;
    let stat = StatCache::load(out);
    let Ok(statuses) = engine::decide(plan, &stat, &[]) else {
        return;
    };
    let truths: BTreeMap<&str, Truth> = plan
        .site
        .sessions
        .iter()
        .filter_map(|s| Some((s.name(), session_truth(plan, &statuses, s.name()).ok()?)))
        .collect();
    let Some(frame) = truths
        .values()
        .find_map(|t| truth_frame(plan, &t.terrains.first()?.1).ok())
    else {
        return;
    };
    let session = |s: &str, m: &NavMethod| {
        let dir = out.join("sessions").join(s);
        let nav = NavTable::read_csv(&dir.join(m.nav_file)).ok()?;
        let grid =
            Coverage::read(&dir.join(seachange_core::layout::products::bathymetry_tif(m.name)))?;
        Some((nav, grid))
    };
    for r in rel.iter_mut() {
        let Some(m) = NavMethod::by_name(&r.method) else {
            continue;
        };
        let (Some(ta), Some(tb)) = (truths.get(r.a.as_str()), truths.get(r.b.as_str())) else {
            continue;
        };
        let (Some((na, ga)), Some((nb, gb))) = (session(&r.a, &m), session(&r.b, &m)) else {
            continue;
        };
        let (ea, ka) = session_error_over(&na, ta, &frame, &gb);
        let (eb, kb) = session_error_over(&nb, tb, &frame, &ga);
        r.overlap_pings = Some([ka, kb]);
        if ka >= MIN_PINGS && kb >= MIN_PINGS {
            let d = [eb[0] - ea[0], eb[1] - ea[1]];
            r.overlap_error_ne_m = Some(d);
            r.overlap_horizontal_m = Some(d[0].hypot(d[1]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_pings_over_the_other_map_count() {
        // A line east along north = 0; the estimate is 1 cm north of truth west of east = 5 and
        // 1 m north beyond, where the other map has no data.
        let mut nav = NavTable::default();
        for i in 0..10 {
            let north = if i < 5 { 0.01 } else { 1.0 };
            nav.push(i as f64, [north, i as f64, 5.0], [0.0; 3], [0.1; 3]);
        }
        let truth_at = |t: f64| Some([0.0, t]);
        let over = |_n: f64, e: f64| e < 4.5;
        let (e, k) = mean_error_over(&nav, 0..nav.len(), &truth_at, &over);
        assert_eq!(k, 5);
        assert!((e[0] - 0.01).abs() < 1e-12 && e[1].abs() < 1e-12, "{e:?}");
        let (e, k) = mean_error_over(&nav, 0..nav.len(), &truth_at, &|_, _| false);
        assert_eq!(k, 0);
        assert!(e[0].is_nan());
    }
}
