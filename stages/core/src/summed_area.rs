//! Summed-area tables (integral images) over a row-major raster: any axis-aligned rectangle's
//! sum in four lookups, `S(r0..r1, c0..c1) = T[r1][c1] − T[r0][c1] − T[r1][c0] + T[r0][c0]`
//! with `T[r][c] = Σ_{r' < r, c' < c} v[r'][c']` (Crow 1984).

/// A summed-area table of `rows × cols` values (one channel of [`SummedAreas`]).
#[derive(Debug, Clone)]
pub struct SummedArea(SummedAreas<1>);

impl SummedArea {
    /// The table of `value(i)` for every cell index `i = r·cols + c` (non-finite values count
    /// as 0).
    pub fn new(rows: usize, cols: usize, value: impl Fn(usize) -> f64) -> Self {
        SummedArea(SummedAreas::new(rows, cols, |i| [value(i)]))
    }

    /// Sum over rows `r0..r1` and columns `c0..c1` (half-open; bounds must lie within the
    /// raster, `r0 ≤ r1`, `c0 ≤ c1`).
    #[inline]
    pub fn sum(&self, r0: usize, c0: usize, r1: usize, c1: usize) -> f64 {
        self.0.sum(r0, c0, r1, c1)[0]
    }
}

/// `N` summed-area tables over one raster, interleaved: one rectangle's `N` sums read four
/// neighbouring entries instead of `4N` scattered ones. Each channel is summed exactly as a
/// [`SummedArea`] of that channel (which is the one-channel case).
#[derive(Debug, Clone)]
pub struct SummedAreas<const N: usize> {
    cols: usize,
    table: Vec<[f64; N]>,
}

impl<const N: usize> SummedAreas<N> {
    /// The tables of the `N` channels `value(i)` for every cell index `i = r·cols + c`
    /// (non-finite values count as 0).
    pub fn new(rows: usize, cols: usize, value: impl Fn(usize) -> [f64; N]) -> Self {
        let w = cols + 1;
        let mut table = vec![[0.0f64; N]; (rows + 1) * w];
        for r in 0..rows {
            let mut row_sum = [0.0f64; N];
            for c in 0..cols {
                let v = value(r * cols + c);
                let above = table[r * w + c + 1];
                let out = &mut table[(r + 1) * w + c + 1];
                for k in 0..N {
                    row_sum[k] += if v[k].is_finite() { v[k] } else { 0.0 };
                    out[k] = above[k] + row_sum[k];
                }
            }
        }
        SummedAreas { cols, table }
    }

    /// Every channel's sum over rows `r0..r1` and columns `c0..c1` (half-open; bounds must lie
    /// within the raster, `r0 ≤ r1`, `c0 ≤ c1`).
    #[inline]
    pub fn sum(&self, r0: usize, c0: usize, r1: usize, c1: usize) -> [f64; N] {
        let w = self.cols + 1;
        let (a, b) = (&self.table[r1 * w + c1], &self.table[r0 * w + c1]);
        let (c, d) = (&self.table[r1 * w + c0], &self.table[r0 * w + c0]);
        std::array::from_fn(|k| a[k] - b[k] - c[k] + d[k])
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

    #[test]
    fn interleaved_tables_equal_single_tables_bit_for_bit() {
        let (rows, cols) = (11, 13);
        let v = |i: usize, k: usize| match (i + k) % 7 {
            3 => f64::NAN,
            5 => f64::INFINITY,
            _ => ((i * 7919 + k * 31) % 101) as f64 * 0.37 - 17.0,
        };
        let many = SummedAreas::<3>::new(rows, cols, |i| std::array::from_fn(|k| v(i, k)));
        let single: Vec<SummedArea> = (0..3)
            .map(|k| SummedArea::new(rows, cols, |i| v(i, k)))
            .collect();
        for (r0, r1, c0, c1) in [
            (0, rows, 0, cols),
            (2, 7, 3, 3),
            (4, 9, 1, 12),
            (10, 11, 0, 5),
        ] {
            let got = many.sum(r0, c0, r1, c1);
            for k in 0..3 {
                assert_eq!(got[k].to_bits(), single[k].sum(r0, c0, r1, c1).to_bits());
            }
        }
    }
}
