//! A 2.5-D height field: cell means of points on a square grid in a level (gravity-aligned)
//! frame, with bilinear sampling, gradients and a pyramid of coarser levels.
//!
//! Cell `(r, c)` covers `x ∈ [x0 + r·cell, x0 + (r+1)·cell)` and `y ∈ [y0 + c·cell, …)`; the
//! frame is x north-aligned, y east-aligned, z down (a translated copy of the site NED frame).
//! Each cell keeps the mean `x, y, z` of its points (so a cell's "point" sits where its data
//! is, not at the centre) and the count; empty cells hold NaN, except one-cell holes, whose
//! centre height is interpolated from the opposite neighbours for sampling (count stays 0).

/// A gridded surface.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightField {
    /// x (north-aligned) of the grid's south edge, m.
    pub x0_m: f64,
    /// y (east-aligned) of the grid's west edge, m.
    pub y0_m: f64,
    /// Cell size, m.
    pub cell_m: f64,
    /// Rows (along x).
    pub rows: usize,
    /// Columns (along y).
    pub cols: usize,
    /// Height (z down) at the cell *centre*, NaN when empty. Row-major. The cell mean sits at
    /// the centroid of the cell's points; it is moved to the centre with the local gradient
    /// (central differences of the means over their centroids), so bilinear sampling between
    /// centres is unbiased on sloping ground.
    pub z_m: Vec<f64>,
    /// Mean height of the points of each cell (at `mx_m, my_m`).
    pub zmean_m: Vec<f64>,
    /// Mean x of the points of each cell.
    pub mx_m: Vec<f64>,
    /// Mean y of the points of each cell.
    pub my_m: Vec<f64>,
    /// Points per cell.
    pub count: Vec<u32>,
}

/// Per-cell sums of the points of a lattice laid out as [`HeightField`]'s (row-major, rows
/// along x), the input of [`HeightField::from_sums`].
#[derive(Debug, Clone, PartialEq)]
pub struct CellSums {
    /// x of the lattice's south edge, m.
    pub x0_m: f64,
    /// y of the lattice's west edge, m.
    pub y0_m: f64,
    /// Cell size, m.
    pub cell_m: f64,
    /// Rows (along x).
    pub rows: usize,
    /// Columns (along y).
    pub cols: usize,
    /// Σ x of each cell's points, m.
    pub sum_x_m: Vec<f64>,
    /// Σ y of each cell's points, m.
    pub sum_y_m: Vec<f64>,
    /// Σ z of each cell's points, m.
    pub sum_z_m: Vec<f64>,
    /// Points per cell.
    pub count: Vec<u32>,
}

/// A height sample with its gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Height, m.
    pub z_m: f64,
    /// ∂z/∂x.
    pub dz_dx: f64,
    /// ∂z/∂y.
    pub dz_dy: f64,
}

impl HeightField {
    /// Grid the points (`[x, y, z]`, level frame) with cell `cell_m` aligned to multiples of
    /// the cell size. Non-finite points are skipped. `None` when no point is finite or the
    /// cell size is not positive.
    pub fn from_points<'a, I>(points: I, cell_m: f64) -> Option<HeightField>
    where
        I: IntoIterator<Item = &'a [f32; 3]> + Clone,
    {
        if cell_m.is_nan() || cell_m <= 0.0 {
            return None;
        }
        let (mut lo_x, mut lo_y, mut hi_x, mut hi_y) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in points.clone() {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            if x.is_finite() && y.is_finite() && z.is_finite() {
                lo_x = lo_x.min(x);
                lo_y = lo_y.min(y);
                hi_x = hi_x.max(x);
                hi_y = hi_y.max(y);
            }
        }
        if lo_x > hi_x {
            return None;
        }
        let x0 = (lo_x / cell_m).floor() * cell_m;
        let y0 = (lo_y / cell_m).floor() * cell_m;
        let rows = ((hi_x - x0) / cell_m).floor() as usize + 1;
        let cols = ((hi_y - y0) / cell_m).floor() as usize + 1;
        let n = rows * cols;
        let mut sx = vec![0.0; n];
        let mut sy = vec![0.0; n];
        let mut sz = vec![0.0; n];
        let mut count = vec![0u32; n];
        for p in points {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            if !(x.is_finite() && y.is_finite() && z.is_finite()) {
                continue;
            }
            let r = (((x - x0) / cell_m).floor() as usize).min(rows - 1);
            let c = (((y - y0) / cell_m).floor() as usize).min(cols - 1);
            let i = r * cols + c;
            sx[i] += x;
            sy[i] += y;
            sz[i] += z;
            count[i] += 1;
        }
        Some(Self::finish(CellSums {
            x0_m: x0,
            y0_m: y0,
            cell_m,
            rows,
            cols,
            sum_x_m: sx,
            sum_y_m: sy,
            sum_z_m: sz,
            count,
        }))
    }

    /// A field from per-cell sums of point coordinates (e.g. accumulated ping by ping, or
    /// from the cells of a raster): `None` when the cell size is not positive or a vector's
    /// length is not `rows × cols`.
    pub fn from_sums(sums: CellSums) -> Option<HeightField> {
        let n = sums.rows.checked_mul(sums.cols)?;
        let lengths_ok = [&sums.sum_x_m, &sums.sum_y_m, &sums.sum_z_m]
            .iter()
            .all(|v| v.len() == n)
            && sums.count.len() == n;
        if !(sums.cell_m > 0.0 && sums.cell_m.is_finite() && lengths_ok) {
            return None;
        }
        Some(Self::finish(sums))
    }

    /// The field of `sums`: cell means ([`cell_means`]), heights moved to the cell centres
    /// ([`HeightField::centre_heights`]) and one-cell holes filled for sampling
    /// ([`fill_one_cell_holes`]).
    fn finish(sums: CellSums) -> HeightField {
        let CellSums {
            x0_m,
            y0_m,
            cell_m,
            rows,
            cols,
            sum_x_m: mut sx,
            sum_y_m: mut sy,
            sum_z_m: mut sz,
            count,
        } = sums;
        cell_means(&mut sx, &mut sy, &mut sz, &count);
        let mut field = HeightField {
            x0_m,
            y0_m,
            cell_m,
            rows,
            cols,
            z_m: Vec::new(),
            zmean_m: sz,
            mx_m: sx,
            my_m: sy,
            count,
        };
        let centre = field.centre_heights();
        field.z_m = fill_one_cell_holes(centre, &field.count, rows, cols);
        field
    }

    /// Gradient of the cell means between cells `i0` and `i1` over their centroids' `coord`
    /// (`mx_m` or `my_m`): `None` when either is empty or the centroids (nearly) coincide.
    fn mean_slope(&self, i0: usize, i1: usize, coord: &[f64]) -> Option<f64> {
        let (za, zb) = (self.zmean_m[i0], self.zmean_m[i1]);
        let d = coord[i1] - coord[i0];
        (za.is_finite() && zb.is_finite() && d.abs() > 1e-9 * self.cell_m).then(|| (zb - za) / d)
    }

    /// Gradient at cell `i` along one axis from its neighbours `prev` and `next` on it (when
    /// inside the lattice): central when both give one, else one-sided.
    fn axis_slope(
        &self,
        prev: Option<usize>,
        i: usize,
        next: Option<usize>,
        coord: &[f64],
    ) -> Option<f64> {
        match (prev, next) {
            (Some(p), Some(n)) => self
                .mean_slope(p, n, coord)
                .or_else(|| self.mean_slope(i, n, coord))
                .or_else(|| self.mean_slope(p, i, coord)),
            (None, Some(n)) => self.mean_slope(i, n, coord),
            (Some(p), None) => self.mean_slope(p, i, coord),
            (None, None) => None,
        }
    }

    /// Every cell's height at its centre: the cell mean moved from the points' centroid with
    /// the local gradient ([`HeightField::axis_slope`]; none along an axis without one); NaN
    /// for empty cells.
    fn centre_heights(&self) -> Vec<f64> {
        let (rows, cols, cell_m) = (self.rows, self.cols, self.cell_m);
        let (sx, sy, sz) = (&self.mx_m, &self.my_m, &self.zmean_m);
        let mut zc = sz.clone();
        let idx = |r: usize, c: usize| r * cols + c;
        for r in 0..rows {
            for c in 0..cols {
                let i = idx(r, c);
                if self.count[i] == 0 {
                    continue;
                }
                let (cx, cy) = (
                    self.x0_m + (r as f64 + 0.5) * cell_m,
                    self.y0_m + (c as f64 + 0.5) * cell_m,
                );
                let gx = self.axis_slope(
                    (r > 0).then(|| idx(r - 1, c)),
                    i,
                    (r + 1 < rows).then(|| idx(r + 1, c)),
                    sx,
                );
                let gy = self.axis_slope(
                    (c > 0).then(|| idx(r, c - 1)),
                    i,
                    (c + 1 < cols).then(|| idx(r, c + 1)),
                    sy,
                );
                zc[i] = sz[i] + gx.unwrap_or(0.0) * (cx - sx[i]) + gy.unwrap_or(0.0) * (cy - sy[i]);
            }
        }
        zc
    }

    /// A coarser field with cells `factor × factor` times larger (count-weighted means).
    pub fn coarsen(&self, factor: usize) -> HeightField {
        let f = factor.max(1);
        let rows = self.rows.div_ceil(f);
        let cols = self.cols.div_ceil(f);
        let n = rows * cols;
        let (mut sx, mut sy, mut sz, mut count) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0u32; n]);
        for r in 0..self.rows {
            for c in 0..self.cols {
                let i = r * self.cols + c;
                let k = self.count[i];
                if k == 0 {
                    continue;
                }
                let j = (r / f) * cols + c / f;
                let kf = k as f64;
                sx[j] += self.mx_m[i] * kf;
                sy[j] += self.my_m[i] * kf;
                sz[j] += self.zmean_m[i] * kf;
                count[j] += k;
            }
        }
        Self::finish(CellSums {
            x0_m: self.x0_m,
            y0_m: self.y0_m,
            cell_m: self.cell_m * f as f64,
            rows,
            cols,
            sum_x_m: sx,
            sum_y_m: sy,
            sum_z_m: sz,
            count,
        })
    }

    /// Number of non-empty cells.
    pub fn valid_cells(&self) -> usize {
        self.count.iter().filter(|&&k| k > 0).count()
    }

    /// Height at cell (r, c), NaN when empty or outside.
    #[inline]
    pub fn at(&self, r: usize, c: usize) -> f64 {
        if r < self.rows && c < self.cols {
            self.z_m[r * self.cols + c]
        } else {
            f64::NAN
        }
    }

    /// Row-major index of the cell containing (x, y), `None` outside the grid.
    pub fn cell_index(&self, x: f64, y: f64) -> Option<usize> {
        let fr = (x - self.x0_m) / self.cell_m;
        let fc = (y - self.y0_m) / self.cell_m;
        if !(fr >= 0.0 && fc >= 0.0) {
            return None;
        }
        let (r, c) = (fr as usize, fc as usize);
        (r < self.rows && c < self.cols).then_some(r * self.cols + c)
    }

    /// True when the cell containing (x, y) is non-empty.
    pub fn covers(&self, x: f64, y: f64) -> bool {
        let fr = (x - self.x0_m) / self.cell_m;
        let fc = (y - self.y0_m) / self.cell_m;
        if !(fr >= 0.0 && fc >= 0.0) {
            return false;
        }
        let (r, c) = (fr as usize, fc as usize);
        r < self.rows && c < self.cols && self.count[r * self.cols + c] > 0
    }

    /// Bilinear height and gradient between cell centres; `None` outside or next to an empty
    /// cell.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> Option<Sample> {
        let fr = (x - self.x0_m) / self.cell_m - 0.5;
        let fc = (y - self.y0_m) / self.cell_m - 0.5;
        if !(fr >= 0.0 && fc >= 0.0) {
            return None;
        }
        let (r0, c0) = (fr as usize, fc as usize);
        if r0 + 1 >= self.rows || c0 + 1 >= self.cols {
            return None;
        }
        let (dr, dc) = (fr - r0 as f64, fc - c0 as f64);
        let i = r0 * self.cols + c0;
        let z00 = self.z_m[i];
        let z01 = self.z_m[i + 1];
        let z10 = self.z_m[i + self.cols];
        let z11 = self.z_m[i + self.cols + 1];
        let z = (z00 * (1.0 - dc) + z01 * dc) * (1.0 - dr) + (z10 * (1.0 - dc) + z11 * dc) * dr;
        if !z.is_finite() {
            return None;
        }
        let dz_dx = ((z10 - z00) * (1.0 - dc) + (z11 - z01) * dc) / self.cell_m;
        let dz_dy = ((z01 - z00) * (1.0 - dr) + (z11 - z10) * dr) / self.cell_m;
        Some(Sample {
            z_m: z,
            dz_dx,
            dz_dy,
        })
    }

    /// Centre of cell (r, c) as (x, y).
    pub fn center(&self, r: usize, c: usize) -> (f64, f64) {
        (
            self.x0_m + (r as f64 + 0.5) * self.cell_m,
            self.y0_m + (c as f64 + 0.5) * self.cell_m,
        )
    }

    /// The non-empty cells as points `[mean x, mean y, mean z]` with their counts.
    pub fn cell_points(&self) -> Vec<([f64; 3], u32)> {
        (0..self.z_m.len())
            .filter(|&i| self.count[i] > 0)
            .map(|i| ([self.mx_m[i], self.my_m[i], self.zmean_m[i]], self.count[i]))
            .collect()
    }

    /// Bounding box `(min_x, min_y, max_x, max_y)` of the grid.
    pub fn extent(&self) -> (f64, f64, f64, f64) {
        (
            self.x0_m,
            self.y0_m,
            self.x0_m + self.rows as f64 * self.cell_m,
            self.y0_m + self.cols as f64 * self.cell_m,
        )
    }
}

/// Sums to means in place (`Σ/count`); NaN in every vector for an empty cell.
fn cell_means(sx: &mut [f64], sy: &mut [f64], sz: &mut [f64], count: &[u32]) {
    for i in 0..count.len() {
        if count[i] > 0 {
            let k = count[i] as f64;
            sx[i] /= k;
            sy[i] /= k;
            sz[i] /= k;
        } else {
            sx[i] = f64::NAN;
            sy[i] = f64::NAN;
            sz[i] = f64::NAN;
        }
    }
}

/// One-cell holes (pings about one cell apart along track leave them): the centre height
/// `centre` of an empty interior cell is interpolated linearly between the two opposite
/// neighbours (both axes averaged when both are available), so bilinear sampling works across
/// the hole. The cell stays empty as data (count 0: no residual point, not a valid cell).
fn fill_one_cell_holes(centre: Vec<f64>, count: &[u32], rows: usize, cols: usize) -> Vec<f64> {
    let mut zc = centre.clone();
    let idx = |r: usize, c: usize| r * cols + c;
    for r in 1..rows.saturating_sub(1) {
        for c in 1..cols.saturating_sub(1) {
            let i = idx(r, c);
            if count[i] > 0 {
                continue;
            }
            let pair = |a: usize, b: usize| {
                let (za, zb) = (centre[a], centre[b]);
                (za.is_finite() && zb.is_finite()).then_some(0.5 * (za + zb))
            };
            let along_x = pair(idx(r - 1, c), idx(r + 1, c));
            let along_y = pair(idx(r, c - 1), idx(r, c + 1));
            zc[i] = match (along_x, along_y) {
                (Some(a), Some(b)) => 0.5 * (a + b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => f64::NAN,
            };
        }
    }
    zc
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane_points(n: usize) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (i as f64 * 0.05, j as f64 * 0.05 - 1.0);
                v.push([x as f32, y as f32, (0.3 * x - 0.2 * y + 10.0) as f32]);
            }
        }
        v
    }

    #[test]
    fn one_cell_hole_is_interpolated_for_sampling_only() {
        // A plane sampled on a 0.1 m lattice with the points of one cell removed.
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (x, y) = (0.025 + 0.05 * i as f64, 0.025 + 0.05 * j as f64);
                let hole = (0.5..0.6).contains(&x) && (0.5..0.6).contains(&y);
                if !hole {
                    pts.push([x as f32, y as f32, (1.0 + 0.2 * x - 0.1 * y) as f32]);
                }
            }
        }
        let h = HeightField::from_points(pts.iter(), 0.1).unwrap();
        let k = h.cell_index(0.55, 0.55).unwrap();
        assert_eq!(h.count[k], 0);
        assert!(h.zmean_m[k].is_nan());
        let s = h.sample(0.55, 0.55).unwrap();
        assert!(
            (s.z_m - (1.0 + 0.2 * 0.55 - 0.1 * 0.55)).abs() < 1e-5,
            "{s:?}"
        );
        assert_eq!(h.valid_cells(), 399);
    }

    #[test]
    fn plane_is_reproduced_with_gradient() {
        let pts = plane_points(60);
        let h = HeightField::from_points(pts.iter(), 0.2).unwrap();
        let s = h.sample(1.3, 0.4).unwrap();
        assert!(
            (s.z_m - (0.3 * 1.3 - 0.2 * 0.4 + 10.0)).abs() < 1e-5,
            "{s:?}"
        );
        assert!((s.dz_dx - 0.3).abs() < 1e-4 && (s.dz_dy + 0.2).abs() < 1e-4);
        assert!(h.sample(-5.0, 0.0).is_none());
        let c = h.coarsen(2);
        assert_eq!(c.cell_m, 0.4);
        assert_eq!(
            c.count.iter().map(|&k| k as usize).sum::<usize>(),
            pts.len()
        );
        let s = c.sample(1.3, 0.4).unwrap();
        assert!((s.z_m - (0.3 * 1.3 - 0.2 * 0.4 + 10.0)).abs() < 1e-4);
    }

    #[test]
    fn from_sums_matches_from_points() {
        let pts = plane_points(20);
        let h = HeightField::from_points(pts.iter(), 0.2).unwrap();
        let mut sums = CellSums {
            x0_m: h.x0_m,
            y0_m: h.y0_m,
            cell_m: h.cell_m,
            rows: h.rows,
            cols: h.cols,
            sum_x_m: vec![0.0; h.rows * h.cols],
            sum_y_m: vec![0.0; h.rows * h.cols],
            sum_z_m: vec![0.0; h.rows * h.cols],
            count: vec![0; h.rows * h.cols],
        };
        for p in &pts {
            let i = h.cell_index(p[0] as f64, p[1] as f64).unwrap();
            sums.sum_x_m[i] += p[0] as f64;
            sums.sum_y_m[i] += p[1] as f64;
            sums.sum_z_m[i] += p[2] as f64;
            sums.count[i] += 1;
        }
        let bad = CellSums {
            count: vec![0; 3],
            ..sums.clone()
        };
        assert!(HeightField::from_sums(bad).is_none());
        assert_eq!(HeightField::from_sums(sums).unwrap(), h);
    }

    #[test]
    fn empty_and_bad_input() {
        let none: Vec<[f32; 3]> = vec![[f32::NAN, 0.0, 0.0]];
        assert!(HeightField::from_points(none.iter(), 0.1).is_none());
        let one = [[0.0f32, 0.0, 1.0]];
        assert!(HeightField::from_points(one.iter(), 0.0).is_none());
        let h = HeightField::from_points(one.iter(), 0.1).unwrap();
        assert_eq!(h.valid_cells(), 1);
        assert!(h.covers(0.05, 0.05) && !h.covers(0.15, 0.05));
    }

    #[test]
    fn cell_means_divide_by_count_and_mark_empty_cells() {
        let (mut sx, mut sy, mut sz) = (vec![3.0, 5.0], vec![6.0, 1.0], vec![9.0, 2.0]);
        cell_means(&mut sx, &mut sy, &mut sz, &[3, 0]);
        assert_eq!((sx[0], sy[0], sz[0]), (1.0, 2.0, 3.0));
        assert!(sx[1].is_nan() && sy[1].is_nan() && sz[1].is_nan());
    }

    /// A 1×3 row along y of cell means (no x neighbours).
    fn row_field(zmean: [f64; 3], my: [f64; 3]) -> HeightField {
        HeightField {
            x0_m: 0.0,
            y0_m: 0.0,
            cell_m: 1.0,
            rows: 1,
            cols: 3,
            z_m: vec![f64::NAN; 3],
            zmean_m: zmean.to_vec(),
            mx_m: vec![0.5; 3],
            my_m: my.to_vec(),
            count: zmean.iter().map(|z| u32::from(z.is_finite())).collect(),
        }
    }

    #[test]
    fn axis_slope_is_central_then_one_sided() {
        let h = row_field([1.0, 2.0, 5.0], [0.5, 1.5, 2.5]);
        let my = h.my_m.clone();
        assert_eq!(h.mean_slope(0, 2, &my), Some(2.0));
        assert_eq!(h.axis_slope(Some(0), 1, Some(2), &my), Some(2.0));
        assert_eq!(h.axis_slope(None, 1, Some(2), &my), Some(3.0));
        assert_eq!(h.axis_slope(Some(0), 1, None, &my), Some(1.0));
        assert_eq!(h.axis_slope(None, 1, None, &my), None);
        let gap = row_field([1.0, 2.0, f64::NAN], [0.5, 1.5, f64::NAN]);
        let my = gap.my_m.clone();
        assert_eq!(gap.axis_slope(Some(0), 1, Some(2), &my), Some(1.0));
        let same = row_field([1.0, 2.0, 5.0], [0.5, 0.5, 0.5]);
        let my = same.my_m.clone();
        assert_eq!(same.mean_slope(0, 1, &my), None);
    }

    #[test]
    fn centre_heights_move_means_to_the_centre_along_the_slope() {
        // z = 2·y sampled at centroids off the cell centres (0.5, 1.5, 2.5).
        let my = [0.2, 1.9, 2.6];
        let h = row_field(my.map(|y| 2.0 * y), my);
        let zc = h.centre_heights();
        for (c, want) in [1.0, 3.0, 5.0].iter().enumerate() {
            assert!((zc[c] - want).abs() < 1e-12, "{c}: {}", zc[c]);
        }
        let empty = row_field([1.0, f64::NAN, 5.0], [0.5, f64::NAN, 2.5]);
        let zc = empty.centre_heights();
        assert!(zc[1].is_nan());
        assert_eq!((zc[0], zc[2]), (1.0, 5.0));
    }

    #[test]
    fn fill_one_cell_holes_averages_opposite_neighbours() {
        let n = f64::NAN;
        // 3×3, centre empty: both axes, one axis, none.
        let both = [n, 1.0, n, 2.0, n, 4.0, n, 3.0, n];
        let count = [0, 1, 0, 1, 0, 1, 0, 1, 0];
        let z = fill_one_cell_holes(both.to_vec(), &count, 3, 3);
        assert_eq!(z[4], 0.5 * (0.5 * (1.0 + 3.0) + 0.5 * (2.0 + 4.0)));
        assert!(z[0].is_nan(), "edge cells stay empty");
        let x_only = [n, 1.0, n, n, n, 4.0, n, 3.0, n];
        assert_eq!(fill_one_cell_holes(x_only.to_vec(), &count, 3, 3)[4], 2.0);
        let none = [n, 1.0, n, n, n, 4.0, n, n, n];
        assert!(fill_one_cell_holes(none.to_vec(), &count, 3, 3)[4].is_nan());
        let full = [0.0, 1.0, 0.0, 2.0, 7.0, 4.0, 0.0, 3.0, 0.0];
        assert_eq!(fill_one_cell_holes(full.to_vec(), &[1; 9], 3, 3)[4], 7.0);
    }
}
