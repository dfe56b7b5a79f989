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

mod binner;
mod cells;
mod tiles;

pub(crate) use binner::Binner;
use binner::depth_ok;
use tiles::{Robust, accumulate_tiled};

/// Parameters of the gridding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridParams {
    /// Cell size, m (projected CRS units).
    pub cell_m: f64,
    /// Also compute the per-cell robust elevation (a second pass): the median, refined by
    /// `trim_sigma`.
    pub median: bool,
    /// With `median`: the elevation is the mean of the cell's soundings within `trim_sigma` of
    /// their own 1-σ from the cell median (0: the plain median).
    pub trim_sigma: f64,
    /// Refuse grids with more cells than this (memory guard).
    pub max_cells: usize,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            cell_m: 0.05,
            median: true,
            trim_sigma: 3.0,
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
    /// Robust depth, m: the median-anchored trimmed mean (the median with `trim_sigma` 0; `None`
    /// when not computed).
    pub robust_depth_m: Option<Vec<f32>>,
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
    /// Elevation (positive up, = −depth) of each cell: the robust elevation (the median-anchored
    /// trimmed mean) when computed, else the mean.
    pub fn elevation_m(&self) -> Vec<f32> {
        self.robust_depth_m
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
        robust_depth_m: None,
        std_m: vec![0.0; n_cells],
        min_depth_m: vec![0.0; n_cells],
        max_depth_m: vec![0.0; n_cells],
        uncertainty_m: vec![0.0; n_cells],
        soundings_used: 0,
    };
    let robust = params.median.then_some(Robust {
        z_ref,
        trim_sigma: params.trim_sigma as f32,
    });
    out.soundings_used = accumulate_tiled(pts, &binner, &mut out, robust);
    Ok(out)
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
            assert!(spec.len() > 3 * tiles::TILE_CELLS, "{}", spec.len());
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
        let med = g.robust_depth_m.as_ref().unwrap();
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
            // The robust elevation: mean of the soundings within 3σ of the median (cells with a
            // sounding at the edge of the band, where f32 rounding decides, are skipped).
            let trim = params.trim_sigma;
            let near_edge = c
                .iter()
                .any(|v| ((v.0 - m).abs() - trim * v.1).abs() < 1e-5);
            let kept: Vec<f64> = c
                .iter()
                .filter(|v| (v.0 - m).abs() <= trim * v.1)
                .map(|v| v.0)
                .collect();
            let robust = if kept.is_empty() {
                m
            } else {
                kept.iter().sum::<f64>() / kept.len() as f64
            };
            if !near_edge {
                assert!((f64::from(med[k]) - robust).abs() < 2e-4, "cell {k}");
            }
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
                g.robust_depth_m.unwrap(),
                g1.robust_depth_m.as_ref().unwrap().clone(),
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
