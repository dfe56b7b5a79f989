//! The tiled pass of the gridding: soundings bucketed by tile of [`TILE_CELLS`] consecutive
//! cells, then each tile accumulated (and its medians taken) while it sits in cache.

use super::BathyGrid;
use super::binner::{Binner, keys_of};
use super::cells::Cells;
use crate::soundings::Soundings;
use rayon::prelude::*;

/// Soundings are processed in blocks: a branch-free loop computes the cell keys of a block
/// (vectorisable), then a second loop puts them into their tile's bucket.
const BLOCK: usize = 2048;

/// log₂ of the cells per tile: 2¹⁴ cells × 24 bytes of outputs = 384 KiB, cache resident.
const TILE_SHIFT: u32 = 14;
/// Cells per tile (a tile is a run of consecutive row-major cells).
pub(super) const TILE_CELLS: usize = 1 << TILE_SHIFT;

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

/// The robust per-cell elevation: depths as f32 offsets from `z_ref`; the median, then the
/// mean of the soundings within `trim_sigma` of their 1-σ from it (0: the median alone).
#[derive(Debug, Clone, Copy)]
pub(super) struct Robust {
    pub(super) z_ref: f64,
    pub(super) trim_sigma: f32,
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
/// With `robust = Some(..)` the tile's robust elevations are computed in the same visit: a
/// counting sort of its depths (as f32 offsets from `z_ref`) by cell, then
/// `select_nth_unstable` per cell and the trimmed mean about that median.
pub(super) fn accumulate_tiled(
    pts: &Soundings,
    b: &Binner,
    g: &mut BathyGrid,
    robust: Option<Robust>,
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
    let mut med = if robust.is_some() {
        vec![0.0f32; g.count.len()]
    } else {
        Vec::new()
    };
    let med_tiles: Vec<Option<&mut [f32]>> = if robust.is_some() {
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
            let used = accumulate_tile(&mut cells, &chunks, t);
            if let (Some(med), Some(robust)) = (med, robust) {
                tile_robust_depths(&chunks, t, cells.count, robust, med);
            }
            cells.finish();
            used
        })
        .sum();
    if robust.is_some() {
        g.robust_depth_m = Some(med);
    }
    used
}

/// Zero the accumulators of tile `t` (streaming the tile into the cache, sequential and
/// prefetched, before the scattered updates), then add its soundings from every chunk in input
/// order; returns the soundings added (records with a cell outside the tile are not).
fn accumulate_tile(cells: &mut Cells<'_>, chunks: &[Vec<Vec<Rec>>], t: usize) -> u64 {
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
    for ch in chunks {
        let Some(recs) = ch.get(t) else {
            continue;
        };
        for r in recs {
            used += u64::from(cells.add(r.k as usize, r.d, r.s));
        }
    }
    used
}

/// Robust elevations of tile `t` (NaN for empty cells) from its soundings and its cell counts.
fn tile_robust_depths(
    chunks: &[Vec<Vec<Rec>>],
    t: usize,
    count: &[u32],
    robust: Robust,
    med: &mut [f32],
) {
    // Exclusive prefix sum of the counts: cell k's soundings go to vals[off[k]..off[k + 1]].
    let mut off = Vec::with_capacity(count.len() + 1);
    let mut run = 0usize;
    off.push(0);
    for &c in count {
        run += c as usize;
        off.push(run);
    }
    let mut vals = vec![(0.0f32, 0.0f32); run];
    let mut cursor = off.clone();
    for ch in chunks {
        for r in ch.get(t).map_or(&[][..], |v| v.as_slice()) {
            if let Some(c) = cursor.get_mut(r.k as usize) {
                if let Some(slot) = vals.get_mut(*c) {
                    *slot = ((r.d - robust.z_ref) as f32, r.s);
                }
                *c += 1;
            }
        }
    }
    let mut scratch = Vec::new();
    for (k, m) in med.iter_mut().enumerate() {
        let (Some(&lo), Some(&hi)) = (off.get(k), off.get(k + 1)) else {
            continue;
        };
        *m = vals
            .get(lo..hi)
            .and_then(|cell| trimmed_mean(cell, robust.trim_sigma, &mut scratch))
            .map_or(f32::NAN, |v| (robust.z_ref + f64::from(v)) as f32);
    }
}

/// The median-anchored trimmed mean of one cell's `(depth, 1-σ)` soundings: the mean of the
/// depths within `trim_sigma`·σ of the median; the median itself when `trim_sigma` is 0 or
/// when no sounding is that close (an even count whose two middle values are far apart).
/// The median keeps a spike from moving the cell; the mean of the rest keeps the efficiency of
/// the mean (the median's variance is ≈ 1.35× the mean's for 3–4 Gaussian soundings).
pub(crate) fn trimmed_mean(
    cell: &[(f32, f32)],
    trim_sigma: f32,
    scratch: &mut Vec<f32>,
) -> Option<f32> {
    scratch.clear();
    scratch.extend(cell.iter().map(|&(d, _)| d));
    let m = median_in_place(scratch)?;
    if trim_sigma <= 0.0 {
        return Some(m);
    }
    let (mut sum, mut n) = (0.0f64, 0u32);
    for &(d, s) in cell {
        if (d - m).abs() <= trim_sigma * s {
            sum += f64::from(d);
            n += 1;
        }
    }
    Some(if n == 0 {
        m
    } else {
        (sum / f64::from(n)) as f32
    })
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

    #[test]
    fn trimmed_mean_rejects_a_spike_and_averages_the_rest() {
        let mut scratch = Vec::new();
        // Three soundings 1 cm apart and a 2 m spike: the median (0.015) is the middle, the
        // spike is 200 σ away, the rest average to 0.01.
        let cell = [(0.0, 0.01), (0.01, 0.01), (0.02, 0.01), (2.0, 0.01)];
        let m = trimmed_mean(&cell, 3.0, &mut scratch).unwrap();
        assert!((m - 0.01).abs() < 1e-7, "{m}");
        // trim 0: the plain median.
        assert_eq!(trimmed_mean(&cell, 0.0, &mut scratch), Some(0.015));
        // Two soundings far apart: both outside 3σ of their midpoint, so the median (midpoint).
        let far = [(0.0, 0.01), (1.0, 0.01)];
        assert_eq!(trimmed_mean(&far, 3.0, &mut scratch), Some(0.5));
        // Each sounding's own σ sets its band: a noisy one 5 cm off stays, a precise one goes.
        let mixed = [(0.0, 0.001), (0.001, 0.001), (0.05, 0.02), (-0.05, 0.001)];
        let m = trimmed_mean(&mixed, 3.0, &mut scratch).unwrap();
        assert!((m - 0.051 / 3.0).abs() < 1e-6, "{m}");
        assert_eq!(trimmed_mean(&[], 3.0, &mut scratch), None);
    }

    #[test]
    fn median_in_place_even_and_odd() {
        assert_eq!(median_in_place(&mut []), None);
        assert_eq!(median_in_place(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    /// Tile 1 gets records from two chunks; stale values in the accumulators are zeroed first
    /// and a record outside the tile is not counted.
    #[test]
    fn accumulate_tile_zeroes_then_adds_every_chunk_in_order() {
        let rec = |k: u32, d: f64, s: f32| Rec { d, s, k };
        let chunks = vec![
            vec![
                vec![rec(0, 99.0, 9.0)],
                vec![rec(0, 10.0, 0.1), rec(2, 4.0, 0.2)],
            ],
            vec![Vec::new(), vec![rec(0, 11.0, 0.1), rec(7, 1.0, 0.1)]],
        ];
        let (mut count, mut sum, mut sumsq) = (vec![5u32; 3], vec![7.0f32; 3], vec![7.0f32; 3]);
        let (mut sig2, mut min, mut max) = (vec![7.0f32; 3], vec![7.0f32; 3], vec![7.0f32; 3]);
        let mut cells = Cells {
            count: &mut count,
            sum: &mut sum,
            sumsq: &mut sumsq,
            sig2: &mut sig2,
            min: &mut min,
            max: &mut max,
        };
        // A tile no chunk has: nothing added, the stale values zeroed.
        assert_eq!(accumulate_tile(&mut cells, &chunks, 5), 0);
        assert_eq!(cells.count, [0, 0, 0]);
        assert_eq!(cells.max, [0.0, 0.0, 0.0]);
        assert_eq!(accumulate_tile(&mut cells, &chunks, 1), 3);
        // Cell 0: depths 10 and 11 (shift K = 10: S = 1, Q = 1), Σσ² = 0.02.
        assert_eq!(count, [2, 0, 1]);
        assert_eq!((min[0], max[0], sum[0], sumsq[0]), (10.0, 11.0, 1.0, 1.0));
        assert!((sig2[0] - 0.02).abs() < 1e-7, "{}", sig2[0]);
        // Cell 1 untouched, zeroed; cell 2 one sounding.
        assert_eq!(
            (sum[1], sumsq[1], sig2[1], min[1], max[1]),
            (0.0, 0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!((min[2], max[2], sum[2]), (4.0, 4.0, 0.0));
    }
}
