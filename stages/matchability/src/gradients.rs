//! The per-cell samples every metric starts from: each observed cell's point (the mean of its
//! data, as the registration uses it) with the height gradient at the cell, of all the
//! window's data and of each of its two independent halves.
//!
//! Gradients are central differences of the cell-centre heights,
//! `∂z/∂x = (z[r+1, c] − z[r−1, c])/2h`, `∂z/∂y = (z[r, c+1] − z[r, c−1])/2h`. The registration's
//! bilinear gradient at a point is a one-sided difference half a cell away along each axis; on
//! terrain oblique to the lattice (ripples) that staggering puts a lattice-bound component
//! across the true gradient, which the registration's two submaps (on lattices of unrelated
//! phase) do not share and its noise-floor test discards, but two halves on one lattice
//! would share. Central differences have no such component.

use seachange_slam::heightfield::HeightField;

/// One observed cell of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellSample {
    /// Mean x (north-aligned) of the cell's data, relative to the window centre, m.
    pub x_m: f64,
    /// Mean y (east-aligned), m.
    pub y_m: f64,
    /// Mean height (down), m.
    pub z_m: f64,
    /// ∂z/∂x at the cell, all data.
    pub dz_dx: f64,
    /// ∂z/∂y at the cell, all data.
    pub dz_dy: f64,
    /// `[∂z/∂x, ∂z/∂y]` of half 0 and half 1 at the cell, when both have them.
    pub halves: Option<[[f64; 2]; 2]>,
}

/// Central-difference gradient of `f` at cell `(r, c)`; `None` on the border or next to a
/// cell without a height.
pub fn central_gradient(f: &HeightField, r: usize, c: usize) -> Option<[f64; 2]> {
    if r == 0 || c == 0 || r + 1 >= f.rows || c + 1 >= f.cols {
        return None;
    }
    let z = |r: usize, c: usize| f.z_m[r * f.cols + c];
    let gx = (z(r + 1, c) - z(r - 1, c)) / (2.0 * f.cell_m);
    let gy = (z(r, c + 1) - z(r, c - 1)) / (2.0 * f.cell_m);
    (gx.is_finite() && gy.is_finite()).then_some([gx, gy])
}

/// Every observed cell of `all` with a gradient, with the halves' gradients where both have
/// them (the halves share `all`'s lattice).
pub fn cell_samples(all: &HeightField, halves: [&HeightField; 2]) -> Vec<CellSample> {
    (0..all.count.len())
        .filter(|&i| all.count[i] > 0)
        .filter_map(|i| {
            let (r, c) = (i / all.cols, i % all.cols);
            let g = central_gradient(all, r, c)?;
            let halves = central_gradient(halves[0], r, c)
                .zip(central_gradient(halves[1], r, c))
                .map(|(a, b)| [a, b]);
            Some(CellSample {
                x_m: all.mx_m[i],
                y_m: all.my_m[i],
                z_m: all.zmean_m[i],
                dz_dx: g[0],
                dz_dy: g[1],
                halves,
            })
        })
        .collect()
}
