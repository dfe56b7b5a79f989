//! The exhaustive offset search (step 1 of [`register`](super::register)): score maps over
//! integer-cell horizontal offsets, the best offset, and the memory such maps need.

use super::RegistrationParams;
use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use rayon::prelude::*;
use seachange_core::memory::{MemoryBudget, MemoryError, array_bytes};

/// Check the memory of the exhaustive offset searches against `budget`: per registration
/// (one per worker thread) a score map of (2r + 1)² offsets and the second surface resampled
/// on a lattice at least as large, r = radius / cell, for the coarse search
/// (`search_radius_m` at the coarsest of `levels` levels of `cell_m`) and the fine ambiguity
/// search (`fine_ambiguity_radius_m` at `cell_m`).
pub fn check_search_memory(
    p: &RegistrationParams,
    cell_m: f64,
    levels: usize,
    threads: usize,
    budget: &MemoryBudget,
) -> Result<(), MemoryError> {
    let coarse_m = cell_m * f64::from(1u32 << levels.saturating_sub(1).min(31));
    for (key, radius_m, cell, level) in [
        ("search_radius_m", p.search_radius_m, coarse_m, "coarsest"),
        (
            "fine_ambiguity_radius_m",
            p.fine_ambiguity_radius_m,
            cell_m,
            "finest",
        ),
    ] {
        let side = 2.0 * (radius_m / cell).round() + 1.0;
        let bytes = array_bytes(2.0 * side * side * threads.max(1) as f64, 8);
        budget.check(
            &format!(
                "slam registration search: {side:.0} × {side:.0} offsets ({key} = {radius_m} m at the {level} cell {cell} m) × 2 arrays × {threads} threads"
            ),
            bytes,
            &format!("use a smaller [slam.registration] {key} or a larger [slam.submaps] cell_m"),
        )?;
    }
    Ok(())
}
/// The exhaustive search: score map over integer-cell offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchMap {
    /// Half-width of the map, cells.
    pub radius_cells: i64,
    /// Cell size of the searched level, m.
    pub cell_m: f64,
    /// Scores `(2r + 1)²`, row-major over `(i, j) ∈ [−r, r]²` (NaN: too little overlap), m².
    pub score: Vec<f64>,
}

impl SearchMap {
    /// Score at offset `(i, j)` cells, NaN outside the map.
    pub fn at(&self, i: i64, j: i64) -> f64 {
        let w = 2 * self.radius_cells + 1;
        if i.abs() > self.radius_cells || j.abs() > self.radius_cells {
            return f64::NAN;
        }
        self.score[((i + self.radius_cells) * w + (j + self.radius_cells)) as usize]
    }
}

impl SearchMap {
    /// The lowest score within one cell of the centre (the refined offset), if any.
    pub fn best_near_centre(&self) -> Option<(i64, i64, f64)> {
        let mut best: Option<(i64, i64, f64)> = None;
        for i in -1..=1 {
            for j in -1..=1 {
                let s = self.at(i, j);
                if s.is_finite() && best.is_none_or(|(_, _, b)| s < b) {
                    best = Some((i, j, s));
                }
            }
        }
        best
    }
}

/// The lowest score of `map`, ties broken toward the centre (the prior) by a tiny penalty
/// growing with the squared offset; `None` when no offset has enough overlap.
pub fn best_offset(map: &SearchMap) -> Option<(i64, i64)> {
    let mut best: Option<(i64, i64, f64)> = None;
    let rad = map.radius_cells;
    for i in -rad..=rad {
        for j in -rad..=rad {
            let s = map.at(i, j);
            if !s.is_finite() {
                continue;
            }
            let pen = s * (1.0 + 1e-9 * (i * i + j * j) as f64) + 1e-15 * (i * i + j * j) as f64;
            if best.is_none_or(|(_, _, bs)| pen < bs) {
                best = Some((i, j, pen));
            }
        }
    }
    best.map(|(i, j, _)| (i, j))
}

/// The coarse search of [`register`](super::register): `b` against `a` at their coarsest
/// common level (`top`) within `search_radius_m` of the prior, with the overlap minimum
/// scaled down to that level's cells. Returns the map and its best offset.
pub(super) fn coarse_search(
    ac: &HeightField,
    bc: &HeightField,
    top: usize,
    prior: &Pose4,
    p: &RegistrationParams,
) -> (SearchMap, Option<(i64, i64)>) {
    let scale_cells = (1usize << top).pow(2);
    let min_coarse = (p.min_overlap_cells / scale_cells).max(10);
    let map = search(ac, bc, prior, p.search_radius_m, min_coarse, 1);
    let best = best_offset(&map);
    (map, best)
}

/// Score map of `b` (under `prior`) shifted against `a` by every integer-cell offset within
/// `radius_m`: the variance of the height difference over the overlap (at least `min_n`
/// cells; every `stride`-th row and column of `a`), blind to a vertical offset.
pub fn search(
    a: &HeightField,
    b: &HeightField,
    prior: &Pose4,
    radius_m: f64,
    min_n: usize,
    stride: usize,
) -> SearchMap {
    let rad = (radius_m / a.cell_m).round().max(0.0) as i64;
    let (ra, ca) = (a.rows as i64, a.cols as i64);
    let (er, ec) = (ra + 2 * rad, ca + 2 * rad);
    // b resampled at the centres of a's lattice extended by `rad` cells, in a's z.
    let inv = prior.inverse();
    let mut bres = vec![f64::NAN; (er * ec) as usize];
    for r in 0..er {
        for c in 0..ec {
            let x = a.x0_m + ((r - rad) as f64 + 0.5) * a.cell_m;
            let y = a.y0_m + ((c - rad) as f64 + 0.5) * a.cell_m;
            let pb = inv.apply(&[x, y, 0.0]);
            if let Some(s) = b.sample(pb[0], pb[1]) {
                bres[(r * ec + c) as usize] = s.z_m + prior.z_m;
            }
        }
    }
    let st = stride.max(1);
    let cells: Vec<(i64, i64, f64)> = (0..ra)
        .step_by(st)
        .flat_map(|r| (0..ca).step_by(st).map(move |c| (r, c)))
        .filter_map(|(r, c)| {
            let z = a.z_m[(r * ca + c) as usize];
            z.is_finite().then_some((r, c, z))
        })
        .collect();
    // Offsets are independent: rows of the score map run in parallel (thread-count free).
    let score_at = |i: i64, j: i64| {
        // b shifted by (i, j) cells: b's lattice cell (r − i, c − j) lands on a's (r, c).
        let (mut n, mut s1, mut s2) = (0usize, 0.0, 0.0);
        for &(r, c, za) in &cells {
            let zb = bres[((r - i + rad) * ec + c - j + rad) as usize];
            if zb.is_finite() {
                let d = za - zb;
                n += 1;
                s1 += d;
                s2 += d * d;
            }
        }
        if n >= min_n.max(3) {
            let nf = n as f64;
            ((s2 - s1 * s1 / nf) / nf).max(0.0)
        } else {
            f64::NAN
        }
    };
    let score: Vec<f64> = (-rad..=rad)
        .into_par_iter()
        .flat_map_iter(|i| {
            (-rad..=rad)
                .map(move |j| score_at(i, j))
                .collect::<Vec<_>>()
        })
        .collect();
    SearchMap {
        radius_cells: rad,
        cell_m: a.cell_m,
        score,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::tests::{patch, surface, textured};

    fn map(radius_cells: i64, score: impl Fn(i64, i64) -> f64) -> SearchMap {
        let r = radius_cells;
        SearchMap {
            radius_cells: r,
            cell_m: 1.0,
            score: (-r..=r)
                .flat_map(|i| (-r..=r).map(move |j| (i, j)))
                .map(|(i, j)| score(i, j))
                .collect(),
        }
    }

    #[test]
    fn best_offset_is_the_lowest_score_with_ties_toward_the_prior() {
        assert_eq!(
            best_offset(&map(2, |i, j| if (i, j) == (1, -2) { 0.5 } else { 1.0 })),
            Some((1, -2))
        );
        // A flat map: the centre wins, and among equal off-centre scores the nearest.
        assert_eq!(best_offset(&map(2, |_, _| 1.0)), Some((0, 0)));
        let ring = |i: i64, j: i64| if (i, j) == (0, 0) { f64::NAN } else { 1.0 };
        let b = best_offset(&map(2, ring)).unwrap();
        assert_eq!(b.0 * b.0 + b.1 * b.1, 1, "{b:?}");
        assert_eq!(best_offset(&map(2, |_, _| f64::NAN)), None);
        assert!(map(2, |i, j| (10 * i + j) as f64).at(3, 0).is_nan());
    }

    #[test]
    fn search_finds_the_offset_of_a_shifted_surface() {
        let a = surface(&patch(&textured, [0.0, 0.0], 8.0, [0.0; 3], 0.0, 0.0, 1));
        let b = surface(&patch(
            &textured,
            [3.0, 2.0],
            8.0,
            [4.0, 3.0, 0.5],
            0.0,
            0.0,
            2,
        ));
        // At the coarsest level (0.4 m cells) a prior 0.8 m short in x and 0.4 m long in y.
        let prior = Pose4::translation(3.2, 3.4, 0.0);
        let p = RegistrationParams::default();
        let (m, best) = coarse_search(
            &b.levels[2],
            &b.levels[2],
            2,
            &Pose4::translation(0.0, 0.0, 0.0),
            &p,
        );
        assert_eq!(best, Some((0, 0)), "a surface against itself");
        assert!(m.at(0, 0) < 1e-12);
        let (m, best) = coarse_search(&a.levels[2], &b.levels[2], 2, &prior, &p);
        assert_eq!(m.radius_cells, 8);
        assert!((m.cell_m - 0.4).abs() < 1e-12);
        assert_eq!(best, Some((2, -1)), "{m:?}");
        // Blind to a vertical offset.
        let lifted = Pose4 { z_m: 1.0, ..prior };
        let (m2, _) = coarse_search(&a.levels[2], &b.levels[2], 2, &lifted, &p);
        assert!((m2.at(2, -1) - m.at(2, -1)).abs() < 1e-9);
    }

    #[test]
    fn best_near_centre_looks_one_cell_around() {
        let m = map(3, |i, j| {
            if (i, j) == (3, 3) {
                0.0
            } else {
                (i * i + (j - 1) * (j - 1)) as f64 + 1.0
            }
        });
        assert_eq!(m.best_near_centre(), Some((0, 1, 1.0)));
    }
}
