//! Gap-filled continuous surfaces: natural-neighbour interpolation of small gaps between
//! observed cells, with an uncertainty that grows with the distance to data, calibrated by
//! leave-out cross-validation on the grid itself.
//!
//! ## Which cells are filled
//! An empty cell is *fillable* when, along at least one of the four lattice axes (rows,
//! columns, the two diagonals), the nearest observed cells on both sides bound a run of empty
//! cells no wider than `max_gap_m`: with a, b ≥ 1 the steps to the first observed cell on
//! either side and s the step length (h, or h·√2 on a diagonal), `(a + b − 1)·s ≤ max_gap_m`.
//! Beyond a swath edge there is data on one side only, and a shadow or hole wider than
//! `max_gap_m` in every direction has no bracketing pair, so both stay empty.
//!
//! ## Interpolation
//! Sibson natural-neighbour interpolation (`spade`) over the centres of the observed cells,
//! triangulated per tile of [`TILE`] × [`TILE`] cells with a halo of `2·g + 2` cells (g the
//! widest fillable run in cells) around it, only for tiles holding a cell to fill and only with
//! the observed cells within `2·g + 2` cells of one. Nodes are offset by < [`JITTER_CELLS`]
//! (a hash of the cell index) so that the lattice's cocircular quadruples do not send every
//! in-circle test down the exact-arithmetic path; a cell on a straight data edge that falls
//! just outside the offset hull is interpolated linearly between its bracketing pair. With wᵢ
//! the natural-neighbour weights of the observed cells i (elevation zᵢ, 1-σ uᵢ):
//!
//! ```text
//! z_fill = Σ wᵢ zᵢ
//! σ_fill² = Σ wᵢ uᵢ² + (k · d)²
//! ```
//!
//! d is the distance from the cell centre to the nearest observed cell centre (always one of
//! the natural neighbours) and k a roughness rate (m of uncertainty per m of distance).
//! Natural-neighbour coordinates reproduce linear functions exactly, so a plane is filled
//! exactly.
//!
//! ## Calibration of k (leave-out cross-validation)
//! Tiles holding observed cells are visited in a seeded (ChaCha8) random order; in each, every
//! observed cell is hidden with probability [`CV_HIDE_FRACTION`] until `cv_cells` are hidden.
//! The hidden cells that are fillable on the grid without them are interpolated from the rest
//! with the same rule; e = z_interp − z_obs has variance Σwᵢuᵢ² + u_obs² + (k·d)² under the
//! model. The samples alternate between a *fit* half and a *test* half: k is the smallest rate
//! for which 95 % of the fit half satisfy |e| ≤ 1.96·σ (each sample needs
//! kᵢ = √max(0, (e/1.96)² − Σwᵢuᵢ² − u_obs²)/d; k is their 95 % order statistic), and the
//! coverage reported is the fraction of the *test* half within 1.96·σ at that k.
//!
//! Everything runs in a fixed order (tiles in parallel, results collected in tile order), so
//! the output is identical for any thread count.

use crate::GridError;
use rayon::prelude::*;
use seachange_core::grid::GridSpec;
use seachange_core::memory::{MemoryBudget, array_bytes};
use seachange_core::summed_area::SummedArea;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

pub use crate::fill_calibration::{CvSample, calibrate, cross_validation_samples};

/// Tile side of the triangulation, cells.
pub const TILE: usize = 128;

/// Fraction of a chosen tile's observed cells hidden for cross-validation.
pub const CV_HIDE_FRACTION: f64 = 0.05;

/// Two-sided 95 % normal quantile.
pub(crate) const Z95: f64 = 1.96;

/// Parameters of the gap filling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FillParams {
    /// Widest run of empty cells filled, m (0 disables filling).
    pub max_gap_m: f64,
    /// Observed cells hidden for the cross-validation of the roughness rate.
    pub cv_cells: usize,
    /// Seed of the cross-validation draw.
    pub seed: u64,
}

/// The fitted uncertainty model of the filled cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Roughness rate k, m of 1-σ per m of distance to the nearest observed cell.
    pub roughness_rate_m_per_m: f64,
    /// Cross-validation samples used to fit k.
    pub fit_cells: usize,
    /// Cross-validation samples used to test it.
    pub test_cells: usize,
    /// Fraction of the test samples with |error| ≤ 1.96·σ (NaN without test samples).
    pub coverage: f64,
    /// RMS of the cross-validation errors, m (NaN without samples).
    pub rms_error_m: f64,
}

/// A continuous surface: observed cells plus filled gaps.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// Geometry (as the bathymetry grid).
    pub spec: GridSpec,
    /// Elevation, m (positive up); NaN where neither observed nor filled.
    pub elevation_m: Vec<f32>,
    /// 1-σ uncertainty, m; NaN where empty.
    pub uncertainty_m: Vec<f32>,
    /// True where the cell was filled by interpolation.
    pub interpolated: Vec<bool>,
    /// Cells with an observed elevation.
    pub observed_cells: usize,
    /// Cells filled.
    pub filled_cells: usize,
    /// Empty cells that passed the gap rule (filled ones plus any the triangulation missed).
    pub fillable_cells: usize,
    /// The uncertainty model.
    pub calibration: Calibration,
}

impl Surface {
    /// Band 3 of `surface_<method>.tif`: 0 observed, 1 filled, NaN empty.
    pub fn interpolated_band(&self) -> Vec<f32> {
        self.elevation_m
            .iter()
            .zip(&self.interpolated)
            .map(|(z, &i)| {
                if !z.is_finite() {
                    f32::NAN
                } else if i {
                    1.0
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// A natural-neighbour estimate at one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Σ wᵢ zᵢ, m.
    pub elevation_m: f64,
    /// Σ wᵢ uᵢ², m².
    pub variance_nn_m2: f64,
    /// Distance to the nearest observed cell centre, m.
    pub nearest_m: f64,
}

/// Widest fillable run of empty cells along an axis, in cells.
pub(crate) fn max_run_cells(max_gap_m: f64, cell_m: f64) -> usize {
    if !(max_gap_m > 0.0 && cell_m > 0.0) {
        return 0;
    }
    (max_gap_m / cell_m + 1e-9).floor().min(1e6) as usize
}

/// Whether empty cell (r, c) lies in a gap no wider than `max_gap_m` along some axis of
/// `mask` (true = data).
pub fn fillable(spec: &GridSpec, mask: &[bool], r: usize, c: usize, max_gap_m: f64) -> bool {
    bracket(spec, mask, r, c, max_gap_m).is_some()
}

/// The first axis (row, column, diagonals, in that order) along which observed cells bracket
/// (r, c) with a run no wider than `max_gap_m`: the two cells and their distances, m.
fn bracket(
    spec: &GridSpec,
    mask: &[bool],
    r: usize,
    c: usize,
    max_gap_m: f64,
) -> Option<[(usize, f64); 2]> {
    let g = max_run_cells(max_gap_m, spec.cell_m);
    if g == 0 {
        return None;
    }
    let (rows, cols) = (spec.rows as isize, spec.cols as isize);
    let has = |rr: isize, cc: isize| {
        rr >= 0 && cc >= 0 && rr < rows && cc < cols && mask[rr as usize * spec.cols + cc as usize]
    };
    let (r, c) = (r as isize, c as isize);
    for (dr, dc, step) in [
        (0isize, 1isize, 1.0f64),
        (1, 0, 1.0),
        (1, 1, std::f64::consts::SQRT_2),
        (1, -1, std::f64::consts::SQRT_2),
    ] {
        let step_m = step * spec.cell_m;
        let first =
            |sign: isize| (1..=g as isize + 1).find(|&k| has(r + sign * k * dr, c + sign * k * dc));
        let Some(a) = first(1) else { continue };
        let Some(b) = first(-1) else { continue };
        if (a + b - 1) as f64 * step_m <= max_gap_m + 1e-9 * spec.cell_m {
            let cell = |k: isize| ((r + k * dr) * cols + c + k * dc) as usize;
            return Some([(cell(a), a as f64 * step_m), (cell(-b), b as f64 * step_m)]);
        }
    }
    None
}

#[derive(Debug, Clone, Copy)]
struct Node {
    pos: Point2<f64>,
    z: f64,
    var: f64,
}

impl HasPosition for Node {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// A fixed sub-micrometre offset of cell `i`'s node, in cells (|offset| < [`JITTER_CELLS`]).
///
/// Cell centres on a square lattice are cocircular four at a time: every in-circle test of the
/// triangulation is then exactly degenerate and takes the slow exact-arithmetic path. A tiny
/// offset, a hash of the cell index (so the same for every run and tile), breaks the ties (25 %
/// faster on a speckled grid); it moves a node by < 5 µm at 5 cm cells, so a plane is
/// reproduced to slope × 5 µm.
fn jitter(i: usize) -> (f64, f64) {
    let mut h = (i as u64).wrapping_add(0x9e37_79b9_7f4a_7c15);
    h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^= h >> 31;
    let unit = |bits: u64| (bits as f64 / (1u64 << 32) as f64) * 2.0 - 1.0;
    (
        unit(h & 0xffff_ffff) * JITTER_CELLS,
        unit(h >> 32) * JITTER_CELLS,
    )
}

/// Largest node offset, cells.
pub const JITTER_CELLS: f64 = 1e-4;

/// Natural-neighbour estimates at `targets` (cell indices, any order) from the cells where
/// `mask` is true (elevation `elev`, 1-σ `sigma`). `None` where the cell is outside the
/// triangulated data of its tile (and not bracketed along an axis within `max_gap_m`). Data
/// within 2·g + 2 cells of each tile (g the widest fillable run, cells) are included.
pub fn interpolate_cells(
    spec: &GridSpec,
    elev: &[f32],
    sigma: &[f32],
    mask: &[bool],
    targets: &[usize],
    max_gap_m: f64,
) -> Result<Vec<Option<Estimate>>, GridError> {
    let halo = halo_cells(max_gap_m, spec.cell_m);
    let n = spec.len();
    if elev.len() != n || sigma.len() != n || mask.len() != n {
        return Err(GridError::Input(format!(
            "gap fill: bands of {} / {} / {} values for a grid of {n} cells",
            elev.len(),
            sigma.len(),
            mask.len()
        )));
    }
    if spec.cols == 0 {
        return Ok(vec![None; targets.len()]);
    }
    let tcols = spec.cols.div_ceil(TILE);
    // Targets grouped by tile, in a fixed order (tile, then cell index).
    let mut order: Vec<(usize, usize, usize)> = targets
        .iter()
        .enumerate()
        .filter(|&(_, &cell)| cell < n)
        .map(|(k, &cell)| {
            let (r, c) = (cell / spec.cols, cell % spec.cols);
            ((r / TILE) * tcols + c / TILE, cell, k)
        })
        .collect();
    order.sort_unstable();
    let mut groups: Vec<&[(usize, usize, usize)]> = Vec::new();
    let mut start = 0;
    for i in 1..=order.len() {
        if i == order.len() || order[i].0 != order[start].0 {
            if i > start {
                groups.push(&order[start..i]);
            }
            start = i;
        }
    }
    let per_tile: Vec<Vec<(usize, Option<Estimate>)>> = groups
        .par_iter()
        .map(|group| estimate_tile(spec, elev, sigma, mask, group, halo, tcols, max_gap_m))
        .collect::<Result<_, _>>()?;
    let mut out = vec![None; targets.len()];
    for (k, e) in per_tile.into_iter().flatten() {
        if let Some(slot) = out.get_mut(k) {
            *slot = e;
        }
    }
    Ok(out)
}

/// The window of a tile with its halo: rows `r0..r1`, columns `c0..c1`.
#[derive(Debug, Clone, Copy)]
struct Window {
    r0: usize,
    c0: usize,
    r1: usize,
    c1: usize,
}

impl Window {
    fn of_tile(spec: &GridSpec, tile: usize, tcols: usize, halo: usize) -> Window {
        let (tr, tc) = (tile / tcols, tile % tcols);
        Window {
            r0: (tr * TILE).saturating_sub(halo),
            c0: (tc * TILE).saturating_sub(halo),
            r1: ((tr + 1) * TILE + halo).min(spec.rows),
            c1: ((tc + 1) * TILE + halo).min(spec.cols),
        }
    }

    /// Local coordinates in cells from the window's corner (cell centres at +0.5).
    fn local(&self, r: usize, c: usize) -> Point2<f64> {
        Point2::new((c - self.c0) as f64 + 0.5, (r - self.r0) as f64 + 0.5)
    }
}

/// Observed cells of the window within `halo` cells (box) of a target, as triangulation
/// nodes: only data that can be a natural neighbour of a cell to fill is triangulated.
fn nodes_near_targets(
    spec: &GridSpec,
    elev: &[f32],
    sigma: &[f32],
    mask: &[bool],
    group: &[(usize, usize, usize)],
    w: Window,
    halo: usize,
) -> Vec<Node> {
    let (wr, wc) = (w.r1 - w.r0, w.c1 - w.c0);
    let mut targets = vec![0.0f64; wr * wc];
    for &(_, cell, _) in group {
        let (r, c) = (cell / spec.cols, cell % spec.cols);
        if (w.r0..w.r1).contains(&r) && (w.c0..w.c1).contains(&c) {
            targets[(r - w.r0) * wc + (c - w.c0)] += 1.0;
        }
    }
    let near = SummedArea::new(wr, wc, |i| targets[i]);
    let targets_within = |r: usize, c: usize| {
        let (ra, rb) = (r.saturating_sub(halo), (r + halo + 1).min(wr));
        let (ca, cb) = (c.saturating_sub(halo), (c + halo + 1).min(wc));
        near.sum(ra, ca, rb, cb) > 0.0
    };
    let mut nodes = Vec::new();
    for r in w.r0..w.r1 {
        for c in w.c0..w.c1 {
            let i = r * spec.cols + c;
            let z = f64::from(elev[i]);
            if !mask[i] || !z.is_finite() || !targets_within(r - w.r0, c - w.c0) {
                continue;
            }
            let s = f64::from(sigma[i]);
            let var = if s.is_finite() { s * s } else { 0.0 };
            let (jx, jy) = jitter(i);
            let p = w.local(r, c);
            nodes.push(Node {
                pos: Point2::new(p.x + jx, p.y + jy),
                z,
                var,
            });
        }
    }
    nodes
}

/// Natural-neighbour estimates of the cells of one tile (`group`: tile, cell, output index).
#[allow(clippy::too_many_arguments)]
fn estimate_tile(
    spec: &GridSpec,
    elev: &[f32],
    sigma: &[f32],
    mask: &[bool],
    group: &[(usize, usize, usize)],
    halo: usize,
    tcols: usize,
    max_gap_m: f64,
) -> Result<Vec<(usize, Option<Estimate>)>, GridError> {
    let Some(&(tile, _, _)) = group.first() else {
        return Ok(Vec::new());
    };
    let w = Window::of_tile(spec, tile, tcols, halo);
    let nodes = nodes_near_targets(spec, elev, sigma, mask, group, w, halo);
    if nodes.len() < 3 {
        return Ok(group.iter().map(|&(_, _, k)| (k, None)).collect());
    }
    let tri = DelaunayTriangulation::<Node>::bulk_load(nodes)
        .map_err(|e| GridError::Input(format!("gap fill: triangulation failed: {e:?}")))?;
    let nn = tri.natural_neighbor();
    let mut weights = Vec::new();
    let mut out = Vec::with_capacity(group.len());
    for &(_, cell, k) in group {
        let (r, c) = (cell / spec.cols, cell % spec.cols);
        let q = w.local(r, c);
        nn.get_weights(q, &mut weights);
        // Empty outside the hull; two weights on a hull edge (linear along it). A cell on a
        // straight data edge of the lattice can fall just outside the jittered hull: there the
        // natural-neighbour limit, linear interpolation between the bracketing pair, is used.
        if weights.is_empty() {
            out.push((k, edge_estimate(spec, elev, sigma, mask, r, c, max_gap_m)));
            continue;
        }
        let (mut z, mut var, mut d2) = (0.0, 0.0, f64::INFINITY);
        for &(h, wt) in &weights {
            let v = tri.vertex(h);
            let node = v.data();
            z += wt * node.z;
            var += wt * node.var;
            let (dx, dy) = (node.pos.x - q.x, node.pos.y - q.y);
            d2 = d2.min(dx * dx + dy * dy);
        }
        out.push((
            k,
            Some(Estimate {
                elevation_m: z,
                variance_nn_m2: var.max(0.0),
                nearest_m: d2.sqrt() * spec.cell_m,
            }),
        ));
    }
    Ok(out)
}

/// Linear interpolation between the cells bracketing (r, c) (weights inverse to distance).
fn edge_estimate(
    spec: &GridSpec,
    elev: &[f32],
    sigma: &[f32],
    mask: &[bool],
    r: usize,
    c: usize,
    max_gap_m: f64,
) -> Option<Estimate> {
    let [(i, da), (j, db)] = bracket(spec, mask, r, c, max_gap_m)?;
    let (wa, wb) = (db / (da + db), da / (da + db));
    let var = |k: usize| {
        let u = f64::from(sigma[k]);
        if u.is_finite() { u * u } else { 0.0 }
    };
    Some(Estimate {
        elevation_m: wa * f64::from(elev[i]) + wb * f64::from(elev[j]),
        variance_nn_m2: wa * var(i) + wb * var(j),
        nearest_m: da.min(db),
    })
}

/// Halo of data cells triangulated around each tile, cells.
fn halo_cells(max_gap_m: f64, cell_m: f64) -> usize {
    2 * max_run_cells(max_gap_m, cell_m) + 2
}

/// The empty cells of `mask` that pass the gap rule, in index order.
pub fn fillable_cells(spec: &GridSpec, mask: &[bool], max_gap_m: f64) -> Vec<usize> {
    if max_run_cells(max_gap_m, spec.cell_m) == 0 || spec.cols == 0 {
        return Vec::new();
    }
    (0..spec.rows)
        .into_par_iter()
        .flat_map_iter(|r| {
            (0..spec.cols).filter_map(move |c| {
                let i = r * spec.cols + c;
                (!mask[i] && fillable(spec, mask, r, c, max_gap_m)).then_some(i)
            })
        })
        .collect()
}

/// Build the continuous surface of a grid: observed cells (finite `elevation_m`) as they are,
/// fillable gaps interpolated with the calibrated uncertainty.
pub fn fill_surface(
    spec: &GridSpec,
    elevation_m: &[f32],
    uncertainty_m: &[f32],
    p: &FillParams,
) -> Result<Surface, GridError> {
    let n = spec.len();
    if elevation_m.len() != n || uncertainty_m.len() != n {
        return Err(GridError::Input(format!(
            "gap fill: {} elevations and {} uncertainties for a grid of {n} cells",
            elevation_m.len(),
            uncertainty_m.len()
        )));
    }
    if !(p.max_gap_m >= 0.0 && p.max_gap_m.is_finite()) {
        return Err(GridError::Input(format!(
            "gap fill: max_gap_m = {}: must be a finite number ≥ 0",
            p.max_gap_m
        )));
    }
    // Surface bands (2 × f32 + 1 byte) and two masks.
    MemoryBudget::from_env()?.check(
        &format!("surface: {} × {} cells × 3 bands", spec.rows, spec.cols),
        array_bytes(n as f64, 11),
        "use a larger [grid] cell_m",
    )?;
    let mask: Vec<bool> = elevation_m.iter().map(|z| z.is_finite()).collect();
    let observed_cells = mask.iter().filter(|&&m| m).count();
    let samples = cross_validation_samples(spec, elevation_m, uncertainty_m, &mask, p)?;
    let calibration = calibrate(&samples);
    let k = calibration.roughness_rate_m_per_m;
    let targets = fillable_cells(spec, &mask, p.max_gap_m);
    let est = interpolate_cells(
        spec,
        elevation_m,
        uncertainty_m,
        &mask,
        &targets,
        p.max_gap_m,
    )?;
    let mut elevation = elevation_m.to_vec();
    let mut uncertainty: Vec<f32> = uncertainty_m
        .iter()
        .zip(&mask)
        .map(|(&u, &m)| if m { u } else { f32::NAN })
        .collect();
    let mut interpolated = vec![false; n];
    let mut filled_cells = 0;
    for (&i, e) in targets.iter().zip(&est) {
        let Some(e) = e else { continue };
        if !e.elevation_m.is_finite() {
            continue;
        }
        elevation[i] = e.elevation_m as f32;
        uncertainty[i] = (e.variance_nn_m2 + (k * e.nearest_m).powi(2)).sqrt() as f32;
        interpolated[i] = true;
        filled_cells += 1;
    }
    Ok(Surface {
        spec: *spec,
        elevation_m: elevation,
        uncertainty_m: uncertainty,
        interpolated,
        observed_cells,
        filled_cells,
        fillable_cells: targets.len(),
        calibration,
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const H: f64 = 0.05;

    fn params(max_gap_m: f64) -> FillParams {
        FillParams {
            max_gap_m,
            cv_cells: 4000,
            seed: 1,
        }
    }

    fn plane(rows: usize, cols: usize) -> (GridSpec, Vec<f32>) {
        let spec = GridSpec::at_origin(rows, cols, H);
        let z = (0..rows * cols)
            .map(|i| {
                let (r, c) = ((i / cols) as f32, (i % cols) as f32);
                -20.0 + 0.013 * r - 0.007 * c
            })
            .collect();
        (spec, z)
    }

    fn plane_at(spec: &GridSpec, i: usize) -> f32 {
        let (r, c) = ((i / spec.cols) as f32, (i % spec.cols) as f32);
        -20.0 + 0.013 * r - 0.007 * c
    }

    #[test]
    fn plane_is_reproduced_in_filled_rows() {
        let (spec, mut z) = plane(80, 90);
        // Every second and third row of three empty (a 2-row gap = 0.1 m ≤ 0.15 m).
        for i in 0..z.len() {
            if (i / spec.cols) % 3 != 0 {
                z[i] = f32::NAN;
            }
        }
        let u = vec![0.01f32; z.len()];
        let s = fill_surface(&spec, &z, &u, &params(0.15)).unwrap();
        let mut filled = 0;
        for i in 0..z.len() {
            let r = i / spec.cols;
            if z[i].is_finite() {
                assert_eq!(s.elevation_m[i], z[i]);
                assert!(!s.interpolated[i]);
                continue;
            }
            if r < 78 {
                // Interior rows between observed rows are all filled, exactly on the plane.
                assert!(s.interpolated[i], "cell {i} (row {r}) not filled");
                assert!((s.elevation_m[i] - plane_at(&spec, i)).abs() < 2e-5);
                // The plane is interpolated without error, so k = 0 and σ = √Σwu² = 0.01.
                assert!(
                    (s.uncertainty_m[i] - 0.01).abs() < 1e-6,
                    "{}",
                    s.uncertainty_m[i]
                );
                filled += 1;
            } else {
                // Rows 79, 80 lie beyond the last observed row: nothing on the far side.
                assert!(!s.interpolated[i] && s.elevation_m[i].is_nan());
            }
        }
        assert_eq!(filled, s.filled_cells);
        assert_eq!(s.calibration.roughness_rate_m_per_m, 0.0);
        assert!(s.calibration.test_cells > 40, "{:?}", s.calibration);
        assert_eq!(s.calibration.coverage, 1.0);
        let band = s.interpolated_band();
        assert!(band.iter().all(|b| b.is_nan() || *b == 0.0 || *b == 1.0));
        assert_eq!(band.iter().filter(|&&b| b == 1.0).count(), filled);
    }

    #[test]
    fn gap_wider_than_max_gap_stays_empty_narrower_is_filled() {
        let (spec, mut z) = plane(60, 60);
        // A 5 × 5 hole (0.25 m) and a 3 × 3 hole (0.15 m).
        for r in 10..15 {
            for c in 10..15 {
                z[r * 60 + c] = f32::NAN;
            }
        }
        for r in 40..43 {
            for c in 40..43 {
                z[r * 60 + c] = f32::NAN;
            }
        }
        let u = vec![0.01f32; z.len()];
        let s = fill_surface(&spec, &z, &u, &params(0.15)).unwrap();
        // Only the hole's corners are in small (diagonal) gaps: a cell (i, j) of the hole
        // (0..5 each) is bracketed along a diagonal by a run of at most two cells (0.14 m)
        // exactly when it is within one step of a corner's diagonal, i + j ≤ 1 and the like.
        let mut hole_filled = 0;
        for r in 10..15 {
            for c in 10..15 {
                let (i, j) = (r - 10, c - 10);
                let near_corner =
                    i + j <= 1 || (4 - i) + j <= 1 || i + (4 - j) <= 1 || 8 - i - j <= 1;
                assert_eq!(s.interpolated[r * 60 + c], near_corner, "({r}, {c})");
                hole_filled += usize::from(near_corner);
            }
        }
        assert_eq!(hole_filled, 12);
        for r in 40..43 {
            for c in 40..43 {
                let i = r * 60 + c;
                assert!(s.interpolated[i], "({r}, {c}) not filled");
                assert!((s.elevation_m[i] - plane_at(&spec, i)).abs() < 2e-5);
            }
        }
        assert_eq!(s.filled_cells, 9 + 12);
        // max_gap_m = 0 disables filling.
        let s0 = fill_surface(&spec, &z, &u, &params(0.0)).unwrap();
        assert_eq!(s0.filled_cells, 0);
        assert_eq!(s0.calibration.test_cells, 0);
        // 0.1 m leaves the 3-wide hole's centre empty.
        let s1 = fill_surface(&spec, &z, &u, &params(0.1)).unwrap();
        assert!(s1.elevation_m[41 * 60 + 41].is_nan());
        assert!(s1.interpolated[40 * 60 + 40]);
    }

    #[test]
    fn swath_edge_is_not_extended() {
        let (spec, mut z) = plane(60, 60);
        // A swath over columns 0..30 with every other row empty (speckle).
        for i in 0..z.len() {
            let (r, c) = (i / 60, i % 60);
            if c >= 30 || r % 2 == 1 {
                z[i] = f32::NAN;
            }
        }
        let u = vec![0.01f32; z.len()];
        let s = fill_surface(&spec, &z, &u, &params(0.15)).unwrap();
        for i in 0..z.len() {
            let (r, c) = (i / 60, i % 60);
            if c >= 30 {
                assert!(
                    s.elevation_m[i].is_nan(),
                    "({r}, {c}) beyond the edge filled"
                );
            } else if r % 2 == 1 && r < 59 {
                assert!(s.interpolated[i], "({r}, {c}) inside the swath not filled");
            }
        }
    }

    #[test]
    fn calibration_recovers_a_known_rate() {
        let k_true = 0.3;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let samples: Vec<CvSample> = (0..40_000)
            .map(|_| {
                let d = H * rng.gen_range(1.0..3.0);
                let sn = 0.004;
                let e = unit.sample(&mut rng) * ((k_true * d).powi(2) + sn * sn).sqrt();
                CvSample {
                    error_m: e,
                    variance_m2: sn * sn,
                    nearest_m: d,
                }
            })
            .collect();
        let c = calibrate(&samples);
        assert!(
            (c.roughness_rate_m_per_m - k_true).abs() < 0.03 * k_true,
            "{c:?}"
        );
        assert!((c.coverage - 0.95).abs() < 0.005, "{c:?}");
        assert_eq!((c.fit_cells, c.test_cells), (20_000, 20_000));
        // Without an excess over the stated variance, k = 0.
        let quiet: Vec<CvSample> = samples
            .iter()
            .map(|s| CvSample {
                variance_m2: 1.0,
                ..*s
            })
            .collect();
        assert_eq!(calibrate(&quiet).roughness_rate_m_per_m, 0.0);
    }

    #[test]
    fn calibrated_surface_covers_rough_terrain() {
        // A rough surface (white noise of 2 cm on a plane) sampled with speckle rows: the CV
        // fit must give ~95 % coverage of the hidden cells.
        let (spec, mut z) = plane(300, 300);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let noise = Normal::new(0.0, 0.02).unwrap();
        for (i, v) in z.iter_mut().enumerate() {
            *v += noise.sample(&mut rng) as f32;
            if (i / spec.cols) % 3 == 1 || rng.gen_bool(0.1) {
                *v = f32::NAN;
            }
        }
        let u = vec![0.005f32; z.len()];
        let s = fill_surface(&spec, &z, &u, &params(0.15)).unwrap();
        let c = s.calibration;
        assert!(c.roughness_rate_m_per_m > 0.1, "{c:?}");
        assert!((c.coverage - 0.95).abs() < 0.02, "{c:?}");
        assert!(
            s.filled_cells as f64 > 0.3 * 300.0 * 300.0,
            "{}",
            s.filled_cells
        );
    }

    #[test]
    fn deterministic_for_any_thread_count() {
        let (spec, mut z) = plane(400, 300);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for v in z.iter_mut() {
            *v += rng.gen_range(-0.01..0.01);
            if rng.gen_bool(0.4) {
                *v = f32::NAN;
            }
        }
        let u = vec![0.01f32; z.len()];
        let a = fill_surface(&spec, &z, &u, &params(0.15)).unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = one
            .install(|| fill_surface(&spec, &z, &u, &params(0.15)))
            .unwrap();
        let bits = |s: &Surface| -> Vec<u32> {
            s.elevation_m
                .iter()
                .chain(&s.uncertainty_m)
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.calibration, b.calibration);
        assert!(a.filled_cells > 10_000);
    }

    #[test]
    fn bad_sizes_are_errors() {
        let spec = GridSpec::at_origin(4, 4, H);
        let e = fill_surface(&spec, &[0.0; 15], &[0.0; 16], &params(0.15)).unwrap_err();
        assert!(e.to_string().contains("15 elevations"), "{e}");
        let e = fill_surface(&spec, &[0.0; 16], &[0.0; 16], &params(f64::NAN)).unwrap_err();
        assert!(e.to_string().contains("max_gap_m"), "{e}");
    }
}
