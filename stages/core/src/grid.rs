//! A north/east raster with square metre cells.
//!
//! Cell `(row, col)` covers north ∈ [north0 + row·cell, north0 + (row+1)·cell) and
//! east ∈ [east0 + col·cell, east0 + (col+1)·cell). Row 0 is the *southernmost* row; exporters
//! that need north-up images flip rows.

use serde::{Deserialize, Serialize};

/// Geometry of a grid (no data).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// North coordinate of the south edge, m.
    pub north0_m: f64,
    /// East coordinate of the west edge, m.
    pub east0_m: f64,
    /// Cell size, m.
    pub cell_m: f64,
    /// Number of rows (north direction).
    pub rows: usize,
    /// Number of columns (east direction).
    pub cols: usize,
}

impl GridSpec {
    /// A `rows × cols` grid of `cell_m` cells with its south-west corner at the origin.
    pub fn at_origin(rows: usize, cols: usize, cell_m: f64) -> GridSpec {
        GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m,
            rows,
            cols,
        }
    }

    /// Smallest grid with cell `cell_m` aligned to multiples of `cell_m` covering the box.
    ///
    /// # Examples
    ///
    /// ```
    /// use seachange_core::grid::GridSpec;
    /// // Cells of 0.25 m aligned to multiples of 0.25 m, covering north 0.12–0.97 m, east −0.3–0.4 m.
    /// let spec = GridSpec::covering(0.12, -0.3, 0.97, 0.4, 0.25);
    /// assert_eq!((spec.north0_m, spec.east0_m), (0.0, -0.5));
    /// assert_eq!((spec.rows, spec.cols), (4, 4));
    /// ```
    pub fn covering(min_n: f64, min_e: f64, max_n: f64, max_e: f64, cell_m: f64) -> GridSpec {
        let n0 = (min_n / cell_m).floor() * cell_m;
        let e0 = (min_e / cell_m).floor() * cell_m;
        let rows = (((max_n - n0) / cell_m).floor() as usize) + 1;
        let cols = (((max_e - e0) / cell_m).floor() as usize) + 1;
        GridSpec {
            north0_m: n0,
            east0_m: e0,
            cell_m,
            rows,
            cols,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// True when the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Cell index of a point, `None` outside.
    ///
    /// # Examples
    ///
    /// ```
    /// use seachange_core::grid::GridSpec;
    /// let spec = GridSpec::at_origin(2, 3, 1.0); // 2 rows (north) × 3 columns (east) of 1 m
    /// assert_eq!(spec.index(1.5, 2.2), Some(5)); // row 1, column 2, row-major
    /// assert_eq!(spec.index(-0.1, 0.0), None); // south of the grid
    /// assert_eq!(spec.center(1, 2), (1.5, 2.5));
    /// ```
    pub fn index(&self, north_m: f64, east_m: f64) -> Option<usize> {
        let r = ((north_m - self.north0_m) / self.cell_m).floor();
        let c = ((east_m - self.east0_m) / self.cell_m).floor();
        if r >= 0.0 && c >= 0.0 && (r as usize) < self.rows && (c as usize) < self.cols {
            Some(r as usize * self.cols + c as usize)
        } else {
            None
        }
    }

    /// Centre of cell `(row, col)` as (north, east).
    pub fn center(&self, row: usize, col: usize) -> (f64, f64) {
        (
            self.north0_m + (row as f64 + 0.5) * self.cell_m,
            self.east0_m + (col as f64 + 0.5) * self.cell_m,
        )
    }
}

/// A grid of values.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    /// Geometry.
    pub spec: GridSpec,
    /// Row-major values, row 0 south.
    pub data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A grid filled with `value`.
    pub fn filled(spec: GridSpec, value: T) -> Self {
        Grid {
            spec,
            data: vec![value; spec.len()],
        }
    }

    /// Value at (row, col).
    pub fn get(&self, row: usize, col: usize) -> Option<&T> {
        if row < self.spec.rows && col < self.spec.cols {
            self.data.get(row * self.spec.cols + col)
        } else {
            None
        }
    }
}

impl Grid<f64> {
    /// Bilinear sample at (north, east) between cell centres; NaN outside or next to NaN.
    ///
    /// # Examples
    ///
    /// ```
    /// use seachange_core::grid::{Grid, GridSpec};
    /// // Row 0 (south): 0, 1; row 1: 2, 3 — values at the cell centres.
    /// let g = Grid { spec: GridSpec::at_origin(2, 2, 1.0), data: vec![0.0, 1.0, 2.0, 3.0] };
    /// assert_eq!(g.sample_bilinear(0.5, 0.5), 0.0); // a cell centre
    /// assert_eq!(g.sample_bilinear(1.0, 1.0), 1.5); // between the four centres
    /// assert!(g.sample_bilinear(0.2, 0.5).is_nan()); // outside the centres' hull
    /// ```
    pub fn sample_bilinear(&self, north_m: f64, east_m: f64) -> f64 {
        let s = &self.spec;
        let fr = (north_m - s.north0_m) / s.cell_m - 0.5;
        let fc = (east_m - s.east0_m) / s.cell_m - 0.5;
        if !(fr >= 0.0 && fc >= 0.0) {
            return f64::NAN;
        }
        let (r0, c0) = (fr.floor() as usize, fc.floor() as usize);
        if r0 + 1 >= s.rows || c0 + 1 >= s.cols {
            return f64::NAN;
        }
        let (dr, dc) = (fr - r0 as f64, fc - c0 as f64);
        let v = |r: usize, c: usize| self.data[r * s.cols + c];
        let top = v(r0, c0) * (1.0 - dc) + v(r0, c0 + 1) * dc;
        let bot = v(r0 + 1, c0) * (1.0 - dc) + v(r0 + 1, c0 + 1) * dc;
        top * (1.0 - dr) + bot * dr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covering_and_index() {
        let s = GridSpec::covering(-1.02, 3.0, 1.0, 4.0, 0.05);
        assert_eq!(s.index(-1.02, 3.0), Some(0));
        assert!(s.index(1.0, 4.0).is_some());
        assert!(s.index(1.2, 4.0).is_none());
    }

    #[test]
    fn bilinear_reproduces_plane() {
        let spec = GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 1.0,
            rows: 4,
            cols: 5,
        };
        let mut g = Grid::filled(spec, 0.0);
        for r in 0..4 {
            for c in 0..5 {
                let (n, e) = spec.center(r, c);
                g.data[r * 5 + c] = 2.0 * n - e;
            }
        }
        let v = g.sample_bilinear(1.7, 2.2);
        assert!((v - (3.4 - 2.2)).abs() < 1e-12);
    }
}
