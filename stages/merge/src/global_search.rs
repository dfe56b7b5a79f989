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
    /// That minimum's offset (north, east), m (NaN when none).
    pub second_ne_m: [f64; 2],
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

/// A map's detrended heights on its own lattice, dense: `z` (0 where empty), `z²` and the
/// occupancy mask (1 / 0), row-major.
struct Dense {
    rows: usize,
    cols: usize,
    z: Vec<f64>,
    z2: Vec<f64>,
    m: Vec<f64>,
    /// Mean centre of the occupied cells.
    centre: (f64, f64),
}

/// `f`'s heights minus the plane `pl` at each cell centre, as a [`Dense`] lattice.
fn dense(f: &HeightField, pl: [f64; 3]) -> Dense {
    let n = f.rows * f.cols;
    let mut d = Dense {
        rows: f.rows,
        cols: f.cols,
        z: vec![0.0; n],
        z2: vec![0.0; n],
        m: vec![0.0; n],
        centre: (0.0, 0.0),
    };
    let (mut occupied, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for r in 0..f.rows {
        for c in 0..f.cols {
            let z = f.at(r, c);
            if z.is_finite() {
                let (x, y) = f.center(r, c);
                let v = z - (pl[0] + pl[1] * x + pl[2] * y);
                let k = r * f.cols + c;
                d.z[k] = v;
                d.z2[k] = v * v;
                d.m[k] = 1.0;
                occupied += 1;
                (sx, sy) = (sx + x, sy + y);
            }
        }
    }
    let nf = occupied.max(1) as f64;
    d.centre = (sx / nf, sy / nf);
    d
}

/// Sums over the cells both maps cover when a's cell (r, c) meets b's cell (r + sr, c + sc):
/// count, Σa, Σa², Σb, Σb², Σab.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PairSums {
    n: f64,
    sa: f64,
    saa: f64,
    sb: f64,
    sbb: f64,
    sab: f64,
}

/// [`PairSums`] at the integer lattice shift (sr, sc): only the overlapping rectangle is
/// visited, each row as contiguous slices (no per-cell lookups or branches; empty cells carry
/// 0 in `z`, `z²` and the mask).
fn pair_sums(a: &Dense, b: &Dense, sr: i64, sc: i64) -> PairSums {
    let range = |len_a: usize, len_b: usize, s: i64| -> (usize, usize) {
        let lo = (-s).max(0);
        let hi = (len_a as i64).min(len_b as i64 - s);
        (lo.max(0) as usize, hi.max(lo).max(0) as usize)
    };
    let (r0, r1) = range(a.rows, b.rows, sr);
    let (c0, c1) = range(a.cols, b.cols, sc);
    let mut s = PairSums::default();
    if c1 <= c0 {
        return s;
    }
    for r in r0..r1 {
        let ka = r * a.cols;
        let kb = (r as i64 + sr) as usize * b.cols;
        let cb0 = (c0 as i64 + sc) as usize;
        let w = c1 - c0;
        let (Some(za), Some(za2), Some(ma)) = (
            a.z.get(ka + c0..ka + c0 + w),
            a.z2.get(ka + c0..ka + c0 + w),
            a.m.get(ka + c0..ka + c0 + w),
        ) else {
            continue;
        };
        let (Some(zb), Some(zb2), Some(mb)) = (
            b.z.get(kb + cb0..kb + cb0 + w),
            b.z2.get(kb + cb0..kb + cb0 + w),
            b.m.get(kb + cb0..kb + cb0 + w),
        ) else {
            continue;
        };
        for k in 0..w {
            s.n += ma[k] * mb[k];
            s.sa += za[k] * mb[k];
            s.saa += za2[k] * mb[k];
            s.sb += zb[k] * ma[k];
            s.sbb += zb2[k] * ma[k];
            s.sab += za[k] * zb[k];
        }
    }
    s
}

/// (score, overlap cells, mean d) from the sums; NaN score below `min_cells` or without
/// variance.
fn score_of(s: &PairSums, min_cells: usize) -> (f64, usize, f64) {
    let n = s.n.round() as usize;
    if n < min_cells.max(3) {
        return (f64::NAN, 0, 0.0);
    }
    let nf = n as f64;
    let var = |t: f64, tt: f64| (tt - t * t / nf) / nf;
    let (sd, sdd) = (s.sa - s.sb, s.saa - 2.0 * s.sab + s.sbb);
    let denom = var(s.sa, s.saa) + var(s.sb, s.sbb);
    if denom > 0.0 {
        (var(sd, sdd) / denom, n, sd / nf)
    } else {
        (f64::NAN, 0, 0.0)
    }
}

/// Search `b`'s offset onto `a` over `±radius_m`. Both maps must have the same cell size
/// (`None` otherwise). The candidate offsets are those that put b's cell centres exactly on
/// a's: `o = (x0_a − x0_b) − s·h` for whole lattice shifts `s`, i.e. a lattice of step h
/// through the two maps' sub-cell misalignment. Each then pairs every cell of `a` with exactly
/// one cell of `b`, with no nearest-cell decision to make (on a lattice of whole-cell offsets,
/// two maps misaligned by half a cell put every shifted centre on a cell edge of the other, and
/// rounding chose the cells), and its score is a sum over the overlapping rectangle of the two
/// dense lattices ([`pair_sums`]).
pub fn global_offset(
    a: &HeightField,
    b: &HeightField,
    radius_m: f64,
    min_cells: usize,
) -> Option<GlobalOffset> {
    let cell = a.cell_m;
    if cell.is_nan() || cell <= 0.0 || (b.cell_m - cell).abs() > 1e-9 * cell {
        return None;
    }
    let pa = plane(a)?;
    let pb = plane(b)?;
    let da = dense(a, pa);
    let db = dense(b, pb);
    // Offset index i pairs a's row r with b's row r + k0 − i, at the offset
    // o = frac + i·h (frac = x0_a − x0_b − k0·h, within half a cell).
    let k0 = |d0: f64| (d0 / cell).round() as i64;
    let (k0r, k0c) = (k0(a.x0_m - b.x0_m), k0(a.y0_m - b.y0_m));
    let frac_x = a.x0_m - b.x0_m - k0r as f64 * cell;
    let frac_y = a.y0_m - b.y0_m - k0c as f64 * cell;
    let rad = (radius_m / cell).round().max(0.0) as i64;
    let w = (2 * rad + 1) as usize;
    // Offsets are independent, so rows run in parallel (the result does not depend on the
    // thread count).
    let (da, db) = (&da, &db);
    let grid: Vec<(f64, usize, f64)> = (-rad..=rad)
        .into_par_iter()
        .flat_map_iter(|i| {
            (-rad..=rad)
                .map(move |j| score_of(&pair_sums(da, db, k0r - i, k0c - j), min_cells))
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
    let (second, at) = second_minimum(&grid, w, rad, (bi, bj), &ok);
    let (on, oe) = (frac_x + bi as f64 * cell, frac_y + bj as f64 * cell);
    let second_ne_m = at.map_or([f64::NAN; 2], |(i, j)| {
        [frac_x + i as f64 * cell, frac_y + j as f64 * cell]
    });
    // The plane offset at the centre of a's cells: the raw maps' vertical offset.
    let (cx, cy) = da.centre;
    let plane_gap =
        (pa[0] + pa[1] * cx + pa[2] * cy) - (pb[0] + pb[1] * (cx - on) + pb[2] * (cy - oe));
    Some(GlobalOffset {
        north_m: on,
        east_m: oe,
        down_m: best.2 + plane_gap,
        score: best.0,
        second_score: second,
        second_ne_m,
        overlap_cells: best.1,
    })
}

/// Best score of another *local minimum* (no better valid neighbour) more than 2 cells from
/// the best offset `(bi, bj)`, and its offset index: a valley of the score along a weakly
/// observed direction is not a second solution. (∞, None) when there is none.
fn second_minimum(
    grid: &[(f64, usize, f64)],
    w: usize,
    rad: i64,
    (bi, bj): (i64, i64),
    ok: &dyn Fn(&(f64, usize, f64)) -> bool,
) -> (f64, Option<(i64, i64)>) {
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
    grid.iter()
        .enumerate()
        .filter(|(k, g)| {
            let (i, j) = ((*k / w) as i64 - rad, (*k % w) as i64 - rad);
            ok(g) && (i - bi).abs().max((j - bj).abs()) > 2 && local_min(*k)
        })
        .min_by(|x, y| x.1.0.total_cmp(&y.1.0).then(x.0.cmp(&y.0)))
        .map_or((f64::INFINITY, None), |(k, g)| {
            (g.0, Some(((k / w) as i64 - rad, (k % w) as i64 - rad)))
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

    /// The search by lookup: every offset `o = frac + i·h` scored by finding b's cell under
    /// each of a's shifted cell centres (b's plane evaluated there).
    fn brute_force(a: &HeightField, b: &HeightField, radius_m: f64) -> Vec<(f64, usize, f64)> {
        let (pa, pb) = (plane(a).unwrap(), plane(b).unwrap());
        let h = a.cell_m;
        let rad = (radius_m / h).round() as i64;
        let fx = a.x0_m - b.x0_m - ((a.x0_m - b.x0_m) / h).round() * h;
        let fy = a.y0_m - b.y0_m - ((a.y0_m - b.y0_m) / h).round() * h;
        let mut out = Vec::new();
        for i in -rad..=rad {
            for j in -rad..=rad {
                let (on, oe) = (fx + i as f64 * h, fy + j as f64 * h);
                let mut s = PairSums::default();
                for r in 0..a.rows {
                    for c in 0..a.cols {
                        let za = a.at(r, c);
                        if !za.is_finite() {
                            continue;
                        }
                        let (x, y) = a.center(r, c);
                        let Some(k) = b.cell_index(x - on, y - oe) else {
                            continue;
                        };
                        if !b.z_m[k].is_finite() {
                            continue;
                        }
                        let za = za - (pa[0] + pa[1] * x + pa[2] * y);
                        let zb = b.z_m[k] - (pb[0] + pb[1] * (x - on) + pb[2] * (y - oe));
                        s.n += 1.0;
                        s.sa += za;
                        s.saa += za * za;
                        s.sb += zb;
                        s.sbb += zb * zb;
                        s.sab += za * zb;
                    }
                }
                out.push(score_of(&s, 20));
            }
        }
        out
    }

    #[test]
    fn lattice_sums_match_the_per_cell_lookup_oracle() {
        // b's lattice is offset from a's by a fraction of a cell; b has holes.
        let a = field((0.0, 0.0), 6.0);
        let mut b = field((-2.3, 1.7), 5.0);
        for k in (0..b.z_m.len()).step_by(7) {
            b.z_m[k] = f64::NAN;
        }
        b.x0_m += 0.37 * b.cell_m;
        b.y0_m -= 0.21 * b.cell_m;
        let radius = 4.0;
        let oracle = brute_force(&a, &b, radius);
        let (pa, pb) = (plane(&a).unwrap(), plane(&b).unwrap());
        let (da, db) = (dense(&a, pa), dense(&b, pb));
        let h = a.cell_m;
        let k0r = ((a.x0_m - b.x0_m) / h).round() as i64;
        let k0c = ((a.y0_m - b.y0_m) / h).round() as i64;
        let rad = (radius / h).round() as i64;
        let mut k = 0;
        let mut compared = 0;
        for i in -rad..=rad {
            for j in -rad..=rad {
                let fast = score_of(&pair_sums(&da, &db, k0r - i, k0c - j), 20);
                let slow = oracle[k];
                k += 1;
                assert_eq!(fast.1, slow.1, "overlap at ({i}, {j})");
                if slow.0.is_finite() {
                    assert!((fast.0 - slow.0).abs() < 1e-9, "score at ({i}, {j})");
                    assert!(
                        (fast.2 - slow.2).abs() < 1e-9,
                        "mean difference at ({i}, {j})"
                    );
                    compared += 1;
                } else {
                    assert!(fast.0.is_nan());
                }
            }
        }
        assert!(compared > 100, "{compared}");
        // The reported vertical offset matches the oracle's at the best offset.
        let g = global_offset(&a, &b, radius, 20).unwrap();
        let w = (2 * rad + 1) as usize;
        let fx = a.x0_m - b.x0_m - k0r as f64 * h;
        let fy = a.y0_m - b.y0_m - k0c as f64 * h;
        let (bi, bj) = (
            ((g.north_m - fx) / h).round() as i64 + rad,
            ((g.east_m - fy) / h).round() as i64 + rad,
        );
        // The reported offset puts b's cell centres exactly on a's.
        assert!(((g.north_m - fx) / h - ((g.north_m - fx) / h).round()).abs() < 1e-9);
        let slow = oracle[bi as usize * w + bj as usize];
        let occupied: Vec<(f64, f64)> = (0..a.rows)
            .flat_map(|r| (0..a.cols).map(move |c| (r, c)))
            .filter(|&(r, c)| a.at(r, c).is_finite())
            .map(|(r, c)| a.center(r, c))
            .collect();
        let nf = occupied.len() as f64;
        let cx = occupied.iter().map(|p| p.0).sum::<f64>() / nf;
        let cy = occupied.iter().map(|p| p.1).sum::<f64>() / nf;
        let gap = (pa[0] + pa[1] * cx + pa[2] * cy)
            - (pb[0] + pb[1] * (cx - g.north_m) + pb[2] * (cy - g.east_m));
        assert!(
            (g.down_m - (slow.2 + gap)).abs() < 1e-9,
            "{g:?} vs {slow:?}"
        );
    }

    #[test]
    fn different_cell_sizes_are_refused() {
        let a = field((0.0, 0.0), 4.0);
        let b =
            HeightField::from_points([[0.0f32, 0.0, 1.0], [1.0, 1.0, 2.0]].iter(), 0.3).unwrap();
        assert!(global_offset(&a, &b, 2.0, 1).is_none());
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
