//! The global search for the horizontal offset between two sessions' maps, before any
//! refinement: sessions may sit 5–10 m apart, and their overlap may be partial.
//!
//! Both maps' coarsest levels are detrended (a least-squares plane per map, so the regional
//! slope, which any shift maps onto itself, cannot pose as agreement) and, for every offset
//! `o` on the coarse lattice within `±radius`, scored by the normalised disagreement
//! `s(o) = var(d) / (var(h_a) + var(h_b))` over the cells both cover, `d = h_a − h_b(· − o)`:
//! 0 for identical shapes, ≈ 1 for unrelated ones, independent of how rough the terrain is.
//! The plain variance of `d` (the slam crate's submap search) prefers small overlaps over
//! smooth ground when the window is large; here an offset only counts when its overlap is at
//! least half the largest overlap any offset achieves.

use rayon::prelude::*;
use seachange_slam::heightfield::HeightField;

/// The best offset found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalOffset {
    /// North offset to add to `b`'s points to land on `a`, m.
    pub north_m: f64,
    /// East offset, m.
    pub east_m: f64,
    /// Mean height difference `h_a − h_b` there (of the detrended maps plus the planes), m.
    pub down_m: f64,
    /// Normalised score at the best offset.
    pub score: f64,
    /// Best score of another local minimum more than 2 coarse cells from the best (∞ when
    /// none).
    pub second_score: f64,
    /// Cells compared at the best offset.
    pub overlap_cells: usize,
}

/// Plane `z = c0 + c1 x + c2 y` fitted to the non-empty cells (`None` when degenerate).
fn plane(f: &HeightField) -> Option<[f64; 3]> {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = nalgebra::Vector3::<f64>::zeros();
    for r in 0..f.rows {
        for c in 0..f.cols {
            let z = f.at(r, c);
            if z.is_finite() {
                let (x, y) = f.center(r, c);
                let g = nalgebra::Vector3::new(1.0, x, y);
                m += g * g.transpose();
                v += g * z;
            }
        }
    }
    let s = m.try_inverse()? * v;
    Some([s[0], s[1], s[2]])
}

/// Cells as `(x, y, z)`.
type Cells = Vec<(f64, f64, f64)>;

/// Detrended cells `(x, y, z − plane)` and the plane.
fn detrended(f: &HeightField) -> Option<(Cells, [f64; 3])> {
    let pl = plane(f)?;
    let mut out = Vec::new();
    for r in 0..f.rows {
        for c in 0..f.cols {
            let z = f.at(r, c);
            if z.is_finite() {
                let (x, y) = f.center(r, c);
                out.push((x, y, z - (pl[0] + pl[1] * x + pl[2] * y)));
            }
        }
    }
    Some((out, pl))
}

/// Search `b`'s offset onto `a` over `±radius_m` on `a`'s lattice (both the same cell size).
pub fn global_offset(
    a: &HeightField,
    b: &HeightField,
    radius_m: f64,
    min_cells: usize,
) -> Option<GlobalOffset> {
    let (cells_a, pa) = detrended(a)?;
    let (_, pb) = detrended(b)?;
    let zb = |x: f64, y: f64| -> Option<f64> {
        let i = b.cell_index(x, y)?;
        let z = b.z_m[i];
        z.is_finite().then(|| z - (pb[0] + pb[1] * x + pb[2] * y))
    };
    let cell = a.cell_m;
    let rad = (radius_m / cell).round().max(0.0) as i64;
    let w = (2 * rad + 1) as usize;
    // (score, n, mean d) per offset; offsets are independent, so rows run in parallel (the
    // result does not depend on the thread count).
    let score_at = |i: i64, j: i64| {
        let (on, oe) = (i as f64 * cell, j as f64 * cell);
        let (mut n, mut sa, mut saa, mut sb, mut sbb, mut sd, mut sdd) =
            (0usize, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, y, za) in &cells_a {
            if let Some(zbv) = zb(x - on, y - oe) {
                let d = za - zbv;
                n += 1;
                sa += za;
                saa += za * za;
                sb += zbv;
                sbb += zbv * zbv;
                sd += d;
                sdd += d * d;
            }
        }
        if n < min_cells.max(3) {
            return (f64::NAN, 0usize, 0.0);
        }
        let nf = n as f64;
        let var = |s: f64, ss: f64| (ss - s * s / nf) / nf;
        let denom = var(sa, saa) + var(sb, sbb);
        if denom > 0.0 {
            (var(sd, sdd) / denom, n, sd / nf)
        } else {
            (f64::NAN, 0usize, 0.0)
        }
    };
    let grid: Vec<(f64, usize, f64)> = (-rad..=rad)
        .into_par_iter()
        .flat_map_iter(|i| {
            (-rad..=rad)
                .map(move |j| (i, j))
                .map(|(i, j)| score_at(i, j))
                .collect::<Vec<_>>()
        })
        .collect();
    let n_max = grid.iter().map(|g| g.1).max()?;
    let ok = |g: &(f64, usize, f64)| g.0.is_finite() && 2 * g.1 >= n_max;
    let (kbest, best) = grid
        .iter()
        .enumerate()
        .filter(|(_, g)| ok(g))
        .min_by(|x, y| x.1.0.total_cmp(&y.1.0))?;
    let (bi, bj) = ((kbest / w) as i64 - rad, (kbest % w) as i64 - rad);
    // Second-best *local minimum* (no better valid neighbour) more than 2 cells away: a
    // valley of the score along a weakly observed direction is not a second solution.
    let local_min = |k: usize| {
        let (i, j) = ((k / w) as i64, (k % w) as i64);
        let sk = grid[k].0;
        (-1..=1i64).all(|di| {
            (-1..=1i64).all(|dj| {
                let (ii, jj) = (i + di, j + dj);
                if (di == 0 && dj == 0) || ii < 0 || jj < 0 || ii >= w as i64 || jj >= w as i64 {
                    return true;
                }
                let g = &grid[ii as usize * w + jj as usize];
                !ok(g) || g.0 >= sk
            })
        })
    };
    let second = grid
        .iter()
        .enumerate()
        .filter(|(k, g)| {
            let (i, j) = ((*k / w) as i64 - rad, (*k % w) as i64 - rad);
            ok(g) && (i - bi).abs().max((j - bj).abs()) > 2 && local_min(*k)
        })
        .map(|(_, g)| g.0)
        .fold(f64::INFINITY, f64::min);
    let (on, oe) = (bi as f64 * cell, bj as f64 * cell);
    // Plane offset at the centre of a's cells: the vertical offset of the raw maps.
    let (cx, cy) = cells_a
        .iter()
        .fold((0.0, 0.0), |s, c| (s.0 + c.0, s.1 + c.1));
    let nf = cells_a.len().max(1) as f64;
    let (cx, cy) = (cx / nf, cy / nf);
    let plane_gap =
        (pa[0] + pa[1] * cx + pa[2] * cy) - (pb[0] + pb[1] * (cx - on) + pb[2] * (cy - oe));
    Some(GlobalOffset {
        north_m: on,
        east_m: oe,
        down_m: best.2 + plane_gap,
        score: best.0,
        second_score: second,
        overlap_cells: best.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(shift: (f64, f64), half: f64) -> HeightField {
        let mut pts = Vec::new();
        let k = (2.0 * half / 0.1) as i64;
        for i in 0..k {
            for j in 0..k {
                let (n, e) = (-half + i as f64 * 0.1, -half + j as f64 * 0.1);
                let z = 0.02 * n
                    + 0.01 * e
                    + 0.3 * (-((n - 2.0).powi(2) + (e + 1.0).powi(2)) / 4.0).exp()
                    + 0.1 * (-((n + 3.0).powi(2) + (e - 4.0).powi(2)) / 2.0).exp();
                pts.push([(n + shift.0) as f32, (e + shift.1) as f32, z as f32]);
            }
        }
        HeightField::from_points(pts.iter(), 0.1)
            .unwrap()
            .coarsen(4)
    }

    #[test]
    fn finds_a_large_offset_on_sloping_ground() {
        let a = field((0.0, 0.0), 10.0);
        let b = field((-6.0, 3.2), 8.0);
        let g = global_offset(&a, &b, 12.0, 20).unwrap();
        assert!((g.north_m - 6.0).abs() <= 0.4, "{g:?}");
        assert!((g.east_m + 3.2).abs() <= 0.4, "{g:?}");
        assert!(g.score < 0.1 && g.second_score > g.score, "{g:?}");
    }
}
