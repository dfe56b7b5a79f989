//! Per-cell statistics of soundings on a projected grid.
//!
//! See the crate docs for the formulas. One visit per tile of 2¹⁴ consecutive cells:
//!
//! 1. *Bucketing*: in parallel over input chunks, the cell key of every sounding (integer
//!    truncation of `(x − x0)·(1/cell)` after a range check that also rejects NaN) and a stable
//!    bucket sort of the soundings by tile.
//! 2. *Per tile*, in parallel: count, min, max, Σσ² and the sums Σ(z − K), Σ(z − K)² with K the
//!    cell's own running minimum (re-shifted exactly when the minimum drops; see `Cells`), so
//!    the variance does not cancel whatever the absolute depth, accumulated straight into the
//!    tile's slice of the six output arrays while it sits in cache, then finished in place.
//!    *Median* (optional), in the same visit: a counting sort of the tile's depths by cell,
//!    then `select_nth_unstable` per cell.
//!
//! Every sum runs in input order whatever the thread count, so the outputs are bit-identical
//! for any number of threads.

use crate::GridError;
use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use rayon::prelude::*;
use seachange_core::grid::{Grid, GridSpec};
use seachange_core::memory::{MemoryBudget, MemoryError, array_bytes};
use serde::{Deserialize, Serialize};

/// Parameters of the gridding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridParams {
    /// Cell size, m (projected CRS units).
    pub cell_m: f64,
    /// Also compute the per-cell median (a second pass).
    pub median: bool,
    /// Refuse grids with more cells than this (memory guard).
    pub max_cells: usize,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            cell_m: 0.05,
            median: true,
            max_cells: 400_000_000,
        }
    }
}

/// Per-cell statistics. All vectors are row-major with row 0 at the *south* edge (as
/// [`GridSpec`]); `spec.north0_m`/`spec.east0_m` hold the projected northing/easting of the
/// grid's south-west corner. Depths are positive down; empty cells hold NaN (count 0).
#[derive(Debug, Clone, PartialEq)]
pub struct BathyGrid {
    /// Geometry in projected coordinates (northing, easting).
    pub spec: GridSpec,
    /// Soundings per cell.
    pub count: Vec<u32>,
    /// Mean depth, m.
    pub mean_depth_m: Vec<f32>,
    /// Median depth, m (`None` when not computed).
    pub median_depth_m: Option<Vec<f32>>,
    /// Sample standard deviation of the depths (n − 1), m; NaN for fewer than 2 soundings.
    pub std_m: Vec<f32>,
    /// Shallowest depth, m.
    pub min_depth_m: Vec<f32>,
    /// Deepest depth, m.
    pub max_depth_m: Vec<f32>,
    /// 1-σ uncertainty of the cell depth, m: max(√(mean σᵢ²), std).
    pub uncertainty_m: Vec<f32>,
    /// Soundings that fell into the grid.
    pub soundings_used: u64,
}

impl BathyGrid {
    /// Elevation (positive up, = −depth) of each cell: the median when computed, else the mean.
    pub fn elevation_m(&self) -> Vec<f32> {
        self.median_depth_m
            .as_ref()
            .unwrap_or(&self.mean_depth_m)
            .iter()
            .map(|d| -d)
            .collect()
    }

    /// Cells holding at least one sounding.
    pub fn occupied_cells(&self) -> usize {
        self.count.iter().filter(|&&c| c > 0).count()
    }

    /// One statistic as a [`Grid`].
    pub fn to_grid(&self, values: &[f32]) -> Grid<f32> {
        Grid {
            spec: self.spec,
            data: values.to_vec(),
        }
    }
}

/// Maps NED soundings to cells of a projected grid.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Binner {
    a: [f64; 6],
    x0: f64,
    y0: f64,
    inv: f64,
    cols: usize,
    cols_f: f64,
    rows_f: f64,
}

impl Binner {
    pub(crate) fn new(frame: &ProjectedFrame, spec: &GridSpec) -> Self {
        Binner {
            a: frame.affine,
            x0: spec.east0_m,
            y0: spec.north0_m,
            inv: 1.0 / spec.cell_m,
            cols: spec.cols,
            cols_f: spec.cols as f64,
            rows_f: spec.rows as f64,
        }
    }

    /// Fractional row of a sounding (may be out of range or NaN).
    #[inline(always)]
    pub(crate) fn frow(&self, n: f64, e: f64) -> f64 {
        (self.a[3] + self.a[4] * n + self.a[5] * e - self.y0) * self.inv
    }

    /// Fractional column of a sounding.
    #[inline(always)]
    pub(crate) fn fcol(&self, n: f64, e: f64) -> f64 {
        (self.a[0] + self.a[1] * n + self.a[2] * e - self.x0) * self.inv
    }

    /// Row of a sounding if it lies in rows `[r0, r1)`, and its column; `None` otherwise.
    #[inline(always)]
    pub(crate) fn cell_in(&self, n: f64, e: f64, r0: f64, r1: f64) -> Option<(usize, usize)> {
        let fr = self.frow(n, e);
        if !(fr >= r0 && fr < r1 && fr < self.rows_f) {
            return None;
        }
        let fc = self.fcol(n, e);
        if !(fc >= 0.0 && fc < self.cols_f) {
            return None;
        }
        // Both are ≥ 0 and finite: truncation is floor.
        Some((fr as usize, fc as usize))
    }

    /// True when [`grid_soundings_on`] counts the sounding: the acceptance test of `keys_of`
    /// over all rows (inside the grid, depth accepted by `depth_ok`).
    #[inline(always)]
    pub(crate) fn gridded(&self, n: f64, e: f64, d: f64) -> bool {
        let fr = self.frow(n, e);
        let fc = self.fcol(n, e);
        (fr >= 0.0) & (fr < self.rows_f) & (fc >= 0.0) & (fc < self.cols_f) & depth_ok(d)
    }

    pub(crate) fn cols(&self) -> usize {
        self.cols
    }
}

/// Soundings per parallel work item of the extent scan.
const EXTENT_CHUNK: usize = 1 << 16;

/// Grid spec covering the projected soundings, aligned to multiples of `cell_m`.
pub fn grid_spec_for(
    pts: &Soundings,
    frame: &ProjectedFrame,
    cell_m: f64,
) -> Result<GridSpec, GridError> {
    if !(cell_m > 0.0 && cell_m.is_finite()) {
        return Err(GridError::Input(format!(
            "cell_m = {cell_m}: must be a positive number of metres"
        )));
    }
    let a = frame.affine;
    let init = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    // Chunks with a branch-free inner loop (vectorisable min/max); rejected soundings map to ±∞.
    let ext = pts
        .north_m
        .par_chunks(EXTENT_CHUNK)
        .zip(pts.east_m.par_chunks(EXTENT_CHUNK))
        .zip(pts.down_m.par_chunks(EXTENT_CHUNK))
        .map(|((north, east), down)| {
            let mut m = init;
            for ((&n, &e), &d) in north.iter().zip(east).zip(down) {
                let ok = n.is_finite() & e.is_finite() & depth_ok(d);
                let x = a[0] + a[1] * n + a[2] * e;
                let y = a[3] + a[4] * n + a[5] * e;
                let (lo_y, lo_x) = if ok {
                    (y, x)
                } else {
                    (f64::INFINITY, f64::INFINITY)
                };
                let (hi_y, hi_x) = if ok {
                    (y, x)
                } else {
                    (f64::NEG_INFINITY, f64::NEG_INFINITY)
                };
                m[0] = if lo_y < m[0] { lo_y } else { m[0] };
                m[1] = if lo_x < m[1] { lo_x } else { m[1] };
                m[2] = if hi_y > m[2] { hi_y } else { m[2] };
                m[3] = if hi_x > m[3] { hi_x } else { m[3] };
            }
            m
        })
        .reduce(
            || init,
            |p, q| {
                [
                    p[0].min(q[0]),
                    p[1].min(q[1]),
                    p[2].max(q[2]),
                    p[3].max(q[3]),
                ]
            },
        );
    if !ext.iter().all(|v| v.is_finite()) {
        return Err(GridError::Input("no finite soundings to grid".to_string()));
    }
    Ok(GridSpec::covering(ext[0], ext[1], ext[2], ext[3], cell_m))
}

/// Grid the soundings: spec from their projected extent, then [`grid_soundings_on`].
pub fn grid_soundings(
    pts: &Soundings,
    frame: &ProjectedFrame,
    params: &GridParams,
) -> Result<BathyGrid, GridError> {
    pts.check()?;
    let spec = grid_spec_for(pts, frame, params.cell_m)?;
    grid_soundings_on(pts, frame, spec, params)
}

/// Bands of a bathymetry grid (count, mean, median, σ, min, max, uncertainty), 4 bytes each.
pub const BATHY_BANDS: usize = 7;

/// Check that the bathymetry arrays of `spec` fit in `budget`.
pub fn check_grid_memory(spec: &GridSpec, budget: &MemoryBudget) -> Result<(), MemoryError> {
    let cells = spec.rows as f64 * spec.cols as f64;
    budget.check(
        &format!(
            "grid: {} × {} cells × {BATHY_BANDS} bands at cell_m = {} m",
            spec.rows, spec.cols, spec.cell_m
        ),
        array_bytes(cells * BATHY_BANDS as f64, 4),
        "use a larger [grid] cell_m",
    )
}

/// Grid the soundings on a given projected grid (soundings outside it are ignored).
pub fn grid_soundings_on(
    pts: &Soundings,
    frame: &ProjectedFrame,
    spec: GridSpec,
    params: &GridParams,
) -> Result<BathyGrid, GridError> {
    pts.check()?;
    if spec.len() > params.max_cells || spec.len() >= u32::MAX as usize {
        return Err(GridError::Input(format!(
            "the grid would have {} × {} = {} cells (max_cells = {}): use a larger cell_m",
            spec.rows,
            spec.cols,
            spec.len(),
            params.max_cells
        )));
    }
    check_grid_memory(&spec, &MemoryBudget::from_env()?)?;
    let z_ref = pts
        .down_m
        .iter()
        .copied()
        .find(|d| depth_ok(*d))
        .unwrap_or(0.0);
    let binner = Binner::new(frame, &spec);
    let n_cells = spec.len();
    // The output arrays are the accumulators (see `Cells`): zero-filled allocations, no
    // separate accumulator grid, finished in place tile by tile.
    let mut out = BathyGrid {
        spec,
        count: vec![0; n_cells],
        mean_depth_m: vec![0.0; n_cells],
        median_depth_m: None,
        std_m: vec![0.0; n_cells],
        min_depth_m: vec![0.0; n_cells],
        max_depth_m: vec![0.0; n_cells],
        uncertainty_m: vec![0.0; n_cells],
        soundings_used: 0,
    };
    out.soundings_used = accumulate_tiled(pts, &binner, &mut out, params.median.then_some(z_ref));
    Ok(out)
}

/// Soundings are processed in blocks: a branch-free loop computes the cell keys of a block
/// (vectorisable), then a second loop puts them into their tile's bucket.
const BLOCK: usize = 2048;

/// Cell keys (relative to row `r0`) of soundings `lo..hi`, `u32::MAX` for those outside rows
/// `[r0, r1)` or with a depth rejected by `depth_ok`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn keys_of(
    pts: &Soundings,
    b: &Binner,
    lo: usize,
    hi: usize,
    r0: usize,
    r1: usize,
    out: &mut [u32],
) {
    let (r0f, r1f) = (r0 as f64, r1 as f64);
    let cols = b.cols() as u32;
    let r0u = r0 as u32;
    let (north, east, down) = (
        &pts.north_m[lo..hi],
        &pts.east_m[lo..hi],
        &pts.down_m[lo..hi],
    );
    for (((o, &n), &e), &d) in out.iter_mut().zip(north).zip(east).zip(down) {
        let fr = b.frow(n, e);
        let fc = b.fcol(n, e);
        let ok = (fr >= r0f) & (fr < r1f) & (fc >= 0.0) & (fc < b.cols_f) & depth_ok(d);
        // Saturating casts: NaN → 0, harmless because `ok` is false then.
        let k = (fr as u32)
            .wrapping_sub(r0u)
            .wrapping_mul(cols)
            .wrapping_add(fc as u32);
        *o = if ok { k } else { u32::MAX };
    }
}

/// The six output arrays of a tile, used as its accumulators:
///
/// | array | during the scan | after [`finish`] |
/// |---|---|---|
/// | `count` | n | n |
/// | `min_depth_m` | K = min z (the shift) | min z |
/// | `max_depth_m` | max z | max z |
/// | `mean_depth_m` | S = Σ(zᵢ − K) | K + S/n |
/// | `std_m` | Q = Σ(zᵢ − K)² | √((Q − S²/n)/(n − 1)) |
/// | `uncertainty_m` | Σσᵢ² | max(√(Σσᵢ²/n), s) |
///
/// Shifting by the cell's own running minimum K keeps |zᵢ − K| at the size of the spread within
/// the cell, so single-precision sums lose nothing that matters (and Q − S²/n does not cancel),
/// whatever the absolute depth. When a new sounding lowers K by δ = K_old − K_new the sums are
/// re-shifted exactly: S += n·δ, Q += 2δ·S + n·δ² (branch-free; δ = 0 otherwise).
struct Cells<'a> {
    count: &'a mut [u32],
    sum: &'a mut [f32],
    sumsq: &'a mut [f32],
    sig2: &'a mut [f32],
    min: &'a mut [f32],
    max: &'a mut [f32],
}

impl Cells<'_> {
    /// Add one sounding (depth `d`, 1-σ `s`) to cell `k`; false (ignored) if `k` is out of the
    /// tile.
    #[inline(always)]
    fn add(&mut self, k: usize, d: f64, s: f32) -> bool {
        let (Some(c), Some(sum), Some(sq), Some(sig2), Some(mn), Some(mx)) = (
            self.count.get_mut(k),
            self.sum.get_mut(k),
            self.sumsq.get_mut(k),
            self.sig2.get_mut(k),
            self.min.get_mut(k),
            self.max.get_mut(k),
        ) else {
            return false;
        };
        let zf = d as f32;
        let first = *c == 0;
        let n = *c as f32;
        let k_old = *mn;
        let k_new = if first { zf } else { k_old.min(zf) };
        // First sounding: S = Q = n = 0, so the re-shift terms vanish whatever δ is.
        let delta = k_old - k_new;
        let w = (d - f64::from(k_new)) as f32;
        let s_old = *sum;
        *sum = s_old + n * delta + w;
        *sq += delta * (2.0 * s_old + n * delta) + w * w;
        *sig2 += s * s;
        *mn = k_new;
        *mx = if first { zf } else { mx.max(zf) };
        *c += 1;
        true
    }

    /// Turn the sums into the statistics in place (NaN for empty cells), in f64 from the f32
    /// sums. Branch-free: half the cells may be empty, unpredictably.
    fn finish(&mut self) {
        let it = self
            .count
            .iter()
            .zip(self.sum.iter_mut())
            .zip(self.sumsq.iter_mut())
            .zip(self.sig2.iter_mut())
            .zip(self.min.iter_mut())
            .zip(self.max.iter_mut());
        for (((((&c, mean), sd), unc), mn), mx) in it {
            let n = f64::from(c.max(1));
            let (s, q) = (f64::from(*mean), f64::from(*sd));
            let var = ((q - s * s / n) / (n - 1.0).max(1.0)).max(0.0);
            let std = if c >= 2 { var.sqrt() } else { 0.0 };
            let m = (f64::from(*mn) + s / n) as f32;
            let u = (f64::from(*unc) / n).sqrt().max(std) as f32;
            let empty = c == 0;
            *mean = if empty { f32::NAN } else { m };
            *sd = if c >= 2 { std as f32 } else { f32::NAN };
            *unc = if empty { f32::NAN } else { u };
            *mn = if empty { f32::NAN } else { *mn };
            *mx = if empty { f32::NAN } else { *mx };
        }
    }
}

/// Depths accepted for gridding: finite and within the f32 range (outputs are f32).
#[inline(always)]
fn depth_ok(d: f64) -> bool {
    d.abs() <= f64::from(f32::MAX)
}

/// log₂ of the cells per tile: 2¹⁴ cells × 24 bytes of outputs = 384 KiB, cache resident.
const TILE_SHIFT: u32 = 14;
/// Cells per tile (a tile is a run of consecutive row-major cells).
const TILE_CELLS: usize = 1 << TILE_SHIFT;

/// One accepted sounding as the per-tile pass reads it (16 bytes, streamed).
#[derive(Debug, Clone, Copy, Default)]
struct Rec {
    /// Depth, m.
    d: f64,
    /// 1-σ, m.
    s: f32,
    /// Cell within the tile.
    k: u32,
}

/// The accepted soundings of soundings `lo..hi`, bucketed by tile, in input order within a
/// tile (a stable bucket sort: cell keys per block of [`BLOCK`], then a push into the tile's
/// bucket; no histogram pass and no zero-filled buffer).
fn bucket_chunk(pts: &Soundings, b: &Binner, rows: usize, lo: usize, hi: usize) -> Vec<Vec<Rec>> {
    let tiles = (rows * b.cols()).div_ceil(TILE_CELLS);
    let mut buckets: Vec<Vec<Rec>> = (0..tiles).map(|_| Vec::new()).collect();
    let mut keys = [u32::MAX; BLOCK];
    let mut l = lo;
    while l < hi {
        let h = (l + BLOCK).min(hi);
        let kk = &mut keys[..h - l];
        keys_of(pts, b, l, h, 0, rows, kk);
        let down = pts.down_m.get(l..h).unwrap_or(&[]);
        let sigma = pts.sigma_m.get(l..h).unwrap_or(&[]);
        for ((&k, &d), &s) in kk.iter().zip(down).zip(sigma) {
            if k == u32::MAX {
                continue;
            }
            if let Some(v) = buckets.get_mut((k >> TILE_SHIFT) as usize) {
                v.push(Rec {
                    d,
                    s,
                    k: k & (TILE_CELLS as u32 - 1),
                });
            }
        }
        l = h;
    }
    buckets
}

/// Accumulate all soundings into the (zero-filled) output arrays of `g` and finish them; returns
/// the number of soundings used.
///
/// Scattering soundings straight into a grid of millions of cells misses the cache on nearly
/// every update (a ping's beams spread over a whole swath, and a cell is revisited only by the
/// next survey line). So: (1) per input chunk, in parallel, the cell keys and a stable bucket
/// sort of the soundings (as 16-byte records, read back as a stream) by tile; (2) per tile, in parallel, its soundings from every chunk in
/// input order (so the summation order, hence every bit, is independent of the thread count)
/// into the tile's cache-resident slice of the outputs, which is then finished in place.
///
/// With `median_ref = Some(z_ref)` the tile's medians are computed in the same visit: a counting
/// sort of its depths (as f32 offsets from `z_ref`) by cell, then `select_nth_unstable` per cell.
fn accumulate_tiled(
    pts: &Soundings,
    b: &Binner,
    g: &mut BathyGrid,
    median_ref: Option<f64>,
) -> u64 {
    let n = pts.len();
    let rows = g.spec.rows;
    // A few chunks per thread.
    let chunk_len = n
        .div_ceil(4 * rayon::current_num_threads().max(1))
        .max(BLOCK);
    let chunks: Vec<Vec<Vec<Rec>>> = (0..n.div_ceil(chunk_len))
        .into_par_iter()
        .map(|c| bucket_chunk(pts, b, rows, c * chunk_len, ((c + 1) * chunk_len).min(n)))
        .collect();
    let tiles = g.count.len().div_ceil(TILE_CELLS);
    let mut med = if median_ref.is_some() {
        vec![0.0f32; g.count.len()]
    } else {
        Vec::new()
    };
    let med_tiles: Vec<Option<&mut [f32]>> = if median_ref.is_some() {
        med.chunks_mut(TILE_CELLS).map(Some).collect()
    } else {
        (0..tiles).map(|_| None).collect()
    };
    let used = g
        .count
        .par_chunks_mut(TILE_CELLS)
        .zip(g.mean_depth_m.par_chunks_mut(TILE_CELLS))
        .zip(g.std_m.par_chunks_mut(TILE_CELLS))
        .zip(g.uncertainty_m.par_chunks_mut(TILE_CELLS))
        .zip(g.min_depth_m.par_chunks_mut(TILE_CELLS))
        .zip(g.max_depth_m.par_chunks_mut(TILE_CELLS))
        .zip(med_tiles.into_par_iter())
        .enumerate()
        .map(|(t, ((((((count, sum), sumsq), sig2), min), max), med))| {
            let mut cells = Cells {
                count,
                sum,
                sumsq,
                sig2,
                min,
                max,
            };
            // Stream the tile into the cache (sequential, prefetched) before the scattered updates.
            cells.count.fill(0);
            for a in [
                &mut *cells.sum,
                &mut *cells.sumsq,
                &mut *cells.sig2,
                &mut *cells.min,
                &mut *cells.max,
            ] {
                a.fill(0.0);
            }
            let mut used = 0u64;
            for ch in &chunks {
                let Some(recs) = ch.get(t) else {
                    continue;
                };
                for r in recs {
                    used += u64::from(cells.add(r.k as usize, r.d, r.s));
                }
            }
            if let (Some(med), Some(z_ref)) = (med, median_ref) {
                tile_medians(&chunks, t, cells.count, z_ref, med);
            }
            cells.finish();
            used
        })
        .sum();
    if median_ref.is_some() {
        g.median_depth_m = Some(med);
    }
    used
}

/// Medians of tile `t` (NaN for empty cells) from its soundings and its cell counts.
fn tile_medians(chunks: &[Vec<Vec<Rec>>], t: usize, count: &[u32], z_ref: f64, med: &mut [f32]) {
    // Exclusive prefix sum of the counts: cell k's depths go to vals[off[k]..off[k + 1]].
    let mut off = Vec::with_capacity(count.len() + 1);
    let mut run = 0usize;
    off.push(0);
    for &c in count {
        run += c as usize;
        off.push(run);
    }
    let mut vals = vec![0.0f32; run];
    let mut cursor = off.clone();
    for ch in chunks {
        for r in ch.get(t).map_or(&[][..], |v| v.as_slice()) {
            if let Some(c) = cursor.get_mut(r.k as usize) {
                if let Some(slot) = vals.get_mut(*c) {
                    *slot = (r.d - z_ref) as f32;
                }
                *c += 1;
            }
        }
    }
    for (k, m) in med.iter_mut().enumerate() {
        let (Some(&lo), Some(&hi)) = (off.get(k), off.get(k + 1)) else {
            continue;
        };
        *m = vals
            .get_mut(lo..hi)
            .and_then(median_in_place)
            .map_or(f32::NAN, |v| (z_ref + f64::from(v)) as f32);
    }
}

/// Median of a slice (mean of the two middle values for even lengths), reordering it.
pub(crate) fn median_in_place(v: &mut [f32]) -> Option<f32> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    let h = n / 2;
    let (lower, mid, _) = v.select_nth_unstable_by(h, f32::total_cmp);
    let mid = *mid;
    if n % 2 == 1 {
        Some(mid)
    } else {
        let below = lower.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        Some(0.5 * (below + mid))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn grid_memory_names_cells_and_parameter() {
        let spec = GridSpec::at_origin(210_000, 190_000, 0.001);
        let e = check_grid_memory(&spec, &MemoryBudget::bytes(18 << 30))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("grid: 210000 × 190000 cells × 7 bands at cell_m = 0.001 m need 1040 GiB, above the memory budget of 18 GiB"),
            "{e}"
        );
        assert!(e.ends_with("use a larger [grid] cell_m"), "{e}");
        let small = GridSpec::at_origin(1000, 1000, 0.05);
        assert!(check_grid_memory(&small, &MemoryBudget::bytes(28_000_000)).is_ok());
        assert!(check_grid_memory(&small, &MemoryBudget::bytes(27_999_999)).is_err());
    }

    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rotated_frame() -> ProjectedFrame {
        // A UTM-like map: rotation by 0.3°, scale 0.9996, big offsets.
        let (s, c) = 0.3_f64.to_radians().sin_cos();
        let k = 0.9996;
        ProjectedFrame::from_affine(
            "test",
            "",
            [452_345.678, -k * s, k * c, 3_045_678.9, k * c, k * s],
        )
    }

    fn random_soundings(n: usize, seed: u64) -> Soundings {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = Soundings::default();
        for _ in 0..n {
            let nn = rng.gen_range(-3.0..3.0);
            let e = rng.gen_range(-2.0..4.0);
            let d = 1300.0 + 0.1 * nn + rng.gen_range(-0.05..0.05);
            p.push([nn, e, d], rng.gen_range(0.01..0.05), rng.gen_range(0..3));
        }
        // a few bad values
        p.push([f64::NAN, 0.0, 1300.0], 0.01, 0);
        p.push([0.0, 0.0, f64::INFINITY], 0.01, 0);
        p
    }

    /// Brute force: bucket each sounding by floor division, compute stats with sorted vectors.
    #[test]
    fn matches_brute_force_oracle() {
        // 0.25 m: one tile, ~500 soundings a cell; 0.025 m: four tiles, ~5 a cell.
        for cell_m in [0.25, 0.025] {
            matches_brute_force_oracle_at(cell_m);
        }
    }

    fn matches_brute_force_oracle_at(cell_m: f64) {
        let pts = random_soundings(300_000, 7);
        let frame = rotated_frame();
        let params = GridParams {
            cell_m,
            ..GridParams::default()
        };
        let g = grid_soundings(&pts, &frame, &params).unwrap();
        let spec = g.spec;
        assert!((spec.east0_m / cell_m - (spec.east0_m / cell_m).round()).abs() < 1e-6);
        assert!((spec.north0_m / cell_m - (spec.north0_m / cell_m).round()).abs() < 1e-6);
        if cell_m < 0.1 {
            assert!(spec.len() > 3 * TILE_CELLS, "{}", spec.len());
        }
        let mut cells: Vec<Vec<(f64, f64)>> = vec![Vec::new(); spec.len()];
        for i in 0..pts.len() {
            let (x, y) = frame.to_projected(pts.north_m[i], pts.east_m[i]);
            if !pts.down_m[i].is_finite() {
                continue;
            }
            if let Some(k) = spec.index(y, x) {
                cells[k].push((pts.down_m[i], f64::from(pts.sigma_m[i])));
            }
        }
        let used: usize = cells.iter().map(Vec::len).sum();
        assert_eq!(used as u64, g.soundings_used);
        assert_eq!(used, pts.len() - 2);
        let med = g.median_depth_m.as_ref().unwrap();
        let mut checked = 0;
        for (k, c) in cells.iter().enumerate() {
            assert_eq!(g.count[k] as usize, c.len(), "cell {k}");
            if c.is_empty() {
                assert!(g.mean_depth_m[k].is_nan() && med[k].is_nan());
                continue;
            }
            let n = c.len() as f64;
            let mean = c.iter().map(|v| v.0).sum::<f64>() / n;
            assert!((f64::from(g.mean_depth_m[k]) - mean).abs() < 2e-4);
            let mut z: Vec<f64> = c.iter().map(|v| v.0).collect();
            z.sort_by(f64::total_cmp);
            let m = if z.len() % 2 == 1 {
                z[z.len() / 2]
            } else {
                0.5 * (z[z.len() / 2 - 1] + z[z.len() / 2])
            };
            assert!((f64::from(med[k]) - m).abs() < 2e-4);
            assert!((f64::from(g.min_depth_m[k]) - z[0]).abs() < 2e-4);
            assert!((f64::from(g.max_depth_m[k]) - z[z.len() - 1]).abs() < 2e-4);
            let sd = if c.len() >= 2 {
                (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            if c.len() >= 2 {
                assert!(
                    (f64::from(g.std_m[k]) - sd).abs() < 1e-5,
                    "{} {sd}",
                    g.std_m[k]
                );
            } else {
                assert!(g.std_m[k].is_nan());
            }
            let tpu = (c.iter().map(|v| v.1 * v.1).sum::<f64>() / n).sqrt();
            assert!((f64::from(g.uncertainty_m[k]) - tpu.max(sd)).abs() < 1e-5);
            checked += 1;
        }
        assert!(checked > 100);
    }

    fn same_bits(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn serial_and_parallel_agree_bit_for_bit() {
        // Parallel bands kick in above 200k soundings: 1, 2 and 3 bands must give the same bits.
        let pts = random_soundings(400_000, 11);
        let frame = rotated_frame();
        let params = GridParams {
            cell_m: 0.025,
            ..GridParams::default()
        };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| grid_soundings(&pts, &frame, &params).unwrap())
        };
        let g1 = run(1);
        assert!(g1.occupied_cells() > 50_000);
        for t in [2, 3] {
            let g = run(t);
            assert_eq!(g.count, g1.count);
            assert_eq!(g.soundings_used, g1.soundings_used);
            assert!(same_bits(&g.mean_depth_m, &g1.mean_depth_m));
            assert!(same_bits(&g.std_m, &g1.std_m));
            assert!(same_bits(&g.min_depth_m, &g1.min_depth_m));
            assert!(same_bits(&g.max_depth_m, &g1.max_depth_m));
            assert!(same_bits(&g.uncertainty_m, &g1.uncertainty_m));
            let (a, b) = (
                g.median_depth_m.unwrap(),
                g1.median_depth_m.as_ref().unwrap().clone(),
            );
            assert!(same_bits(&a, &b));
        }
    }

    /// Deep water, tiny spread, far from the first sounding's depth, minima arriving late (every
    /// re-shift path): mean and std against a two-pass f64 oracle.
    #[test]
    fn variance_is_stable_against_two_pass_oracle() {
        let frame = ProjectedFrame::from_affine("t", "", [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut p = Soundings::default();
        p.push([0.05, 0.05, 0.0], 0.01, 0); // a shallow first sounding in its own cell
        let cells = 50;
        for i in 0..20_000 {
            let c = i % cells;
            let (n, e) = (0.25 + 0.1 * (c / 10) as f64, 0.05 + 0.1 * (c % 10) as f64);
            // Decreasing trend: new minima keep arriving; spread 0.1 mm at 11 km depth.
            let d = 11_000.0 + 1e-4 * rng.gen_range(-1.0..1.0) - 1e-7 * i as f64;
            p.push([n, e, d], 0.01, 0);
        }
        let params = GridParams {
            cell_m: 0.1,
            median: false,
            ..GridParams::default()
        };
        let g = grid_soundings(&p, &frame, &params).unwrap();
        let mut by_cell: Vec<Vec<f64>> = vec![Vec::new(); g.spec.len()];
        for i in 0..p.len() {
            let k = g.spec.index(p.north_m[i], p.east_m[i]).unwrap();
            by_cell[k].push(p.down_m[i]);
        }
        let mut checked = 0;
        for (k, z) in by_cell.iter().enumerate() {
            if z.len() < 2 {
                continue;
            }
            let n = z.len() as f64;
            let mean = z.iter().sum::<f64>() / n;
            let sd = (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            assert!(sd > 1e-5, "{sd}");
            // One f32 ulp at 11 km is 9.8e-4 m: the mean must round to within one ulp.
            assert!(
                (f64::from(g.mean_depth_m[k]) - mean).abs() <= 1e-3,
                "cell {k}"
            );
            let rel = (f64::from(g.std_m[k]) - sd).abs() / sd;
            assert!(rel < 1e-3, "cell {k}: std {} vs {sd}", g.std_m[k]);
            checked += 1;
        }
        assert_eq!(checked, cells);
    }

    #[test]
    fn median_in_place_even_and_odd() {
        assert_eq!(median_in_place(&mut []), None);
        assert_eq!(median_in_place(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn rejects_bad_cell_and_huge_grids() {
        let pts = random_soundings(100, 1);
        let f = rotated_frame();
        let p = GridParams {
            cell_m: 0.0,
            ..GridParams::default()
        };
        assert!(grid_soundings(&pts, &f, &p).is_err());
        let p = GridParams {
            cell_m: 0.001,
            max_cells: 1000,
            ..GridParams::default()
        };
        assert!(grid_soundings(&pts, &f, &p).is_err());
        assert!(grid_soundings(&Soundings::default(), &f, &GridParams::default()).is_err());
    }
}
