//! Gap-filled cells in change detection (`[change] use_interpolated`).
//!
//! By default a pair compares observed cells only (`bathymetry_<method>.tif`). With
//! `use_interpolated = true` each side also reads the grid stage's `surface_<method>.tif`
//! (band 1 elevation, band 2 1-σ uncertainty, band 3 interpolated flag) and takes the
//! surface's elevation in the cells the bathymetry leaves empty and the surface marks
//! interpolated (flag 1); observed cells are unchanged. Such a cell has no soundings, so its
//! term of σ_Δ is the larger of what the error model gives a one-sounding cell (the session's
//! median spread and self-consistency) and the filled cell's own σ² (natural-neighbour
//! weighted data variance plus the calibrated distance term, crate::sigma).
//!
//! A compared cell (Δ and its class defined) "uses" interpolation when the `from` cell is
//! interpolated or `to`'s sample draws on an interpolated cell (bilinear: any of its four
//! neighbours; nearest: that cell); [`InterpolatedUse`] counts them and is published with
//! the pair's statistics.

use crate::surfaces::{PairGrid, SessionGrid};
use seachange_grid::read_geotiff;
use serde::Serialize;
use std::path::Path;

/// How many compared cells rest on interpolated elevations.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct InterpolatedUse {
    /// Compared cells with an interpolated elevation on either side.
    pub cells: u64,
    /// Of which interpolated in `from`.
    pub from_cells: u64,
    /// Of which interpolated in `to` (its sample drew on an interpolated cell).
    pub to_cells: u64,
}

/// Add the interpolated cells of `<dir>/surface_<method>.tif` to `grid` (read from the same
/// folder's bathymetry): elevation and fill σ where the bathymetry is empty and the surface's
/// flag is 1. Returns the number of cells added; an error names the file.
pub fn add_surface(grid: &mut SessionGrid, dir: &Path, method: &str) -> Result<usize, String> {
    let path = dir.join(seachange_core::layout::products::surface_tif(method));
    let s = read_geotiff(&path).map_err(|e| e.to_string())?;
    if s.spec != grid.spec || s.bands.len() < 3 {
        return Err(format!(
            "{}: {} bands on a {} × {} lattice; expected elevation, uncertainty, interpolated on the bathymetry's {} × {}",
            path.display(),
            s.bands.len(),
            s.spec.rows,
            s.spec.cols,
            grid.spec.rows,
            grid.spec.cols
        ));
    }
    let c = &mut grid.cells;
    let n = c.elevation_m.len();
    c.interpolated = vec![false; n];
    c.fill_sigma_m = vec![f32::NAN; n];
    let mut added = 0;
    for i in 0..n {
        let (z, u, flag) = (s.bands[0][i], s.bands[1][i], s.bands[2][i]);
        if c.elevation_m[i].is_nan() && flag == 1.0 && z.is_finite() {
            c.elevation_m[i] = z;
            c.interpolated[i] = true;
            c.fill_sigma_m[i] = u;
            added += 1;
        }
    }
    Ok(added)
}

/// Count the compared cells (finite Δ and class) that rest on interpolation.
pub fn interpolated_use(pair: &PairGrid, change: &[f32], class: &[f32]) -> InterpolatedUse {
    let flag = |v: &[bool], i: usize| v.get(i).copied().unwrap_or(false);
    let mut u = InterpolatedUse::default();
    for (i, d) in change.iter().enumerate() {
        if !(d.is_finite() && class.get(i).is_some_and(|c| c.is_finite())) {
            continue;
        }
        let (f, t) = (
            flag(&pair.from.interpolated, i),
            flag(&pair.to.interpolated, i),
        );
        u.cells += u64::from(f || t);
        u.from_cells += u64::from(f);
        u.to_cells += u64::from(t);
    }
    u
}

#[cfg(test)]
#[path = "interpolated_tests.rs"]
mod tests;
