//! Where an inter-session submap link looked: the cells both submaps cover, and how many of
//! them the change mask left out of its registration.
//!
//! Each submap's common-frame points are binned on a [`OVERLAP_CELL_M`] lattice (before the
//! mask is applied); a link's overlap is the set of cells occupied by both of its submaps.
//! `merge/submap_links.csv` reports the overlap's cell count, how many of its cells are
//! masked (changed ground kept out of the registration) and its bounding box, so a link can be
//! judged against what really changed under it (`seachange evaluate`, evaluation_links.json).

/// Lattice of the overlap, m (the registration's own finest cell).
pub const OVERLAP_CELL_M: f64 = 0.1;

/// A link's overlap (common frame about the site centre; NaN bounds when empty).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkOverlap {
    /// Cells covered by both submaps.
    pub cells: u32,
    /// Of them, masked as changed (left out of the registration).
    pub masked: u32,
    /// Bounds of the overlapping cells `[north_min, east_min, north_max, east_max]`, m.
    pub bounds_m: [f64; 4],
}

impl Default for LinkOverlap {
    fn default() -> Self {
        LinkOverlap {
            cells: 0,
            masked: 0,
            bounds_m: [f64::NAN; 4],
        }
    }
}

/// The lattice cells `(north, east)` a submap's points occupy, sorted and unique.
pub fn occupied_cells(points: &[[f32; 3]]) -> Vec<(i32, i32)> {
    let index = |v: f32| (f64::from(v) / OVERLAP_CELL_M).floor() as i32;
    let mut cells: Vec<(i32, i32)> = points
        .iter()
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .map(|p| (index(p[0]), index(p[1])))
        .collect();
    cells.sort_unstable();
    cells.dedup();
    cells
}

/// The overlap of two submaps' [`occupied_cells`]; `masked(north, east)` is asked at each
/// common cell's centre.
pub fn overlap(
    a: &[(i32, i32)],
    b: &[(i32, i32)],
    masked: &(dyn Fn(f64, f64) -> bool + Sync),
) -> LinkOverlap {
    let mut o = LinkOverlap::default();
    let mut bounds = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                let (n, e) = (f64::from(a[i].0), f64::from(a[i].1));
                o.cells += 1;
                o.masked += u32::from(masked(
                    (n + 0.5) * OVERLAP_CELL_M,
                    (e + 0.5) * OVERLAP_CELL_M,
                ));
                bounds[0] = bounds[0].min(n * OVERLAP_CELL_M);
                bounds[1] = bounds[1].min(e * OVERLAP_CELL_M);
                bounds[2] = bounds[2].max((n + 1.0) * OVERLAP_CELL_M);
                bounds[3] = bounds[3].max((e + 1.0) * OVERLAP_CELL_M);
                i += 1;
                j += 1;
            }
        }
    }
    if o.cells > 0 {
        o.bounds_m = bounds;
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(seed: u64, n: usize, at: [f32; 2]) -> Vec<[f32; 3]> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let u = ((s >> 40) as f32) / (1u64 << 24) as f32;
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let v = ((s >> 40) as f32) / (1u64 << 24) as f32;
                [at[0] + 3.0 * u, at[1] + 2.0 * v, 10.0]
            })
            .collect()
    }

    #[test]
    fn overlap_equals_a_brute_force_count() {
        let (pa, pb) = (cloud(1, 4000, [0.0, 0.0]), cloud(2, 4000, [1.0, -0.5]));
        let (ca, cb) = (occupied_cells(&pa), occupied_cells(&pb));
        let masked = |n: f64, e: f64| n + e > 2.0;
        let o = overlap(&ca, &cb, &masked);
        // Brute force: every cell of a that any point of b falls in.
        let (mut cells, mut masked_cells) = (0u32, 0u32);
        let (mut n_min, mut n_max) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &ca {
            let hit = pb.iter().any(|p| {
                (f64::from(p[0]) / OVERLAP_CELL_M).floor() as i32 == c.0
                    && (f64::from(p[1]) / OVERLAP_CELL_M).floor() as i32 == c.1
            });
            if hit {
                cells += 1;
                let (n, e) = (
                    (f64::from(c.0) + 0.5) * OVERLAP_CELL_M,
                    (f64::from(c.1) + 0.5) * OVERLAP_CELL_M,
                );
                masked_cells += u32::from(masked(n, e));
                n_min = n_min.min(n - 0.05);
                n_max = n_max.max(n + 0.05);
            }
        }
        assert!(cells > 100, "the clouds overlap: {cells}");
        assert_eq!((o.cells, o.masked), (cells, masked_cells));
        assert!(o.masked > 0 && o.masked < o.cells);
        assert!((o.bounds_m[0] - n_min).abs() < 1e-9 && (o.bounds_m[2] - n_max).abs() < 1e-9);
        // Overlap spans a's north range from 1 m and b's east range from −0.5 m.
        assert!(o.bounds_m[0] >= 0.999 && o.bounds_m[1] >= -0.001);
    }

    #[test]
    fn disjoint_submaps_have_no_overlap() {
        let (ca, cb) = (
            occupied_cells(&cloud(1, 500, [0.0, 0.0])),
            occupied_cells(&cloud(2, 500, [10.0, 0.0])),
        );
        let o = overlap(&ca, &cb, &|_, _| true);
        assert_eq!((o.cells, o.masked), (0, 0));
        assert!(o.bounds_m.iter().all(|v| v.is_nan()));
    }
}
