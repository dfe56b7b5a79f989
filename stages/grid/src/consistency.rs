//! Self-consistency of a map built from submaps (after Roman & Singh, 2006/2007).
//!
//! Exact procedure, per cell c of the grid (projected coordinates):
//!
//! 1. The submaps *covering* c are those with at least `min_points` soundings in c. With fewer
//!    than two, the cell is NaN.
//! 2. For each ordered pair (a, b) of covering submaps, and for each draw: take
//!    `samples_per_submap` soundings of a in c drawn uniformly without replacement (all of them
//!    when a has no more), and for each sampled point p find the nearest sounding q of b among
//!    b's soundings in the 3 × 3 cells around c. The pair's disagreement is the mean over the
//!    sampled p of the distance d(p, q):
//!    * [`Distance::Vertical`] (default): q is the *horizontally* nearest point and
//!      d = |z_p − z_q| — a vertical separation of the two surfaces, insensitive to the
//!      horizontal sampling density;
//!    * [`Distance::ThreeD`]: q is the nearest point in 3-D and d = |p − q| (Roman & Singh's
//!      point-cloud distance).
//! 3. The draw's cell value is the maximum over ordered pairs (the worst-case disagreement).
//! 4. The cell value is the mean over `draws` draws (one draw when no submap needed sampling,
//!    as further draws would repeat it).
//!
//! The random draws come from ChaCha8 seeded with `seed`, one stream per grid row, so the result
//! does not depend on the thread count. Soundings are bucketed by cell with a counting sort and
//! sorted by submap inside each cell (spatial hashing); rows run in parallel.

use crate::GridError;
use crate::bathy::Binner;
use crate::projection::ProjectedFrame;
use crate::soundings::Soundings;
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use seachange_core::grid::{Grid, GridSpec};
use serde::{Deserialize, Serialize};

/// How the distance between a sounding and the other submap is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distance {
    /// |Δz| to the horizontally nearest point.
    #[default]
    Vertical,
    /// Euclidean distance to the nearest point in 3-D.
    #[serde(rename = "3d")]
    ThreeD,
}

/// Parameters of the consistency metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsistencyParams {
    /// Points sampled per submap per cell per draw.
    pub samples_per_submap: usize,
    /// Random draws averaged.
    pub draws: usize,
    /// Soundings a submap needs in a cell to count as covering it.
    pub min_points: usize,
    /// Distance measure.
    pub distance: Distance,
}

impl Default for ConsistencyParams {
    fn default() -> Self {
        ConsistencyParams {
            samples_per_submap: 10,
            draws: 5,
            min_points: 1,
            distance: Distance::Vertical,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct P {
    x: f32,
    y: f32,
    z: f32,
    submap: u32,
}

/// The consistency grid of `pts` on `spec` (projected through `frame`); NaN where fewer than
/// two submaps cover a cell.
pub fn consistency(
    pts: &Soundings,
    frame: &ProjectedFrame,
    spec: &GridSpec,
    params: &ConsistencyParams,
    seed: u64,
) -> Result<Grid<f32>, GridError> {
    pts.check()?;
    check_params(params, spec.len())?;
    let z_ref = pts
        .down_m
        .iter()
        .copied()
        .find(|d| d.is_finite())
        .unwrap_or(0.0);
    let keys = cell_keys(pts, frame, spec);
    let start = cell_starts(&keys, spec.len());
    let mut buf = bucket_by_cell(pts, frame, spec, &keys, &start, z_ref);
    drop(keys);
    sort_cells_by_submap(&mut buf, &start, spec);
    let data = cell_values(&buf, &start, spec, params, seed);
    Ok(Grid { spec: *spec, data })
}

/// An error unless every count of `params` is at least 1 and `n_cells` fits a `u32` cell key.
fn check_params(params: &ConsistencyParams, n_cells: usize) -> Result<(), GridError> {
    if params.samples_per_submap == 0 || params.draws == 0 || params.min_points == 0 {
        return Err(GridError::Input(format!(
            "consistency: samples_per_submap ({}), draws ({}) and min_points ({}) must be ≥ 1",
            params.samples_per_submap, params.draws, params.min_points
        )));
    }
    if n_cells >= u32::MAX as usize {
        return Err(GridError::Input(format!(
            "consistency: {n_cells} cells is too many; use a larger cell_m"
        )));
    }
    Ok(())
}

/// The row-major cell key of each sounding on `spec`, `u32::MAX` when it lies outside the grid
/// or has no finite depth.
fn cell_keys(pts: &Soundings, frame: &ProjectedFrame, spec: &GridSpec) -> Vec<u32> {
    let binner = Binner::new(frame, spec);
    let rows_f = spec.rows as f64;
    (0..pts.len())
        .into_par_iter()
        .with_min_len(65_536)
        .map(|i| {
            let (n, e) = (pts.north_m[i], pts.east_m[i]);
            if !pts.down_m[i].is_finite() {
                return u32::MAX;
            }
            match binner.cell_in(n, e, 0.0, rows_f) {
                Some((r, c)) => (r * spec.cols + c) as u32,
                None => u32::MAX,
            }
        })
        .collect()
}

/// Counting sort offsets: cell `k`'s soundings go to `start[k]..start[k + 1]` (keys outside
/// `0..n_cells` are left out).
fn cell_starts(keys: &[u32], n_cells: usize) -> Vec<usize> {
    let mut start = vec![0usize; n_cells + 1];
    for &k in keys {
        if let Some(s) = start.get_mut(k as usize + 1) {
            *s += 1;
        }
    }
    for i in 0..n_cells {
        start[i + 1] += start[i];
    }
    start
}

/// The soundings with a cell key, bucketed by cell at the offsets `start` (input order inside
/// a cell), as f32 coordinates relative to the grid's south-west corner and depths relative to
/// `z_ref`.
fn bucket_by_cell(
    pts: &Soundings,
    frame: &ProjectedFrame,
    spec: &GridSpec,
    keys: &[u32],
    start: &[usize],
    z_ref: f64,
) -> Vec<P> {
    let total = start.last().copied().unwrap_or(0);
    let mut cursor = start.to_vec();
    let mut buf = vec![P::default(); total];
    for (i, &k) in keys.iter().enumerate() {
        let Some(cur) = cursor.get_mut(k as usize) else {
            continue;
        };
        let (x, y) = frame.to_projected(pts.north_m[i], pts.east_m[i]);
        if let Some(slot) = buf.get_mut(*cur) {
            *slot = P {
                x: (x - spec.east0_m) as f32,
                y: (y - spec.north0_m) as f32,
                z: (pts.down_m[i] - z_ref) as f32,
                submap: pts.submap[i],
            };
        }
        *cur += 1;
    }
    buf
}

/// Sort each cell's soundings by submap (stable: keeps input order inside a submap), rows in
/// parallel.
fn sort_cells_by_submap(buf: &mut [P], start: &[usize], spec: &GridSpec) {
    let mut rest: &mut [P] = buf;
    let mut row_slices = Vec::with_capacity(spec.rows);
    for r in 0..spec.rows {
        let len = start[(r + 1) * spec.cols] - start[r * spec.cols];
        let (h, t) = std::mem::take(&mut rest).split_at_mut(len);
        row_slices.push((r, h));
        rest = t;
    }
    row_slices.into_par_iter().for_each(|(r, slice)| {
        let base = start[r * spec.cols];
        for c in 0..spec.cols {
            let (lo, hi) = (
                start[r * spec.cols + c] - base,
                start[r * spec.cols + c + 1] - base,
            );
            if let Some(cell) = slice.get_mut(lo..hi) {
                cell.sort_by_key(|p| p.submap);
            }
        }
    });
}

/// Every cell's value ([`cell_value`]), row-major; rows in parallel, row `r` drawing from
/// ChaCha8 seeded with `seed` on stream `r`.
fn cell_values(
    buf: &[P],
    start: &[usize],
    spec: &GridSpec,
    params: &ConsistencyParams,
    seed: u64,
) -> Vec<f32> {
    (0..spec.rows)
        .into_par_iter()
        .flat_map_iter(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let mut scratch = Scratch::default();
            (0..spec.cols)
                .map(|c| cell_value(buf, start, spec, r, c, params, &mut rng, &mut scratch))
                .collect::<Vec<f32>>()
        })
        .collect()
}

#[derive(Default)]
struct Scratch {
    /// Covering submaps of the cell: (submap, range of its points in the cell).
    covering: Vec<(u32, usize, usize)>,
    /// Neighbourhood points of each covering submap.
    neigh: Vec<Vec<P>>,
    sample: Vec<P>,
}

fn cell_slice<'a>(buf: &'a [P], start: &[usize], spec: &GridSpec, r: isize, c: isize) -> &'a [P] {
    if r < 0 || c < 0 || r as usize >= spec.rows || c as usize >= spec.cols {
        return &[];
    }
    let k = r as usize * spec.cols + c as usize;
    match (start.get(k), start.get(k + 1)) {
        (Some(&lo), Some(&hi)) => buf.get(lo..hi).unwrap_or(&[]),
        _ => &[],
    }
}

/// Points of `submap` in a cell slice sorted by submap.
fn run_of(cell: &[P], submap: u32) -> &[P] {
    let lo = cell.partition_point(|p| p.submap < submap);
    let hi = cell.partition_point(|p| p.submap <= submap);
    cell.get(lo..hi).unwrap_or(&[])
}

#[allow(clippy::too_many_arguments)]
fn cell_value(
    buf: &[P],
    start: &[usize],
    spec: &GridSpec,
    r: usize,
    c: usize,
    params: &ConsistencyParams,
    rng: &mut ChaCha8Rng,
    s: &mut Scratch,
) -> f32 {
    let cell = cell_slice(buf, start, spec, r as isize, c as isize);
    s.covering.clear();
    let mut i = 0;
    while i < cell.len() {
        let id = cell[i].submap;
        let mut j = i;
        while j < cell.len() && cell[j].submap == id {
            j += 1;
        }
        if j - i >= params.min_points {
            s.covering.push((id, i, j));
        }
        i = j;
    }
    if s.covering.len() < 2 {
        return f32::NAN;
    }
    let m = s.covering.len();
    if s.neigh.len() < m {
        s.neigh.resize_with(m, Vec::new);
    }
    for (k, &(id, _, _)) in s.covering.iter().enumerate() {
        let v = &mut s.neigh[k];
        v.clear();
        for dr in -1..=1isize {
            for dc in -1..=1isize {
                let nc = cell_slice(buf, start, spec, r as isize + dr, c as isize + dc);
                v.extend_from_slice(run_of(nc, id));
            }
        }
    }
    let k_samp = params.samples_per_submap;
    let needs_sampling = s.covering.iter().any(|&(_, i, j)| j - i > k_samp);
    let draws = if needs_sampling { params.draws } else { 1 };
    let mut total = 0.0f64;
    for _ in 0..draws {
        let mut worst = 0.0f64;
        for a in 0..m {
            let (_, i, j) = s.covering[a];
            let own = &cell[i..j];
            s.sample.clear();
            if own.len() > k_samp {
                for idx in sample(rng, own.len(), k_samp).iter() {
                    if let Some(p) = own.get(idx) {
                        s.sample.push(*p);
                    }
                }
            } else {
                s.sample.extend_from_slice(own);
            }
            for b in 0..m {
                if b == a {
                    continue;
                }
                let other = &s.neigh[b];
                let mut sum = 0.0f64;
                for p in &s.sample {
                    sum += f64::from(nearest_distance(p, other, params.distance));
                }
                let mean = sum / s.sample.len().max(1) as f64;
                worst = worst.max(mean);
            }
        }
        total += worst;
    }
    (total / draws as f64) as f32
}

#[inline]
fn nearest_distance(p: &P, other: &[P], how: Distance) -> f32 {
    match how {
        Distance::Vertical => {
            let mut best = f32::INFINITY;
            let mut dz = f32::NAN;
            for q in other {
                let h = (q.x - p.x) * (q.x - p.x) + (q.y - p.y) * (q.y - p.y);
                if h < best {
                    best = h;
                    dz = (q.z - p.z).abs();
                }
            }
            dz
        }
        Distance::ThreeD => {
            let mut best = f32::INFINITY;
            for q in other {
                let d = (q.x - p.x) * (q.x - p.x)
                    + (q.y - p.y) * (q.y - p.y)
                    + (q.z - p.z) * (q.z - p.z);
                best = best.min(d);
            }
            best.sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bathy::grid_spec_for;
    use crate::stats::stats;
    use rand::Rng;
    use rand_distr::{Distribution, Normal};

    fn frame() -> ProjectedFrame {
        ProjectedFrame::from_affine("ned", "", [500_000.0, 0.0, 1.0, 3_000_000.0, 1.0, 0.0])
    }

    /// Two submaps sampling the plane z = 20 + 0.1 n − 0.05 e over 2 m × 2 m; `offset` added to
    /// the second, Gaussian `noise` on both.
    fn two_planes(offset: f64, noise: f64, seed: u64) -> Soundings {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let nd = Normal::new(0.0, noise.max(1e-300)).unwrap();
        let mut p = Soundings::default();
        for s in 0..2u32 {
            for _ in 0..40_000 {
                let n: f64 = rng.gen_range(0.0..2.0);
                let e: f64 = rng.gen_range(0.0..2.0);
                let z = 20.0 + 0.1 * n - 0.05 * e + if s == 1 { offset } else { 0.0 };
                let z = if noise > 0.0 {
                    z + nd.sample(&mut rng)
                } else {
                    z
                };
                p.push([n, e, z], 0.01, s + 7);
            }
        }
        p
    }

    #[test]
    fn offset_planes_give_the_offset() {
        let pts = two_planes(0.05, 0.0, 1);
        let f = frame();
        let spec = grid_spec_for(&pts, &f, 0.05).unwrap();
        for how in [Distance::Vertical, Distance::ThreeD] {
            let params = ConsistencyParams {
                distance: how,
                ..ConsistencyParams::default()
            };
            let g = consistency(&pts, &f, &spec, &params, 3).unwrap();
            let st = stats(&g);
            eprintln!("offset 5 cm, {how:?}: {st:?}");
            assert!(st.cells > 1000);
            // Vertical: exactly 5 cm up to the slope × horizontal gap (< 1 mm);
            // 3-D: the perpendicular distance 0.05 cos(slope) ≈ 0.0497 plus the gap.
            assert!((st.median - 0.05).abs() < 1.5e-3, "{how:?} {st:?}");
            assert!(st.p95 < 0.053, "{how:?} {st:?}");
        }
    }

    #[test]
    fn identical_submaps_with_noise_give_the_noise_level() {
        let sigma = 0.01;
        let pts = two_planes(0.0, sigma, 2);
        let f = frame();
        let spec = grid_spec_for(&pts, &f, 0.05).unwrap();
        let g = consistency(&pts, &f, &spec, &ConsistencyParams::default(), 5).unwrap();
        let st = stats(&g);
        eprintln!("noise 1 cm: {st:?}");
        // E|N(0, 2σ²)| = 2σ/√π ≈ 1.13σ per point; the mean of 10 and the max of the two
        // directions bring the cell value to ≈ 1.2–1.3σ.
        assert!(
            st.median > 1.0 * sigma && st.median < 1.45 * sigma,
            "{st:?}"
        );
        // Same seed, same bytes; another seed, a different but statistically equal map.
        let g2 = consistency(&pts, &f, &spec, &ConsistencyParams::default(), 5).unwrap();
        assert_eq!(
            g.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            g2.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let g3 = consistency(&pts, &f, &spec, &ConsistencyParams::default(), 6).unwrap();
        assert_ne!(g.data, g3.data);
        assert!((stats(&g3).median - st.median).abs() < 0.1 * sigma);
    }

    #[test]
    fn single_submap_cells_are_nan_and_min_points_applies() {
        let mut pts = Soundings::default();
        // Submap 0 everywhere in one cell; submap 1 with only 2 points there.
        for i in 0..5 {
            pts.push([0.01 * i as f64, 0.01, 10.0], 0.01, 0);
        }
        pts.push([0.02, 0.02, 10.1], 0.01, 1);
        pts.push([0.03, 0.02, 10.1], 0.01, 1);
        let f = frame();
        let spec = grid_spec_for(&pts, &f, 0.05).unwrap();
        let strict = ConsistencyParams {
            min_points: 3,
            ..ConsistencyParams::default()
        };
        let g = consistency(&pts, &f, &spec, &strict, 1).unwrap();
        assert!(g.data.iter().all(|v| v.is_nan()));
        let g = consistency(
            &pts,
            &f,
            &spec,
            &ConsistencyParams {
                min_points: 2,
                ..ConsistencyParams::default()
            },
            1,
        )
        .unwrap();
        let v: Vec<f32> = g.data.iter().copied().filter(|v| v.is_finite()).collect();
        assert_eq!(v.len(), 1);
        assert!((v[0] - 0.1).abs() < 1e-4, "{v:?}");
    }

    /// Brute-force oracle without spatial hashing or sampling (all points used): scan every
    /// sounding for each cell.
    #[test]
    fn matches_brute_force_without_sampling() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut pts = Soundings::default();
        for _ in 0..3000 {
            let s = rng.gen_range(0..3u32);
            pts.push(
                [
                    rng.gen_range(0.0..0.5),
                    rng.gen_range(0.0..0.4),
                    5.0 + 0.02 * f64::from(s) + rng.gen_range(-0.01..0.01),
                ],
                0.01,
                s,
            );
        }
        let f = frame();
        let spec = grid_spec_for(&pts, &f, 0.1).unwrap();
        let params = ConsistencyParams {
            samples_per_submap: 1_000_000,
            draws: 3,
            min_points: 3,
            distance: Distance::ThreeD,
        };
        let g = consistency(&pts, &f, &spec, &params, 0).unwrap();
        let cell_of = |i: usize| {
            let (x, y) = f.to_projected(pts.north_m[i], pts.east_m[i]);
            spec.index(y, x).map(|k| (k / spec.cols, k % spec.cols))
        };
        let mut checked = 0;
        for r in 0..spec.rows {
            for c in 0..spec.cols {
                let mut worst = f64::NAN;
                for a in 0..3u32 {
                    let own: Vec<usize> = (0..pts.len())
                        .filter(|&i| pts.submap[i] == a && cell_of(i) == Some((r, c)))
                        .collect();
                    if own.len() < 3 {
                        continue;
                    }
                    for b in 0..3u32 {
                        let cover = (0..pts.len())
                            .filter(|&i| pts.submap[i] == b && cell_of(i) == Some((r, c)))
                            .count();
                        if b == a || cover < 3 {
                            continue;
                        }
                        let near: Vec<usize> = (0..pts.len())
                            .filter(|&i| {
                                pts.submap[i] == b
                                    && cell_of(i).is_some_and(|(rr, cc)| {
                                        rr.abs_diff(r) <= 1 && cc.abs_diff(c) <= 1
                                    })
                            })
                            .collect();
                        let mut sum = 0.0;
                        for &i in &own {
                            let d = near
                                .iter()
                                .map(|&j| {
                                    ((pts.north_m[i] - pts.north_m[j]).powi(2)
                                        + (pts.east_m[i] - pts.east_m[j]).powi(2)
                                        + (pts.down_m[i] - pts.down_m[j]).powi(2))
                                    .sqrt()
                                })
                                .fold(f64::INFINITY, f64::min);
                            sum += d;
                        }
                        let mean = sum / own.len() as f64;
                        worst = if worst.is_nan() {
                            mean
                        } else {
                            worst.max(mean)
                        };
                    }
                }
                let got = g.get(r, c).copied().unwrap();
                if worst.is_nan() {
                    assert!(got.is_nan(), "cell {r},{c}");
                } else {
                    assert!(
                        (f64::from(got) - worst).abs() < 1e-5,
                        "cell {r},{c}: {got} {worst}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked >= 10, "{checked}");
    }

    /// 2 rows × 3 columns of 1 m on an identity-like frame (easting = e, northing = n).
    fn unit_spec() -> GridSpec {
        GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 1.0,
            rows: 2,
            cols: 3,
        }
    }

    fn flat_frame() -> ProjectedFrame {
        ProjectedFrame::from_affine("ned", "", [0.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    }

    #[test]
    fn check_params_rejects_zero_counts_and_too_many_cells() {
        let ok = ConsistencyParams::default();
        assert!(check_params(&ok, 100).is_ok());
        for bad in [
            ConsistencyParams { draws: 0, ..ok },
            ConsistencyParams {
                samples_per_submap: 0,
                ..ok
            },
            ConsistencyParams {
                min_points: 0,
                ..ok
            },
        ] {
            let e = check_params(&bad, 100).unwrap_err().to_string();
            assert!(e.contains("must be ≥ 1"), "{e}");
        }
        let e = check_params(&ok, u32::MAX as usize)
            .unwrap_err()
            .to_string();
        assert!(e.contains("too many"), "{e}");
    }

    #[test]
    fn cell_keys_are_row_major_and_reject_outside_and_nan() {
        let spec = unit_spec();
        assert_eq!((spec.rows, spec.cols), (2, 3));
        let mut pts = Soundings::default();
        pts.push([0.5, 0.5, 1.0], 0.01, 0); // row 0, col 0
        pts.push([1.5, 2.5, 1.0], 0.01, 0); // row 1, col 2
        pts.push([0.5, 1.5, f64::NAN], 0.01, 0); // no depth
        pts.push([5.0, 0.5, 1.0], 0.01, 0); // north of the grid
        assert_eq!(
            cell_keys(&pts, &flat_frame(), &spec),
            [0, 5, u32::MAX, u32::MAX]
        );
    }

    #[test]
    fn cell_starts_are_the_exclusive_prefix_sum_of_the_counts() {
        assert_eq!(cell_starts(&[1, 0, 1, u32::MAX, 3], 4), [0, 1, 3, 3, 4]);
        assert_eq!(cell_starts(&[], 2), [0, 0, 0]);
    }

    #[test]
    fn bucket_by_cell_orders_by_cell_and_shifts_to_the_corner() {
        let spec = unit_spec();
        let mut pts = Soundings::default();
        pts.push([1.25, 2.5, 12.0], 0.01, 4); // cell 5
        pts.push([0.5, 0.75, 10.5], 0.01, 3); // cell 0
        pts.push([9.0, 9.0, 10.0], 0.01, 1); // outside
        pts.push([1.5, 2.0, 11.0], 0.01, 2); // cell 5, after the first
        let f = flat_frame();
        let keys = cell_keys(&pts, &f, &spec);
        let start = cell_starts(&keys, spec.len());
        let buf = bucket_by_cell(&pts, &f, &spec, &keys, &start, 10.0);
        let got: Vec<(f32, f32, f32, u32)> =
            buf.iter().map(|p| (p.x, p.y, p.z, p.submap)).collect();
        assert_eq!(
            got,
            [(0.75, 0.5, 0.5, 3), (2.5, 1.25, 2.0, 4), (2.0, 1.5, 1.0, 2)]
        );
    }

    #[test]
    fn sort_cells_by_submap_is_stable_and_stays_inside_each_cell() {
        let spec = unit_spec();
        let p = |z: f32, submap: u32| P {
            x: 0.0,
            y: 0.0,
            z,
            submap,
        };
        // Cell 0: three points, cell 4: two; the others empty.
        let start = [0, 3, 3, 3, 3, 5, 5];
        let mut buf = vec![p(1.0, 2), p(2.0, 1), p(3.0, 2), p(4.0, 0), p(5.0, 9)];
        sort_cells_by_submap(&mut buf, &start, &spec);
        let got: Vec<(f32, u32)> = buf.iter().map(|q| (q.z, q.submap)).collect();
        assert_eq!(got, [(2.0, 1), (1.0, 2), (3.0, 2), (4.0, 0), (5.0, 9)]);
    }

    #[test]
    fn cell_values_give_the_vertical_offset_where_two_submaps_meet() {
        let spec = unit_spec();
        let p = |x: f32, z: f32, submap: u32| P {
            x,
            y: 0.5,
            z,
            submap,
        };
        // Cell 1 (row 0, col 1): submaps 0 and 1, 0.25 m apart vertically; cell 3 one submap.
        let buf = [p(1.5, 0.0, 0), p(1.5, 0.25, 1), p(0.5, 0.0, 0)];
        let start = [0, 0, 2, 2, 3, 3, 3];
        let v = cell_values(&buf, &start, &spec, &ConsistencyParams::default(), 1);
        assert_eq!(v.len(), 6);
        assert_eq!(v[1], 0.25);
        assert!(
            v.iter().enumerate().all(|(k, x)| k == 1 || x.is_nan()),
            "{v:?}"
        );
    }
}
