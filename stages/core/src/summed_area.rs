//! Summed-area tables (integral images) over a row-major raster: any axis-aligned rectangle's
//! sum in four lookups, `S(r0..r1, c0..c1) = T[r1][c1] − T[r0][c1] − T[r1][c0] + T[r0][c0]`
//! with `T[r][c] = Σ_{r' < r, c' < c} v[r'][c']` (Crow 1984).

/// A summed-area table of `rows × cols` values.
#[derive(Debug, Clone)]
pub struct SummedArea {
    cols: usize,
    table: Vec<f64>,
}

impl SummedArea {
    /// The table of `value(i)` for every cell index `i = r·cols + c` (non-finite values count
    /// as 0).
    pub fn new(rows: usize, cols: usize, value: impl Fn(usize) -> f64) -> Self {
        let w = cols + 1;
        let mut table = vec![0.0f64; (rows + 1) * w];
        for r in 0..rows {
            let mut row_sum = 0.0;
            for c in 0..cols {
                let v = value(r * cols + c);
                row_sum += if v.is_finite() { v } else { 0.0 };
                table[(r + 1) * w + c + 1] = table[r * w + c + 1] + row_sum;
            }
        }
        SummedArea { cols, table }
    }

    /// Sum over rows `r0..r1` and columns `c0..c1` (half-open; bounds must lie within the
    /// raster, `r0 ≤ r1`, `c0 ≤ c1`).
    #[inline]
    pub fn sum(&self, r0: usize, c0: usize, r1: usize, c1: usize) -> f64 {
        let w = self.cols + 1;
        self.table[r1 * w + c1] - self.table[r0 * w + c1] - self.table[r1 * w + c0]
            + self.table[r0 * w + c0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangle_sums_match_brute_force() {
        let (rows, cols) = (7, 9);
        let v = |i: usize| {
            if i % 5 == 2 {
                f64::NAN
            } else {
                (i * 31 % 13) as f64 - 6.0
            }
        };
        let t = SummedArea::new(rows, cols, v);
        for r0 in 0..=rows {
            for r1 in r0..=rows {
                for (c0, c1) in [(0, cols), (2, 5), (3, 3), (8, 9)] {
                    let mut want = 0.0;
                    for r in r0..r1 {
                        for c in c0..c1 {
                            let x = v(r * cols + c);
                            if x.is_finite() {
                                want += x;
                            }
                        }
                    }
                    assert!((t.sum(r0, c0, r1, c1) - want).abs() < 1e-9);
                }
            }
        }
    }
}
