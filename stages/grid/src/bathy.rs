//! Per-cell statistics of soundings on a projected grid.
//!
//! See the crate docs for the formulas. Two passes at most:
//!
//! 1. *Fast path* (always): one scan accumulating, per cell, the count, Σ(z − z_ref),
//!    Σ(z − z_ref)², min, max and Σσ² in f64/f32 (z_ref = the first finite depth, so the sums of
//!    squares do not cancel catastrophically at 1 000 m depth). The cell index comes from integer
//!    truncation of `(x − x0)·(1/cell)` after a range check that also rejects NaN.
//! 2. *Median* (optional): a counting sort of the depths by cell (offsets from the pass-1
//!    counts), then `select_nth_unstable` per cell.
//!
//! Both passes run over row bands in parallel ([`crate::bands`]).

use crate::GridError;
use crate::bands::{parts_for, row_bands, split_bands};
use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use rayon::prelude::*;
use seachange_core::grid::{Grid, GridSpec};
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

#[derive(Debug, Clone, Copy)]
struct Acc {
    sum: f64,
    sumsq: f64,
    sig2: f32,
    count: u32,
    min: f32,
    max: f32,
}

const EMPTY: Acc = Acc {
    sum: 0.0,
    sumsq: 0.0,
    sig2: 0.0,
    count: 0,
    min: f32::INFINITY,
    max: f32::NEG_INFINITY,
};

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

    pub(crate) fn cols(&self) -> usize {
        self.cols
    }
}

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
    let ext = (0..pts.len())
        .into_par_iter()
        .with_min_len(65_536)
        .fold(
            || init,
            |mut m, i| {
                let (n, e, d) = (pts.north_m[i], pts.east_m[i], pts.down_m[i]);
                if n.is_finite() && e.is_finite() && d.is_finite() {
                    let x = a[0] + a[1] * n + a[2] * e;
                    let y = a[3] + a[4] * n + a[5] * e;
                    m[0] = m[0].min(y);
                    m[1] = m[1].min(x);
                    m[2] = m[2].max(y);
                    m[3] = m[3].max(x);
                }
                m
            },
        )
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
    let z_ref = pts
        .down_m
        .iter()
        .copied()
        .find(|d| d.is_finite())
        .unwrap_or(0.0);
    let binner = Binner::new(frame, &spec);
    let bands = row_bands(spec.rows, parts_for(pts.len()));
    let mut acc = vec![EMPTY; spec.len()];
    {
        let slices = split_bands(&mut acc, spec.cols, &bands);
        slices
            .into_par_iter()
            .zip(bands.par_iter())
            .for_each(|(band, &(r0, r1))| accumulate(pts, &binner, z_ref, band, r0, r1));
    }
    let n_cells = spec.len();
    let mut out = BathyGrid {
        spec,
        count: vec![0; n_cells],
        mean_depth_m: vec![f32::NAN; n_cells],
        median_depth_m: None,
        std_m: vec![f32::NAN; n_cells],
        min_depth_m: vec![f32::NAN; n_cells],
        max_depth_m: vec![f32::NAN; n_cells],
        uncertainty_m: vec![f32::NAN; n_cells],
        soundings_used: 0,
    };
    out.count
        .par_iter_mut()
        .zip(out.mean_depth_m.par_iter_mut())
        .zip(out.std_m.par_iter_mut())
        .zip(out.min_depth_m.par_iter_mut())
        .zip(out.max_depth_m.par_iter_mut())
        .zip(out.uncertainty_m.par_iter_mut())
        .zip(acc.par_iter())
        .for_each(|((((((c, mean), sd), mn), mx), u), a)| {
            *c = a.count;
            if a.count == 0 {
                return;
            }
            let n = f64::from(a.count);
            let m = a.sum / n;
            *mean = (z_ref + m) as f32;
            *mn = (z_ref + f64::from(a.min)) as f32;
            *mx = (z_ref + f64::from(a.max)) as f32;
            let s = if a.count >= 2 {
                let var = ((a.sumsq - a.sum * m) / (n - 1.0)).max(0.0);
                let s = var.sqrt();
                *sd = s as f32;
                s
            } else {
                0.0
            };
            let tpu = (f64::from(a.sig2) / n).sqrt();
            *u = tpu.max(s) as f32;
        });
    out.soundings_used = acc.iter().map(|a| u64::from(a.count)).sum();
    if params.median {
        out.median_depth_m = Some(medians(pts, &binner, &bands, &out.count, z_ref)?);
    }
    Ok(out)
}

/// Soundings are processed in blocks: a branch-free loop computes the cell keys of a block
/// (vectorisable), then a second loop scatters into the accumulators.
const BLOCK: usize = 2048;

/// Cell keys (relative to row `r0`) of soundings `lo..hi`, `u32::MAX` for those outside the band
/// or not finite.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn keys_of(
    pts: &Soundings,
    b: &Binner,
    z_ref: f64,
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
        let z = d - z_ref;
        let ok =
            (fr >= r0f) & (fr < r1f) & (fc >= 0.0) & (fc < b.cols_f) & (z.abs() < f64::INFINITY);
        // Saturating casts: NaN → 0, harmless because `ok` is false then.
        let k = (fr as u32)
            .wrapping_sub(r0u)
            .wrapping_mul(cols)
            .wrapping_add(fc as u32);
        *o = if ok { k } else { u32::MAX };
    }
}

fn accumulate(pts: &Soundings, b: &Binner, z_ref: f64, band: &mut [Acc], r0: usize, r1: usize) {
    let n = pts.len();
    let mut keys = [u32::MAX; BLOCK];
    let mut lo = 0;
    while lo < n {
        let hi = (lo + BLOCK).min(n);
        let kk = &mut keys[..hi - lo];
        keys_of(pts, b, z_ref, lo, hi, r0, r1, kk);
        let (down, sig) = (&pts.down_m[lo..hi], &pts.sigma_m[lo..hi]);
        for ((&k, &d), &s) in kk.iter().zip(down).zip(sig) {
            if k == u32::MAX {
                continue;
            }
            if let Some(a) = band.get_mut(k as usize) {
                let z = d - z_ref;
                let zf = z as f32;
                a.sum += z;
                a.sumsq += z * z;
                a.sig2 += s * s;
                a.count += 1;
                a.min = a.min.min(zf);
                a.max = a.max.max(zf);
            }
        }
        lo = hi;
    }
}

/// Medians by counting sort: the pass-1 counts give each cell's slot range; a second scan
/// scatters (z − z_ref) as f32 into the slots; each cell's slice is then partially sorted.
fn medians(
    pts: &Soundings,
    b: &Binner,
    bands: &[(usize, usize)],
    count: &[u32],
    z_ref: f64,
) -> Result<Vec<f32>, GridError> {
    let cols = b.cols();
    let total: usize = count.iter().map(|&c| c as usize).sum();
    // Offsets per cell (exclusive prefix sum), in u64 to be safe for any input size.
    let mut offsets = Vec::with_capacity(count.len() + 1);
    let mut run = 0u64;
    offsets.push(0u64);
    for &c in count {
        run += u64::from(c);
        offsets.push(run);
    }
    let mut values = vec![0.0f32; total];
    let mut med = vec![f32::NAN; count.len()];
    // Split the value buffer at the band boundaries (cells of a band are contiguous).
    let mut value_slices = Vec::with_capacity(bands.len());
    {
        let mut rest: &mut [f32] = &mut values;
        for &(r0, r1) in bands {
            let lo = offsets.get(r0 * cols).copied().unwrap_or(run);
            let hi = offsets.get(r1 * cols).copied().unwrap_or(run);
            let len = (hi - lo) as usize;
            if len > rest.len() {
                return Err(GridError::Input("median: inconsistent cell counts".into()));
            }
            let (h, t) = std::mem::take(&mut rest).split_at_mut(len);
            value_slices.push(h);
            rest = t;
        }
    }
    let med_slices = split_bands(&mut med, cols, bands);
    value_slices
        .into_par_iter()
        .zip(med_slices)
        .zip(bands.par_iter())
        .for_each(|((vals, meds), &(r0, r1))| {
            let base_cell = r0 * cols;
            let base = offsets.get(base_cell).copied().unwrap_or(0);
            let cells = (r1 - r0) * cols;
            let mut cursor: Vec<u64> = offsets
                .get(base_cell..base_cell + cells)
                .map(|s| s.iter().map(|o| o - base).collect())
                .unwrap_or_default();
            let mut keys = [u32::MAX; BLOCK];
            let mut lo = 0;
            while lo < pts.len() {
                let hi = (lo + BLOCK).min(pts.len());
                let kk = &mut keys[..hi - lo];
                keys_of(pts, b, z_ref, lo, hi, r0, r1, kk);
                for (&k, &d) in kk.iter().zip(&pts.down_m[lo..hi]) {
                    if k == u32::MAX {
                        continue;
                    }
                    if let Some(cur) = cursor.get_mut(k as usize) {
                        if let Some(slot) = vals.get_mut(*cur as usize) {
                            *slot = (d - z_ref) as f32;
                        }
                        *cur += 1;
                    }
                }
                lo = hi;
            }
            for (k, m) in meds.iter_mut().enumerate() {
                let (Some(&lo), Some(&hi)) =
                    (offsets.get(base_cell + k), offsets.get(base_cell + k + 1))
                else {
                    continue;
                };
                let (lo, hi) = ((lo - base) as usize, (hi - base) as usize);
                if let Some(v) = vals.get_mut(lo..hi).and_then(median_in_place) {
                    *m = (z_ref + f64::from(v)) as f32;
                }
            }
        });
    Ok(med)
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
        let pts = random_soundings(300_000, 7);
        let frame = rotated_frame();
        let params = GridParams {
            cell_m: 0.25,
            ..GridParams::default()
        };
        let g = grid_soundings(&pts, &frame, &params).unwrap();
        let spec = g.spec;
        assert!((spec.east0_m / 0.25 - (spec.east0_m / 0.25).round()).abs() < 1e-6);
        assert!((spec.north0_m / 0.25 - (spec.north0_m / 0.25).round()).abs() < 1e-6);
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

    #[test]
    fn serial_and_parallel_agree_and_half_cell_alignment() {
        // Parallel bands kick in above 200k soundings; compare a big run with a single-band one.
        let pts = random_soundings(400_000, 11);
        let frame = rotated_frame();
        let params = GridParams {
            cell_m: 0.025,
            ..GridParams::default()
        };
        let g = grid_soundings(&pts, &frame, &params).unwrap();
        let binner = Binner::new(&frame, &g.spec);
        let mut acc = vec![EMPTY; g.spec.len()];
        accumulate(&pts, &binner, pts.down_m[0], &mut acc, 0, g.spec.rows);
        for (k, a) in acc.iter().enumerate() {
            assert_eq!(a.count, g.count[k]);
        }
        let m = medians(&pts, &binner, &[(0, g.spec.rows)], &g.count, pts.down_m[0]).unwrap();
        let gm = g.median_depth_m.as_ref().unwrap();
        for (a, b) in m.iter().zip(gm) {
            assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
        }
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
