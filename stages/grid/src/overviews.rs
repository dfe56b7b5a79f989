//! The overview pyramid of a GeoTIFF, computed here instead of by GDAL's COG writer (which
//! regenerates it through a compressed temporary file, about a third of a write).
//!
//! Levels: factors f = 2, 4, 8, … while the previous level's longer side exceeds the tile
//! side (GDAL's COG rule: the last overview fits in one tile). An overview cell of factor f is
//! the mean of the finite base cells in its f × f window (cut at the grid's north and east
//! edges; NaN when none is finite) — every level from the base, not from the level before, so
//! a window half no-data is the mean of the cells it has, not a mean of means.
//! Sizes are ⌈rows/f⌉ × ⌈cols/f⌉, as GDAL's in-memory driver allocates them.

/// Overview factors for a `rows × cols` grid tiled at `tile` (empty when it fits one tile).
pub fn overview_factors(rows: usize, cols: usize, tile: usize) -> Vec<usize> {
    let mut factors = Vec::new();
    let mut longer = rows.max(cols);
    let mut f = 1usize;
    while longer > tile && f < (1 << 20) {
        f *= 2;
        longer = rows.div_ceil(f).max(cols.div_ceil(f));
        factors.push(f);
    }
    factors
}

/// Per-cell sums and counts of the finite base cells under each cell of one level.
struct Level {
    rows: usize,
    cols: usize,
    sum: Vec<f64>,
    count: Vec<u32>,
}

impl Level {
    /// The first level (factor 2) straight from the base data (row 0 south), north-up: each
    /// cell the sum and count of the finite base cells of its 2 × 2 window.
    fn first(data: &[f32], rows: usize, cols: usize) -> Self {
        let (half_rows, half_cols) = (rows.div_ceil(2), cols.div_ceil(2));
        let mut sum = vec![0f64; half_rows * half_cols];
        let mut count = vec![0u32; half_rows * half_cols];
        for q in 0..rows {
            let south = rows - 1 - q;
            let dst = (q / 2) * half_cols;
            for (c, v) in data[south * cols..(south + 1) * cols].iter().enumerate() {
                if v.is_finite() {
                    sum[dst + c / 2] += f64::from(*v);
                    count[dst + c / 2] += 1;
                }
            }
        }
        Level {
            rows: half_rows,
            cols: half_cols,
            sum,
            count,
        }
    }

    /// The next level: 2 × 2 cells summed (cut at the south and east edges, which are the
    /// north-up grid's last row and column).
    fn halved(&self) -> Self {
        let (rows, cols) = (self.rows.div_ceil(2), self.cols.div_ceil(2));
        let mut sum = vec![0f64; rows * cols];
        let mut count = vec![0u32; rows * cols];
        for r in 0..self.rows {
            let (src, dst) = (r * self.cols, (r / 2) * cols);
            for c in 0..self.cols {
                sum[dst + c / 2] += self.sum[src + c];
                count[dst + c / 2] += self.count[src + c];
            }
        }
        Level {
            rows,
            cols,
            sum,
            count,
        }
    }

    fn means(&self) -> Vec<f32> {
        self.sum
            .iter()
            .zip(&self.count)
            .map(|(s, &n)| {
                if n > 0 {
                    (s / f64::from(n)) as f32
                } else {
                    f32::NAN
                }
            })
            .collect()
    }
}

/// The overviews of `data` (row-major, `rows × cols`, row 0 **south**) at factors 2, 4, …,
/// 2^`levels`, each north-up (row 0 north) as GDAL writes it: `⌈rows/f⌉ × ⌈cols/f⌉` values,
/// the mean of the finite base cells of each f × f window (sums and counts carried from level
/// to level, so every level is the mean over the base cells, not a mean of means).
pub fn overviews_north_up(data: &[f32], rows: usize, cols: usize, levels: usize) -> Vec<Vec<f32>> {
    let mut out = Vec::with_capacity(levels);
    if levels == 0 || rows == 0 || cols == 0 || data.len() != rows * cols {
        return out;
    }
    let mut level = Level::first(data, rows, cols);
    out.push(level.means());
    for _ in 1..levels {
        level = level.halved();
        out.push(level.means());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_stop_when_a_level_fits_one_tile() {
        // The demo change grid: 1382 × 1372 → 691, 346, 173 (GDAL's COG makes three levels).
        assert_eq!(overview_factors(1382, 1372, 256), vec![2, 4, 8]);
        assert!(overview_factors(256, 100, 256).is_empty());
        assert_eq!(overview_factors(257, 10, 256), vec![2]);
        assert!(overview_factors(0, 0, 256).is_empty());
    }

    #[test]
    fn overview_is_the_mean_of_finite_cells_north_up() {
        // 3 rows × 3 cols, row 0 south:
        //   south  1 2 3
        //          4 N 6
        //   north  7 8 9
        let n = f32::NAN;
        let data = [1.0, 2.0, 3.0, 4.0, n, 6.0, 7.0, 8.0, 9.0];
        let o = &overviews_north_up(&data, 3, 3, 1)[0];
        assert_eq!(o.len(), 4);
        // North-up: the first overview row covers the north row (7 8 9) and the middle (4 N 6).
        assert_eq!(o[0], (7.0 + 8.0 + 4.0) / 3.0);
        assert_eq!(o[1], (9.0 + 6.0) / 2.0);
        assert_eq!(o[2], 1.5);
        assert_eq!(o[3], 3.0);
        // An all-NaN window stays no-data.
        let o = overviews_north_up(&[n, n, n, n], 2, 2, 1);
        assert!(o[0][0].is_nan());
    }

    #[test]
    fn every_level_matches_a_brute_force_mean_of_the_base() {
        let (rows, cols) = (37, 53);
        let data: Vec<f32> = (0..rows * cols)
            .map(|i| {
                if i % 7 == 3 {
                    f32::NAN
                } else {
                    (i % 13) as f32 * 0.25
                }
            })
            .collect();
        let all = overviews_north_up(&data, rows, cols, 3);
        assert_eq!(all.len(), 3);
        for (k, o) in all.iter().enumerate() {
            check_level(&data, (rows, cols), 2 << k, o);
        }
        // Bad sizes give no overviews, not a panic.
        assert!(overviews_north_up(&data, rows + 1, cols, 2).is_empty());
    }

    fn check_level(data: &[f32], (rows, cols): (usize, usize), f: usize, o: &[f32]) {
        let (h, w) = (rows.div_ceil(f), cols.div_ceil(f));
        assert_eq!(o.len(), h * w);
        for orow in 0..h {
            for oc in 0..w {
                let vals: Vec<f64> = (orow * f..((orow + 1) * f).min(rows))
                    .flat_map(|q| (oc * f..((oc + 1) * f).min(cols)).map(move |c| (q, c)))
                    .map(|(q, c)| data[(rows - 1 - q) * cols + c])
                    .filter(|v| v.is_finite())
                    .map(f64::from)
                    .collect();
                let got = o[orow * w + oc];
                if vals.is_empty() {
                    assert!(got.is_nan());
                } else {
                    let want = vals.iter().sum::<f64>() / vals.len() as f64;
                    assert!((f64::from(got) - want).abs() < 1e-6, "{f}: {orow} {oc}");
                }
            }
        }
    }
}
