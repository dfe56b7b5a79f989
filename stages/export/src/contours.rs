//! Contour lines of a grid by marching squares on the cell centres.
//!
//! Each square of four adjacent cell centres with data is classified by which corners are at or
//! above the level; a crossing on an edge between values a and b sits at the fraction
//! t = (L − a)/(b − a) along it (linear interpolation). The two saddle cases are resolved by the
//! mean of the four corners. Squares with a gap at a corner have no contour, so lines never
//! cross holes in the data. Segments meeting on an edge are chained into polylines (closed rings
//! repeat their first vertex). Output order is deterministic: levels ascending, then lines by
//! their first edge.

use seachange_core::grid::GridSpec;
use std::collections::BTreeMap;

/// One contour line: its level and vertices `(east, north)` in the grid's coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Contour {
    /// Elevation of the line, m.
    pub level_m: f64,
    /// Vertices, east then north.
    pub points: Vec<(f64, f64)>,
}

/// An edge between two cell centres: the lower-left centre and 0 (eastward) or 1 (northward).
type Edge = (usize, usize, u8);

/// Levels that are multiples of `interval_m` inside the data's range.
pub fn levels(values: &[f32], interval_m: f64) -> Vec<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values.iter().filter(|v| v.is_finite()) {
        lo = lo.min(f64::from(v));
        hi = hi.max(f64::from(v));
    }
    if !(lo.is_finite() && hi > lo && interval_m > 0.0) {
        return Vec::new();
    }
    let first = (lo / interval_m).ceil() as i64;
    let last = (hi / interval_m).floor() as i64;
    (first..=last).map(|k| k as f64 * interval_m).collect()
}

/// Segments of one level: pairs of edges the line joins inside each square.
fn segments(spec: &GridSpec, z: &[f32], level: f64) -> Vec<(Edge, Edge)> {
    let at = |r: usize, c: usize| f64::from(z[r * spec.cols + c]);
    let mut out = Vec::new();
    for r in 0..spec.rows.saturating_sub(1) {
        for c in 0..spec.cols.saturating_sub(1) {
            let v = [at(r, c), at(r, c + 1), at(r + 1, c + 1), at(r + 1, c)];
            if v.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let case = v
                .iter()
                .enumerate()
                .fold(0u8, |acc, (i, &x)| acc | (u8::from(x >= level) << i));
            // Edges of the square: south, east, north, west.
            let (s, e, n, w) = ((r, c, 0), (r, c + 1, 1), (r + 1, c, 0), (r, c, 1));
            let mean_above = v.iter().sum::<f64>() / 4.0 >= level;
            let pairs: &[(Edge, Edge)] = match case {
                0 | 15 => &[],
                1 | 14 => &[(w, s)],
                2 | 13 => &[(s, e)],
                3 | 12 => &[(w, e)],
                4 | 11 => &[(e, n)],
                6 | 9 => &[(s, n)],
                7 | 8 => &[(w, n)],
                5 if mean_above => &[(w, n), (s, e)],
                5 => &[(w, s), (e, n)],
                10 if mean_above => &[(w, s), (e, n)],
                _ => &[(w, n), (s, e)],
            };
            out.extend_from_slice(pairs);
        }
    }
    out
}

/// Where the level crosses an edge, `(east, north)`.
fn crossing(spec: &GridSpec, z: &[f32], level: f64, (r, c, dir): Edge) -> (f64, f64) {
    let (r2, c2) = if dir == 0 { (r, c + 1) } else { (r + 1, c) };
    let a = f64::from(z[r * spec.cols + c]);
    let b = f64::from(z[r2 * spec.cols + c2]);
    let t = if b != a {
        ((level - a) / (b - a)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let east = spec.east0_m + (c as f64 + 0.5 + t * (c2 - c) as f64) * spec.cell_m;
    let north = spec.north0_m + (r as f64 + 0.5 + t * (r2 - r) as f64) * spec.cell_m;
    (east, north)
}

/// Chain segments into polylines of edges: open lines start at an edge used once, rings at
/// their smallest edge.
fn chain(segs: &[(Edge, Edge)]) -> Vec<Vec<Edge>> {
    let mut by_edge: BTreeMap<Edge, Vec<usize>> = BTreeMap::new();
    for (i, (a, b)) in segs.iter().enumerate() {
        by_edge.entry(*a).or_default().push(i);
        by_edge.entry(*b).or_default().push(i);
    }
    let mut used = vec![false; segs.len()];
    let mut lines = Vec::new();
    let ends: Vec<Edge> = by_edge
        .iter()
        .filter(|(_, s)| s.len() == 1)
        .map(|(e, _)| *e)
        .collect();
    let all: Vec<Edge> = by_edge.keys().copied().collect();
    for start in ends.into_iter().chain(all) {
        let mut line = vec![start];
        let mut at = start;
        while let Some(&i) = by_edge.get(&at).and_then(|s| s.iter().find(|&&i| !used[i])) {
            used[i] = true;
            let (a, b) = segs[i];
            at = if a == at { b } else { a };
            line.push(at);
        }
        if line.len() > 1 {
            lines.push(line);
        }
    }
    lines
}

/// Every contour of `z` (row 0 south, NaN = no data) at `levels`.
pub fn contours(spec: &GridSpec, z: &[f32], levels: &[f64]) -> Vec<Contour> {
    use rayon::prelude::*;
    levels
        .par_iter()
        .flat_map_iter(|&level| {
            chain(&segments(spec, z, level))
                .into_iter()
                .map(move |edges| Contour {
                    level_m: level,
                    points: edges
                        .into_iter()
                        .map(|e| crossing(spec, z, level, e))
                        .collect(),
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(n: usize) -> GridSpec {
        GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 0.1,
            rows: n,
            cols: n,
        }
    }

    #[test]
    fn a_cone_gives_closed_circles_at_the_right_radius() {
        let g = spec(101);
        let centre = 5.05;
        let z: Vec<f32> = (0..g.len())
            .map(|i| {
                let (r, c) = (i / 101, i % 101);
                let (n, e) = (0.05 + r as f64 * 0.1, 0.05 + c as f64 * 0.1);
                -((n - centre).hypot(e - centre)) as f32
            })
            .collect();
        let lines = contours(&g, &z, &[-1.0, -2.0, -4.0]);
        assert_eq!(lines.len(), 3, "one ring per level");
        for l in &lines {
            assert_eq!(l.points.first(), l.points.last(), "closed");
            for &(e, n) in &l.points {
                let r = (n - centre).hypot(e - centre);
                assert!(
                    (r + l.level_m).abs() < 0.01,
                    "radius {r} at level {}",
                    l.level_m
                );
            }
            assert!(l.points.len() > 30);
        }
    }

    #[test]
    fn a_plane_gives_straight_lines_and_a_gap_cuts_them() {
        let g = spec(20);
        let mut z: Vec<f32> = (0..g.len()).map(|i| (i % 20) as f32 * 0.1).collect();
        let lines = contours(&g, &z, &levels(&z, 0.5));
        assert_eq!(levels(&z, 0.5), vec![0.0, 0.5, 1.0, 1.5]);
        // Level 0 touches the minimum only along the west column: lines at e = 0.05 + level.
        for l in lines.iter().filter(|l| l.level_m > 0.0) {
            for &(e, _) in &l.points {
                assert!((e - (0.05 + l.level_m)).abs() < 1e-9);
            }
            assert_eq!(l.points.len(), 20);
        }
        // A hole across the 1.0 line splits it in two.
        for r in 9..11 {
            z[r * 20 + 10] = f32::NAN;
        }
        let cut: Vec<_> = contours(&g, &z, &[1.0]);
        assert_eq!(cut.len(), 2);
        assert_eq!(contours(&g, &z, &[1.0]), cut, "deterministic");
    }
}
