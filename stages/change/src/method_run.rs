//! One method of one pair, from its two grid folders to its written files: read both grids,
//! align (or trust the merge), difference, occupancy, write `difference_<m>.tif`,
//! `occupancy_<m>.tif`, `histogram_<m>.csv`, `budget_<m>.json`. Methods are independent, so
//! the stage runs them in parallel, reads and writes included.

use crate::align::{Alignment, align};
use crate::difference::{MethodResult, difference};
use crate::error::ChangeError;
use crate::occupancy::{Footprint, TrackPoint, occupancy_s};
use crate::output::{
    budget_json, write_difference, write_histogram, write_mdc, write_method_json, write_occupancy,
};
use crate::params::ChangeParams;
use crate::sigma::RelativeTerms;
use crate::surfaces::{SessionGrid, pair_grid, read_session_grid};
use crate::zones::Zone;
use rayon::prelude::*;
use seachange_core::memory::{MemoryBudget, MemoryError, array_bytes};
use seachange_core::methods::NavMethod;
use seachange_grid::ProjectedFrame;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// What one method needs, resolved by the stage.
#[derive(Debug, Clone)]
pub struct Job {
    /// The method.
    pub method: NavMethod,
    /// Grid artifact folders of `from` and `to`.
    pub grid_dirs: [PathBuf; 2],
    /// For merged: the relative σ and its source (`merge_link`, `merge_relative` or
    /// `merge_anchors`).
    pub merged_sigma: Option<([f64; 3], &'static str)>,
    /// For dr, aided and slam: the merge's placement of `to` relative to `from` (the shift
    /// to add to `to`), the alignment's starting point; `None`: a global search.
    pub guess_ned_m: Option<[f64; 3]>,
    /// Each side's session tracks for the occupancy map (one per session of the side; None:
    /// not available).
    pub tracks: Option<[Vec<Vec<TrackPoint>>; 2]>,
}

/// Seconds over each cell of the pair lattice, `from` then `to`.
type Occupancy = [Vec<f32>; 2];

/// What the stage needs back.
#[derive(Debug)]
pub struct Done {
    /// The method's full result.
    pub result: MethodResult,
    /// The summary entry `changes.<pair>.<method>`.
    pub headline: Value,
    /// Files written in the artifact folder.
    pub files: Vec<String>,
}

/// Where the outputs go and how they are georeferenced.
#[derive(Debug, Clone, Copy)]
pub struct Destination<'a> {
    /// The stage's artifact folder.
    pub dir: &'a Path,
    /// The site CRS as configured.
    pub crs: &'a str,
    /// The pair scope `<from>__<to>`.
    pub pair: &'a str,
}

fn horizontal(s: &[f64; 3]) -> f64 {
    ((s[0] * s[0] + s[1] * s[1]) / 2.0).sqrt()
}

/// The summary entry of a method.
pub fn headline(r: &MethodResult) -> Value {
    let s = &r.statistics;
    let n = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    let mut h = json!({
        "alignment": r.alignment.status,
        "shift_ned_m": r.alignment.shift_ned_m.iter().map(|&v| n(v)).collect::<Vec<_>>(),
        "compared_cells": s.compared_cells,
        "flagged_fraction": n(s.flagged_fraction),
        "stable_abs_median_m": n(s.stable_abs_median_m),
        "stable_abs_p95_m": n(s.stable_abs_p95_m),
        "beyond_1_96_sigma": n(s.beyond_1_96_sigma),
        "thresholded": budget_json(&r.budget_thresholded),
        "regions": budget_json(&r.budget_regions),
    });
    if let Some(u) = r.interpolated {
        h["interpolated_cells"] = json!(u.cells);
    }
    h
}

/// Per-cell arrays of the change computation on the common grid (difference, σ terms,
/// significance, probability, MDC, occupancy, classes, ...), counted as 8 bytes each, plus one
/// byte per block scale for the multi-scale flags: an upper estimate for the memory budget.
const CHANGE_ARRAYS_PER_CELL: usize = 16;

/// Check the common grid's arrays against `budget`.
pub fn check_change_memory(
    spec: &seachange_core::grid::GridSpec,
    block_scales: usize,
    budget: &MemoryBudget,
) -> Result<(), MemoryError> {
    let cells = spec.rows as f64 * spec.cols as f64;
    budget.check(
        &format!(
            "common grid of {} × {} cells at {} m × {CHANGE_ARRAYS_PER_CELL} arrays",
            spec.rows, spec.cols, spec.cell_m
        ),
        array_bytes(cells, CHANGE_ARRAYS_PER_CELL * 8 + block_scales),
        "use a larger [grid] cell_m (change works on the grid stage's cells)",
    )
}

/// Difference two grids: the alignment (merged maps are trusted with a direct merge link or a
/// relative σ of the joint solve within a few centimetres; otherwise their relative placement
/// rests on the anchors' priors, possibly metres, so they are aligned rigidly like the
/// single-session methods), the common lattice, the
/// error model and everything downstream, and the occupancy maps.
fn compute(
    job: &Job,
    grids: (&SessionGrid, &SessionGrid),
    p: &ChangeParams,
    zones: &[Zone],
    pair: &str,
) -> Result<(MethodResult, Option<Occupancy>), ChangeError> {
    let (from, to) = grids;
    let alignment = match job.merged_sigma {
        Some((s, source)) if crate::stage::merged_frame_trusted(source) => {
            Alignment::identity(s, source)
        }
        _ => align(from, to, p.search_radius_m, job.guess_ned_m),
    };
    let grid = pair_grid(from, to, alignment.shift_ned_m).ok_or_else(|| ChangeError::Input {
        pair: pair.to_string(),
        method: job.method.name.to_string(),
        message: "the two grids do not overlap (or their cell sizes differ)".into(),
    })?;
    let budget = MemoryBudget::from_env();
    budget
        .and_then(|b| check_change_memory(&grid.spec, p.block_scales_m.len(), &b))
        .map_err(|source| ChangeError::Memory {
            pair: pair.to_string(),
            method: job.method.name.to_string(),
            source,
        })?;
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    let relative = RelativeTerms {
        horizontal_m: finite(horizontal(&alignment.sigma_ned_m)),
        vertical_m: finite(alignment.sigma_ned_m[2]),
        environment_m: p.tide_residual_m.hypot(0.01 * p.barometer_residual_hpa),
    };
    let footprint = Footprint {
        radius_m: p.occupancy_radius_m,
        max_altitude_m: p.occupancy_max_altitude_m,
    };
    let shift = [alignment.shift_ned_m[0], alignment.shift_ned_m[1]];
    let occupancy = job.tracks.as_ref().map(|[tf, tt]| {
        // A side's seconds are the sum over its sessions (each timed along its own track).
        let of = |ts: &[Vec<TrackPoint>], g: &SessionGrid, s: [f64; 2]| {
            let mut acc = vec![0f32; grid.spec.len()];
            for t in ts {
                let o = occupancy_s(t, &g.spec, &g.cells.elevation_m, &grid.spec, s, footprint);
                for (a, v) in acc.iter_mut().zip(o) {
                    *a += v;
                }
            }
            acc
        };
        [of(tf, from, [0.0; 2]), of(tt, to, shift)]
    });
    Ok((difference(&grid, alignment, relative, p, zones), occupancy))
}

/// Read, compute and write one method.
pub fn process(
    job: &Job,
    p: &ChangeParams,
    zones: &[Zone],
    dest: Destination<'_>,
) -> Result<Done, ChangeError> {
    let m = job.method.name;
    let read = |d: &Path| read_session_grid(d, m, p.use_interpolated);
    let (from, to) = match (read(&job.grid_dirs[0]), read(&job.grid_dirs[1])) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            return Err(ChangeError::Missing {
                pair: dest.pair.to_string(),
                method: m.to_string(),
                message: e,
            });
        }
    };
    let (r, occupancy) = compute(job, (&from, &to), p, zones, dest.pair)?;
    let frame = from.frame(dest.crs);
    let files = write_outputs(dest.dir, m, &r, &frame, occupancy.as_ref())?;
    let mut head = headline(&r);
    if let Some(occ) = &occupancy {
        let max = |v: &[f32]| v.iter().copied().fold(0f32, f32::max);
        head["occupancy_max_s"] = json!([max(&occ[0]), max(&occ[1])]);
    }
    Ok(Done {
        result: r,
        headline: head,
        files,
    })
}

/// One output file's writer.
type Writer<'a> = Box<dyn Fn(&Path) -> Result<(), ChangeError> + Send + Sync + 'a>;

/// Write one method's files into `dir` (`difference_<m>.tif`, `histogram_<m>.csv`,
/// `budget_<m>.json`, `mdc_<m>.tif`, and `occupancy_<m>.tif` with an occupancy map), the
/// files in parallel; returns their names in that order.
pub fn write_outputs(
    dir: &Path,
    m: &str,
    r: &MethodResult,
    frame: &ProjectedFrame,
    occupancy: Option<&Occupancy>,
) -> Result<Vec<String>, ChangeError> {
    let mut writers: Vec<(String, Writer<'_>)> = vec![
        (
            seachange_core::layout::products::difference_tif(m),
            Box::new(move |p| Ok(write_difference(p, r, frame)?)),
        ),
        (
            seachange_core::layout::products::histogram_csv(m),
            Box::new(move |p| Ok(write_histogram(p, &r.histogram)?)),
        ),
        (
            seachange_core::layout::products::budget_json(m),
            Box::new(move |p| Ok(write_method_json(p, r)?)),
        ),
        (
            seachange_core::layout::products::mdc_tif(m),
            Box::new(move |p| Ok(write_mdc(p, r, frame)?)),
        ),
    ];
    if let Some(occ) = occupancy {
        writers.push((
            seachange_core::layout::products::occupancy_tif(m),
            Box::new(move |p| Ok(write_occupancy(p, &r.spec, frame, occ)?)),
        ));
    }
    writers
        .par_iter()
        .map(|(name, write)| write(&dir.join(name)))
        .collect::<Result<Vec<()>, ChangeError>>()?;
    Ok(writers.into_iter().map(|(name, _)| name).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::grid::GridSpec;

    #[test]
    fn change_memory_counts_cells_arrays_and_scales() {
        let spec = GridSpec::at_origin(1000, 500, 0.05);
        // 500 000 cells × (16 × 8 + 4) B = 66 MB.
        assert!(check_change_memory(&spec, 4, &MemoryBudget::bytes(66_000_000)).is_ok());
        let e = check_change_memory(&spec, 4, &MemoryBudget::bytes(65_999_999))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("common grid of 1000 × 500 cells at 0.05 m"),
            "{e}"
        );
        assert!(e.contains("use a larger [grid] cell_m"), "{e}");
    }
}
