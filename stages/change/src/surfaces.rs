//! One session's grid of one method, read back from the grid stage's GeoTIFFs, and the two
//! sessions of a pair on one lattice.
//!
//! Both grids come from the same `[grid] cell_m` with cell corners on multiples of the cell
//! size in the site CRS, so `from`'s lattice is the common one: the pair grid is `from`'s
//! lattice cropped to the overlap of both extents. `to` is sampled at each cell centre `q`
//! after its rigid shift `t` (north, east, down; `to` + `t` lands on `from`):
//! `elevation_to(q) = e_to(q − t_ne) − t_down`, bilinear between the four surrounding cell
//! centres when all four hold data, else the nearest cell's value; the other bands are taken
//! from the nearest cell. With `[change] use_interpolated` a side's gap-filled cells come in too
//! (crate::interpolated); `to`'s sample is interpolated when any cell it draws on is.

use seachange_core::grid::GridSpec;
use seachange_grid::read_geotiff_first;
use std::path::Path;

/// The bands of one cell set, south row first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cells {
    /// Elevation (positive up), m.
    pub elevation_m: Vec<f32>,
    /// Standard deviation of the soundings, m.
    pub std_m: Vec<f32>,
    /// Soundings per cell.
    pub count: Vec<f32>,
    /// Self-consistency (Roman & Singh), m; NaN where one submap covers the cell.
    pub consistency_m: Vec<f32>,
    /// The elevation is gap-filled (`surface_<m>.tif`, `use_interpolated`); empty = none.
    pub interpolated: Vec<bool>,
    /// 1-σ of a gap-filled cell's elevation (band 2 of the surface), m; NaN elsewhere; empty
    /// = none.
    pub fill_sigma_m: Vec<f32>,
}

/// One session's grid of one method.
#[derive(Debug, Clone)]
pub struct SessionGrid {
    /// Geometry (projected CRS; `north0_m`/`east0_m` = south-west corner).
    pub spec: GridSpec,
    /// The bands.
    pub cells: Cells,
    /// The CRS as WKT.
    pub crs_wkt: String,
}

impl SessionGrid {
    /// A frame carrying this grid's CRS, for writing rasters on its lattice.
    pub fn frame(&self, crs: &str) -> seachange_grid::ProjectedFrame {
        seachange_grid::ProjectedFrame::from_affine(
            crs,
            &self.crs_wkt,
            [0.0, 0.0, 1.0, 0.0, 1.0, 0.0],
        )
    }
}

/// Read `bathymetry_<method>.tif` and `consistency_<method>.tif` from a grid artifact folder,
/// and with `interpolated` the gap-filled cells of `surface_<method>.tif`.
pub fn read_session_grid(
    dir: &Path,
    method: &str,
    interpolated: bool,
) -> Result<SessionGrid, String> {
    let mut g = read_observed(dir, method)?;
    if interpolated {
        crate::interpolated::add_surface(&mut g, dir, method)?;
    }
    Ok(g)
}

fn read_observed(dir: &Path, method: &str) -> Result<SessionGrid, String> {
    // Elevation, std and count: the uncertainty band (the fourth) is not used here.
    let path = dir.join(seachange_core::layout::products::bathymetry_tif(method));
    let bathy = read_geotiff_first(&path, 3).map_err(|e| e.to_string())?;
    if bathy.bands.len() < 3 {
        return Err(format!(
            "bathymetry_{method}.tif has {} bands, expected elevation, std, count, uncertainty",
            bathy.bands.len()
        ));
    }
    let cons_path = dir.join(format!("consistency_{method}.tif"));
    let consistency_m = match read_geotiff_first(&cons_path, 1) {
        Ok(c) if c.spec == bathy.spec && !c.bands.is_empty() => c.bands.into_iter().next(),
        _ => None,
    }
    .unwrap_or_else(|| vec![f32::NAN; bathy.spec.len()]);
    let mut bands = bathy.bands.into_iter();
    let mut next = || bands.next().unwrap_or_default();
    let (elevation_m, std_m, count) = (next(), next(), next());
    Ok(SessionGrid {
        spec: bathy.spec,
        cells: Cells {
            elevation_m,
            std_m,
            count,
            consistency_m,
            ..Cells::default()
        },
        crs_wkt: bathy.crs_wkt,
    })
}

/// The two sessions on one lattice.
#[derive(Debug, Clone)]
pub struct PairGrid {
    /// Common geometry (a crop of `from`'s lattice).
    pub spec: GridSpec,
    /// `from`'s cells.
    pub from: Cells,
    /// `to`'s cells after its shift.
    pub to: Cells,
}

fn crop<T: Copy>(src: &[T], spec: &GridSpec, r0: usize, c0: usize, out: &GridSpec) -> Vec<T> {
    if src.is_empty() {
        return Vec::new();
    }
    let mut v = Vec::with_capacity(out.len());
    for r in 0..out.rows {
        let start = (r0 + r) * spec.cols + c0;
        v.extend_from_slice(&src[start..start + out.cols]);
    }
    v
}

/// Smallest bilinear weight that counts a cell as drawn on.
const MIN_WEIGHT: f32 = 1e-3;

/// The cells a sample drew on.
#[derive(Debug, Clone, Copy)]
enum Used {
    /// Outside the grid.
    None,
    /// The nearest cell.
    One(usize),
    /// The four neighbours of a bilinear sample and their weights.
    Four([usize; 4], [f32; 4]),
}

impl Used {
    /// The cells that carry weight in the sample (more than [`MIN_WEIGHT`]: a cell centre
    /// sampled at a neighbour's rounding error does not draw on that neighbour).
    fn cells(&self) -> Vec<usize> {
        match self {
            Used::None => Vec::new(),
            Used::One(k) => vec![*k],
            Used::Four(k, w) => (0..4)
                .filter(|&j| w[j] > MIN_WEIGHT)
                .map(|j| k[j])
                .collect(),
        }
    }
}

/// Value of `z` at fractional (row, col) of cell centres: bilinear when the four neighbours
/// hold data, else the nearest cell (NaN outside); and the cells it drew on.
fn sample(z: &[f32], spec: &GridSpec, fr: f64, fc: f64) -> (f32, Used) {
    let (rows, cols) = (spec.rows as f64, spec.cols as f64);
    let nearest = || {
        let (r, c) = (fr.round(), fc.round());
        if r >= 0.0 && c >= 0.0 && r < rows && c < cols {
            let k = r as usize * spec.cols + c as usize;
            (z[k], Used::One(k))
        } else {
            (f32::NAN, Used::None)
        }
    };
    let (r0, c0) = (fr.floor(), fc.floor());
    if r0 < 0.0 || c0 < 0.0 || r0 + 1.0 >= rows || c0 + 1.0 >= cols {
        return nearest();
    }
    let (r, c) = (r0 as usize, c0 as usize);
    let k = r * spec.cols + c;
    let ks = [k, k + 1, k + spec.cols, k + spec.cols + 1];
    let q = ks.map(|k| z[k]);
    if q.iter().any(|v| !v.is_finite()) {
        return nearest();
    }
    let (a, b) = ((fr - r0) as f32, (fc - c0) as f32);
    let v = (1.0 - a) * ((1.0 - b) * q[0] + b * q[1]) + a * ((1.0 - b) * q[2] + b * q[3]);
    let w = [(1.0 - a) * (1.0 - b), (1.0 - a) * b, a * (1.0 - b), a * b];
    (v, Used::Four(ks, w))
}

/// Whether a sample drew on a gap-filled cell, and the largest fill σ of those it drew on.
fn filled_of(t: &Cells, used: Used) -> (bool, f32) {
    let mut out = (false, f32::NAN);
    for k in used.cells() {
        if t.interpolated.get(k).copied().unwrap_or(false) {
            let s = t.fill_sigma_m.get(k).copied().unwrap_or(f32::NAN);
            out = (true, if out.1.is_nan() { s } else { out.1.max(s) });
        }
    }
    out
}

/// `from` and `to` on `from`'s lattice over their overlap, `to` shifted by
/// `shift_ned_m = [north, east, down]`; `None` when they do not overlap or the cell sizes
/// differ.
pub fn pair_grid(from: &SessionGrid, to: &SessionGrid, shift_ned_m: [f64; 3]) -> Option<PairGrid> {
    let (fs, ts) = (from.spec, to.spec);
    if (fs.cell_m - ts.cell_m).abs() > 1e-9 * fs.cell_m {
        return None;
    }
    let h = fs.cell_m;
    let n_lo = fs.north0_m.max(ts.north0_m + shift_ned_m[0]);
    let e_lo = fs.east0_m.max(ts.east0_m + shift_ned_m[1]);
    let n_hi =
        (fs.north0_m + fs.rows as f64 * h).min(ts.north0_m + ts.rows as f64 * h + shift_ned_m[0]);
    let e_hi =
        (fs.east0_m + fs.cols as f64 * h).min(ts.east0_m + ts.cols as f64 * h + shift_ned_m[1]);
    if n_hi <= n_lo || e_hi <= e_lo {
        return None;
    }
    let r0 = ((n_lo - fs.north0_m) / h).floor().max(0.0) as usize;
    let c0 = ((e_lo - fs.east0_m) / h).floor().max(0.0) as usize;
    let r1 = (((n_hi - fs.north0_m) / h).ceil() as usize).min(fs.rows);
    let c1 = (((e_hi - fs.east0_m) / h).ceil() as usize).min(fs.cols);
    if r1 <= r0 || c1 <= c0 {
        return None;
    }
    let spec = GridSpec {
        north0_m: fs.north0_m + r0 as f64 * h,
        east0_m: fs.east0_m + c0 as f64 * h,
        cell_m: h,
        rows: r1 - r0,
        cols: c1 - c0,
    };
    let f = &from.cells;
    let from_cells = Cells {
        elevation_m: crop(&f.elevation_m, &fs, r0, c0, &spec),
        std_m: crop(&f.std_m, &fs, r0, c0, &spec),
        count: crop(&f.count, &fs, r0, c0, &spec),
        consistency_m: crop(&f.consistency_m, &fs, r0, c0, &spec),
        interpolated: crop(&f.interpolated, &fs, r0, c0, &spec),
        fill_sigma_m: crop(&f.fill_sigma_m, &fs, r0, c0, &spec),
    };
    Some(PairGrid {
        spec,
        from: from_cells,
        to: shifted_to(to, &spec, shift_ned_m),
    })
}

/// `to`'s cells sampled at the centres of `spec` after the shift.
fn shifted_to(to: &SessionGrid, spec: &GridSpec, shift_ned_m: [f64; 3]) -> Cells {
    let (ts, h) = (to.spec, spec.cell_m);
    let t = &to.cells;
    let any_fill = !t.interpolated.is_empty();
    let mut to_cells = Cells {
        elevation_m: Vec::with_capacity(spec.len()),
        std_m: Vec::with_capacity(spec.len()),
        count: Vec::with_capacity(spec.len()),
        consistency_m: Vec::with_capacity(spec.len()),
        ..Cells::default()
    };
    for r in 0..spec.rows {
        for c in 0..spec.cols {
            let (n, e) = spec.center(r, c);
            let fr = (n - shift_ned_m[0] - ts.north0_m) / h - 0.5;
            let fc = (e - shift_ned_m[1] - ts.east0_m) / h - 0.5;
            let (z, used) = sample(&t.elevation_m, &ts, fr, fc);
            to_cells.elevation_m.push(z - shift_ned_m[2] as f32);
            let (nr, nc) = (fr.round(), fc.round());
            let k = (nr >= 0.0 && nc >= 0.0 && (nr as usize) < ts.rows && (nc as usize) < ts.cols)
                .then(|| nr as usize * ts.cols + nc as usize);
            let at = |v: &[f32]| k.and_then(|k| v.get(k).copied()).unwrap_or(f32::NAN);
            to_cells.std_m.push(at(&t.std_m));
            to_cells.count.push(at(&t.count));
            to_cells.consistency_m.push(at(&t.consistency_m));
            if any_fill {
                let (filled, sigma) = filled_of(t, used);
                to_cells.interpolated.push(filled);
                to_cells.fill_sigma_m.push(sigma);
            }
        }
    }
    to_cells
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(north0: f64, east0: f64, rows: usize, cols: usize) -> SessionGrid {
        let spec = GridSpec {
            north0_m: north0,
            east0_m: east0,
            cell_m: 0.1,
            rows,
            cols,
        };
        let mut z = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                let (n, e) = spec.center(r, c);
                z.push((0.2 * n + 0.1 * e) as f32);
            }
        }
        let n = z.len();
        SessionGrid {
            spec,
            cells: Cells {
                elevation_m: z,
                std_m: vec![0.01; n],
                count: vec![5.0; n],
                consistency_m: vec![f32::NAN; n],
                ..Cells::default()
            },
            crs_wkt: String::new(),
        }
    }

    #[test]
    fn overlap_crop_and_shifted_plane_sampling() {
        let a = plane(0.0, 0.0, 50, 40);
        let b = plane(2.0, 1.0, 50, 40);
        let p = pair_grid(&a, &b, [0.0; 3]).unwrap();
        assert_eq!((p.spec.rows, p.spec.cols), (30, 30));
        assert!((p.spec.north0_m - 2.0).abs() < 1e-9 && (p.spec.east0_m - 1.0).abs() < 1e-9);
        // Same plane: zero difference everywhere.
        for (x, y) in p.from.elevation_m.iter().zip(&p.to.elevation_m) {
            assert!((x - y).abs() < 1e-5);
        }
        // Shift by (0.25, -0.15, 0.3): to(q) = plane(q - t) - t_down.
        let t = [0.25, -0.15, 0.3];
        let p = pair_grid(&a, &b, t).unwrap();
        let mut checked = 0;
        for r in 1..p.spec.rows - 1 {
            for c in 1..p.spec.cols - 1 {
                let (n, e) = p.spec.center(r, c);
                let want = 0.2 * (n - t[0]) + 0.1 * (e - t[1]) - t[2];
                let got = p.to.elevation_m[r * p.spec.cols + c];
                if got.is_finite() {
                    assert!((got as f64 - want).abs() < 1e-4, "{got} {want}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 500);
        assert!(pair_grid(&a, &plane(100.0, 0.0, 5, 5), [0.0; 3]).is_none());
    }
}
