//! Candidate pairs: non-consecutive submaps whose footprints overlap under the current
//! estimate, allowing for its uncertainty.
//!
//! The footprint of a submap is the set of non-empty cells of its coarsest surface level.
//! For a pair (a, b) with relative horizontal 1-σ `σ_ab`, each footprint cell of b is mapped
//! into a's level frame under the current estimate and counts as overlapping when a's
//! footprint has a cell within `k·σ_ab` of it (a summed-area table of a's mask answers each
//! query in O(1)). The overlap fraction is the count over the smaller footprint; pairs at or
//! above `min_overlap_fraction` are candidates. The dilation makes detection conservative:
//! a pair that *could* overlap at the stated confidence is tried, and registration decides.

use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use crate::submaps::Submap;
use rayon::prelude::*;
use seachange_core::summed_area::SummedArea;
use serde::{Deserialize, Serialize};

/// Pair detection parameters (`[slam.pairs]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PairParams {
    /// Minimum footprint overlap, as a fraction of the smaller footprint.
    pub min_overlap_fraction: f64,
    /// Footprints are dilated by this many relative 1-σ.
    pub sigma_multiplier: f64,
    /// Upper bound of the dilation, m.
    pub max_dilation_m: f64,
}

impl Default for PairParams {
    fn default() -> Self {
        PairParams {
            min_overlap_fraction: 0.3,
            sigma_multiplier: 3.0,
            max_dilation_m: 3.0,
        }
    }
}

/// A candidate pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Earlier submap.
    pub a: usize,
    /// Later submap (`b > a + 1`).
    pub b: usize,
    /// Overlap fraction under the current estimate with the uncertainty dilation.
    pub overlap_fraction: f64,
}

/// A footprint mask with a summed-area table.
#[derive(Debug, Clone)]
pub struct Footprint {
    field: HeightField,
    sat: SummedArea,
    cells: Vec<[f64; 2]>,
}

impl Footprint {
    /// From a surface level.
    pub fn new(field: &HeightField) -> Footprint {
        let sat = SummedArea::new(field.rows, field.cols, |i| {
            f64::from(u8::from(field.count[i] > 0))
        });
        let cells = field
            .cell_points()
            .into_iter()
            .map(|(p, _)| [p[0], p[1]])
            .collect();
        Footprint {
            field: field.clone(),
            sat,
            cells,
        }
    }

    /// Number of footprint cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// True when a footprint cell lies within `radius_m` (square) of (x, y).
    fn near(&self, x: f64, y: f64, radius_m: f64) -> bool {
        let f = &self.field;
        let rr = (radius_m / f.cell_m).ceil() as i64;
        let ci = ((x - f.x0_m) / f.cell_m).floor() as i64;
        let cj = ((y - f.y0_m) / f.cell_m).floor() as i64;
        let (r, c) = (f.rows as i64, f.cols as i64);
        let (i0, i1) = ((ci - rr).max(0), (ci + rr + 1).min(r));
        let (j0, j1) = ((cj - rr).max(0), (cj + rr + 1).min(c));
        if i0 >= i1 || j0 >= j1 {
            return false;
        }
        let (i0, i1, j0, j1) = (i0 as usize, i1 as usize, j0 as usize, j1 as usize);
        self.sat.sum(i0, j0, i1, j1) > 0.5
    }

    /// World-frame bounding box under `world_from_level`.
    fn bbox(&self, pose: &Pose4) -> [f64; 4] {
        let (x0, y0, x1, y1) = self.field.extent();
        let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for (x, y) in [(x0, y0), (x0, y1), (x1, y0), (x1, y1)] {
            let w = pose.apply(&[x, y, 0.0]);
            b[0] = b[0].min(w[0]);
            b[1] = b[1].min(w[1]);
            b[2] = b[2].max(w[0]);
            b[3] = b[3].max(w[1]);
        }
        b
    }
}

/// Footprints of the submaps (coarsest level), `None` for submaps without a surface.
pub fn footprints(maps: &[Submap]) -> Vec<Option<Footprint>> {
    maps.par_iter()
        .map(|m| {
            m.surface
                .as_ref()
                .and_then(|s| s.levels.last())
                .map(Footprint::new)
        })
        .collect()
}

/// Overlap fraction of b onto a with dilation `radius_m`.
pub fn overlap(
    fa: &Footprint,
    fb: &Footprint,
    world_from_a: &Pose4,
    world_from_b: &Pose4,
    radius_m: f64,
) -> f64 {
    let a_from_b = world_from_a.inverse().compose(world_from_b);
    let hits = fb
        .cells
        .iter()
        .filter(|c| {
            let q = a_from_b.apply(&[c[0], c[1], 0.0]);
            fa.near(q[0], q[1], radius_m)
        })
        .count();
    hits as f64 / fa.len().min(fb.len()).max(1) as f64
}

/// Candidate pairs, sorted by (a, b).
///
/// `world_from_level[i]` is the current estimate of submap i's level frame; `rel_sigma_h(a, b)`
/// the horizontal 1-σ of their relative position.
pub fn candidates(
    prints: &[Option<Footprint>],
    world_from_level: &[Pose4],
    rel_sigma_h: &(dyn Fn(usize, usize) -> f64 + Sync),
    p: &PairParams,
) -> Vec<Candidate> {
    let n = prints.len().min(world_from_level.len());
    let boxes: Vec<Option<[f64; 4]>> = (0..n)
        .map(|i| prints[i].as_ref().map(|f| f.bbox(&world_from_level[i])))
        .collect();
    let mut out: Vec<Candidate> = (0..n)
        .into_par_iter()
        .flat_map_iter(|a| {
            let boxes = &boxes;
            ((a + 2)..n).filter_map(move |b| {
                let (fa, fb) = (prints[a].as_ref()?, prints[b].as_ref()?);
                let (ba, bb) = (boxes[a]?, boxes[b]?);
                let s = rel_sigma_h(a, b);
                let r = (p.sigma_multiplier * if s.is_finite() { s } else { 0.0 })
                    .clamp(0.0, p.max_dilation_m);
                if ba[0] > bb[2] + r || bb[0] > ba[2] + r || ba[1] > bb[3] + r || bb[1] > ba[3] + r
                {
                    return None;
                }
                let f = overlap(fa, fb, &world_from_level[a], &world_from_level[b], r);
                (f >= p.min_overlap_fraction).then_some(Candidate {
                    a,
                    b,
                    overlap_fraction: f,
                })
            })
        })
        .collect();
    out.sort_by_key(|c| (c.a, c.b));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, size: f64) -> HeightField {
        let mut pts = Vec::new();
        let n = (size / 0.1) as usize;
        for i in 0..n {
            for j in 0..n {
                pts.push([
                    (x0 + i as f64 * 0.1) as f32,
                    (y0 + j as f64 * 0.1) as f32,
                    10.0,
                ]);
            }
        }
        HeightField::from_points(pts.iter(), 0.4).unwrap()
    }

    #[test]
    fn overlap_matches_geometry_and_dilation() {
        let f = Footprint::new(&square(0.0, 0.0, 8.0));
        let id = Pose4::default();
        // Shift b by half its width: about half overlaps.
        let half = overlap(&f, &f, &id, &Pose4::translation(4.0, 0.0, 0.0), 0.0);
        assert!((half - 0.5).abs() < 0.06, "{half}");
        // Disjoint by 1 m: zero, unless dilated by more than the gap.
        let apart = Pose4::translation(9.0, 0.0, 0.0);
        assert_eq!(overlap(&f, &f, &id, &apart, 0.0), 0.0);
        assert!(overlap(&f, &f, &id, &apart, 1.5) > 0.0);
        // Brute-force oracle for the summed-area query.
        for &(x, y, r) in &[
            (1.0, 1.0, 0.0),
            (-0.5, 3.0, 0.4),
            (-2.0, -2.0, 1.0),
            (9.0, 4.0, 1.5),
        ] {
            let brute = f.cells.iter().any(|c| {
                let cell = 0.4;
                ((c[0] / cell).floor() - (x / cell).floor()).abs() <= (r / cell).ceil()
                    && ((c[1] / cell).floor() - (y / cell).floor()).abs() <= (r / cell).ceil()
            });
            assert_eq!(f.near(x, y, r), brute, "{x} {y} {r}");
        }
    }

    #[test]
    fn candidates_skip_consecutive_and_distant() {
        let f = Footprint::new(&square(0.0, 0.0, 8.0));
        let prints = vec![
            Some(f.clone()),
            Some(f.clone()),
            Some(f.clone()),
            Some(f),
            None,
        ];
        let poses = vec![
            Pose4::default(),
            Pose4::translation(1.0, 0.0, 0.0),
            Pose4::translation(2.0, 0.0, 0.0),
            Pose4::translation(50.0, 0.0, 0.0),
            Pose4::default(),
        ];
        let c = candidates(&prints, &poses, &|_, _| 0.1, &PairParams::default());
        let ab: Vec<(usize, usize)> = c.iter().map(|c| (c.a, c.b)).collect();
        assert_eq!(ab, vec![(0, 2)]);
    }
}
