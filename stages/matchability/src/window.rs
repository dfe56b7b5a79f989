//! A window: the square lattice of registration cells a submap centred on a point would have,
//! filled from a depth raster (each raster cell a point at its centre) or from soundings.
//! Besides the sums of all its data it keeps two *halves* with disjoint data (raster cells
//! in a checkerboard, soundings alternately): two independent surveys of the same ground, whose
//! gradient noise is independent, as the registration's two submaps are.
//!
//! The window's frame is the registration's level frame at the window centre: x north-aligned,
//! y east-aligned, z down (for a raster in a projected CRS, x follows grid north).

use seachange_core::grid::GridSpec;
use seachange_slam::heightfield::CellSums;

/// A depth raster (m, positive down), row-major with row 0 south like every seachange grid;
/// NaN = no data.
#[derive(Debug, Clone, Copy)]
pub struct DepthRaster<'a> {
    /// Geometry (north/east of a projected CRS, or site NED).
    pub spec: GridSpec,
    /// Depths, `spec.len()` of them.
    pub depth_m: &'a [f32],
}

/// The cell lattice of one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowLattice {
    /// Centre north (or northing), m.
    pub centre_north_m: f64,
    /// Centre east (or easting), m.
    pub centre_east_m: f64,
    /// Registration cell, m.
    pub cell_m: f64,
    /// Cells per side.
    pub cells: usize,
}

impl WindowLattice {
    /// The lattice of a `window_m` square (rounded to whole cells, at least 1) of `cell_m`
    /// cells centred on (north, east).
    pub fn new(centre_north_m: f64, centre_east_m: f64, window_m: f64, cell_m: f64) -> Self {
        let cells = (window_m / cell_m).round().max(1.0) as usize;
        WindowLattice {
            centre_north_m,
            centre_east_m,
            cell_m,
            cells,
        }
    }

    /// Half the side, m.
    pub fn half_m(&self) -> f64 {
        0.5 * self.cells as f64 * self.cell_m
    }

    /// Cells of the lattice.
    pub fn len(&self) -> usize {
        self.cells * self.cells
    }

    /// True for an empty lattice (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.cells == 0
    }

    /// Zeroed window sums on the lattice.
    pub fn empty_window(&self) -> WindowSums {
        WindowSums {
            all: self.empty_sums(),
            halves: [self.empty_sums(), self.empty_sums()],
        }
    }

    /// Zeroed sums on the lattice (window frame: origin at the centre).
    pub fn empty_sums(&self) -> CellSums {
        let n = self.len();
        CellSums {
            x0_m: -self.half_m(),
            y0_m: -self.half_m(),
            cell_m: self.cell_m,
            rows: self.cells,
            cols: self.cells,
            sum_x_m: vec![0.0; n],
            sum_y_m: vec![0.0; n],
            sum_z_m: vec![0.0; n],
            count: vec![0; n],
        }
    }

    /// The cell of a point (world north, east) and its window-frame (x, y); `None` outside.
    #[inline]
    pub fn locate(&self, north_m: f64, east_m: f64) -> Option<(usize, f64, f64)> {
        let (x, y) = (north_m - self.centre_north_m, east_m - self.centre_east_m);
        let fr = (x + self.half_m()) / self.cell_m;
        let fc = (y + self.half_m()) / self.cell_m;
        if !(fr >= 0.0 && fc >= 0.0) {
            return None;
        }
        let (r, c) = (fr as usize, fc as usize);
        (r < self.cells && c < self.cells).then_some((r * self.cells + c, x, y))
    }
}

/// The sums of a window: all its data and the two disjoint halves.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSums {
    /// Every point.
    pub all: CellSums,
    /// The points of half 0 and half 1.
    pub halves: [CellSums; 2],
}

fn accumulate(s: &mut CellSums, i: usize, x: f64, y: f64, z: f64) {
    s.sum_x_m[i] += x;
    s.sum_y_m[i] += y;
    s.sum_z_m[i] += z;
    s.count[i] += 1;
}

impl WindowSums {
    /// Add the sums of `count` points (x, y in the window frame) to cell `i` and to half
    /// `half % 2`.
    pub fn add_cell(&mut self, i: usize, half: usize, sum_xyz_m: [f64; 3], count: u32) {
        for s in [&mut self.all, &mut self.halves[half % 2]] {
            s.sum_x_m[i] += sum_xyz_m[0];
            s.sum_y_m[i] += sum_xyz_m[1];
            s.sum_z_m[i] += sum_xyz_m[2];
            s.count[i] += count;
        }
    }

    /// Add a point (world north, east, down) to the window and to half `half % 2`; false when
    /// it is outside the window or not finite.
    #[inline]
    pub fn add(
        &mut self,
        lattice: &WindowLattice,
        north_m: f64,
        east_m: f64,
        down_m: f64,
        half: usize,
    ) -> bool {
        if !down_m.is_finite() {
            return false;
        }
        let Some((i, x, y)) = lattice.locate(north_m, east_m) else {
            return false;
        };
        accumulate(&mut self.all, i, x, y, down_m);
        accumulate(&mut self.halves[half % 2], i, x, y, down_m);
        true
    }
}

/// Rows and columns of the raster cells whose centres fall inside the window.
pub fn raster_span(
    raster: &GridSpec,
    lattice: &WindowLattice,
) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let h = lattice.half_m();
    let range = |centre: f64, origin: f64, n: usize| {
        let a = ((centre - h - origin) / raster.cell_m - 0.5).ceil();
        let b = ((centre + h - origin) / raster.cell_m - 0.5).floor() + 1.0;
        let a = a.clamp(0.0, n as f64) as usize;
        let b = b.clamp(0.0, n as f64) as usize;
        a..b.max(a)
    };
    (
        range(lattice.centre_north_m, raster.north0_m, raster.rows),
        range(lattice.centre_east_m, raster.east0_m, raster.cols),
    )
}

/// The window's sums from the raster cells whose centres fall inside it (halves: the
/// checkerboard of raster cells, `(row + col) % 2`).
pub fn window_from_raster(raster: &DepthRaster<'_>, lattice: &WindowLattice) -> WindowSums {
    let s = &raster.spec;
    let mut sums = lattice.empty_window();
    let (rows, cols) = raster_span(s, lattice);
    for r in rows {
        for c in cols.clone() {
            let d = raster.depth_m[r * s.cols + c];
            let (n, e) = s.center(r, c);
            sums.add(lattice, n, e, f64::from(d), r + c);
        }
    }
    sums
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raster_cells_fill_the_window_lattice() {
        // 5 cm raster, 10 cm window cells: four raster cells per window cell.
        let spec = GridSpec {
            north0_m: 100.0,
            east0_m: 200.0,
            cell_m: 0.05,
            rows: 200,
            cols: 200,
        };
        let depth: Vec<f32> = (0..spec.len()).map(|i| 20.0 + (i % 7) as f32).collect();
        let raster = DepthRaster {
            spec,
            depth_m: &depth,
        };
        let w = WindowLattice::new(105.0, 205.0, 2.0, 0.1);
        assert_eq!(w.cells, 20);
        let sums = window_from_raster(&raster, &w);
        assert!(
            sums.all.count.iter().all(|&k| k == 4),
            "{:?}",
            &sums.all.count[..5]
        );
        assert!(sums.halves.iter().all(|h| h.count.iter().all(|&k| k == 2)));
        // Partly outside the raster: only the inside is filled.
        let edge = WindowLattice::new(100.0, 205.0, 2.0, 0.1);
        let sums = window_from_raster(&raster, &edge);
        let filled = sums.all.count.iter().filter(|&&k| k > 0).count();
        assert_eq!(filled, 200);
        let far = WindowLattice::new(0.0, 0.0, 2.0, 0.1);
        assert!(
            window_from_raster(&raster, &far)
                .all
                .count
                .iter()
                .all(|&k| k == 0)
        );
    }
}
