//! Vehicle occupancy (the dissertation's Fig. 36): how long the ROV spent over each cell near
//! the seabed, so a change map can be read against where the vehicle hovered (thruster wash,
//! skids, tether drag can explain change that no excavation made).
//!
//! Each navigation sample `i` (time `t_i`, horizontal position `p_i` in the grid's projected
//! coordinates, depth `d_i`) stands for the time
//!
//! ```text
//! w_i = ½ (min(t_{i+1} − t_i, g) + min(t_i − t_{i−1}, g)),   g = 2 × median sample interval
//! ```
//!
//! (so a gap in the record is not counted as time over the last seen cell). Its altitude is
//! `a_i = −mean(elevation within r of p_i) − d_i` on the session's own grid; when `a_i ≤ a_max`
//! the vehicle's footprint — a disk of radius `r` — adds `w_i` to every cell whose centre lies
//! within `r` of `p_i + s` on the pair's lattice, where `s` is the session's rigid shift onto
//! the pair frame (zero for `from` and for merged maps). The map is in seconds; the report
//! shows it on a log scale.

use seachange_core::grid::GridSpec;
use seachange_core::navtable::NavTable;
use seachange_grid::ProjectedFrame;

/// A navigation table's samples in the grid's projected coordinates.
pub fn track_of(nav: &NavTable, frame: &ProjectedFrame) -> Vec<TrackPoint> {
    (0..nav.len())
        .map(|i| {
            let (east_m, north_m) = frame.to_projected(nav.north_m[i], nav.east_m[i]);
            TrackPoint {
                time_s: nav.time_s[i],
                north_m,
                east_m,
                down_m: nav.down_m[i],
            }
        })
        .collect()
}

/// One navigation sample in grid coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Time, s.
    pub time_s: f64,
    /// Grid north coordinate (projected northing), m.
    pub north_m: f64,
    /// Grid east coordinate (projected easting), m.
    pub east_m: f64,
    /// Vehicle depth, m (positive down).
    pub down_m: f64,
}

/// The footprint and altitude gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Radius of the vehicle's footprint on the seabed, m.
    pub radius_m: f64,
    /// Largest altitude above the seabed at which time is counted, m.
    pub max_altitude_m: f64,
}

/// Time each sample stands for, s (half the intervals to its neighbours, each capped at twice
/// the median interval).
pub fn sample_weights_s(time_s: &[f64]) -> Vec<f64> {
    let n = time_s.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let gaps = time_s.windows(2).map(|w| w[1] - w[0]).filter(|g| *g > 0.0);
    let cap = 2.0 * seachange_core::robust::median(gaps);
    let cap = if cap.is_finite() { cap } else { 0.0 };
    let gap = |a: f64, b: f64| {
        let g = b - a;
        if g.is_finite() && g > 0.0 {
            g.min(cap)
        } else {
            0.0
        }
    };
    (0..n)
        .map(|i| {
            let next = if i + 1 < n {
                gap(time_s[i], time_s[i + 1])
            } else {
                0.0
            };
            let prev = if i > 0 {
                gap(time_s[i - 1], time_s[i])
            } else {
                0.0
            };
            0.5 * (next + prev)
        })
        .collect()
}

/// The disk of cells of `spec` whose centres lie within `radius_m` of (north, east), as
/// `(row, first column, last column)` runs, one per row it touches.
fn disk_rows(
    spec: &GridSpec,
    north_m: f64,
    east_m: f64,
    radius_m: f64,
) -> impl Iterator<Item = (usize, usize, usize)> {
    let c = spec.cell_m;
    let (fr, fc) = (
        (north_m - spec.north0_m) / c - 0.5,
        (east_m - spec.east0_m) / c - 0.5,
    );
    let k = radius_m / c;
    let (rows, cols) = (spec.rows as f64, spec.cols as f64);
    let r0 = (fr - k).ceil().max(0.0);
    let r1 = (fr + k).floor().min(rows - 1.0);
    let span = if r0 <= r1 && cols > 0.0 {
        r0 as usize..r1 as usize + 1
    } else {
        0..0
    };
    span.filter_map(move |r| {
        let dr = r as f64 - fr;
        let h2 = k * k - dr * dr;
        if h2 < 0.0 {
            return None;
        }
        let h = h2.sqrt();
        let (c0, c1) = ((fc - h).ceil().max(0.0), (fc + h).floor().min(cols - 1.0));
        (c0 <= c1).then_some((r, c0 as usize, c1 as usize))
    })
}

/// Row prefix sums of a raster's finite values and of their count (`cols + 1` per row).
struct RowSums {
    cols: usize,
    sum: Vec<f64>,
    count: Vec<u32>,
}

impl RowSums {
    fn new(spec: &GridSpec, values: &[f32]) -> Self {
        let w = spec.cols + 1;
        let (mut sum, mut count) = (vec![0.0; spec.rows * w], vec![0u32; spec.rows * w]);
        for r in 0..spec.rows {
            for c in 0..spec.cols {
                let v = values[r * spec.cols + c];
                let (s0, n0) = (sum[r * w + c], count[r * w + c]);
                let ok = v.is_finite();
                sum[r * w + c + 1] = s0 + if ok { f64::from(v) } else { 0.0 };
                count[r * w + c + 1] = n0 + u32::from(ok);
            }
        }
        RowSums {
            cols: spec.cols,
            sum,
            count,
        }
    }

    /// Sum and count of the finite values in columns `c0..=c1` of row `r`.
    fn run(&self, r: usize, c0: usize, c1: usize) -> (f64, u32) {
        let w = self.cols + 1;
        (
            self.sum[r * w + c1 + 1] - self.sum[r * w + c0],
            self.count[r * w + c1 + 1] - self.count[r * w + c0],
        )
    }
}

/// Seconds the vehicle spent over each cell of `target` near the seabed. `own` and
/// `elevation_m` are the session's own grid (for the altitude); `shift_ne_m` moves the track
/// onto `target`'s frame. Each sample costs one run per disk row: the seabed mean comes from
/// row prefix sums, the footprint is added as +w/−w at each run's ends and integrated along
/// the rows at the end.
pub fn occupancy_s(
    track: &[TrackPoint],
    own: &GridSpec,
    elevation_m: &[f32],
    target: &GridSpec,
    shift_ne_m: [f64; 2],
    footprint: Footprint,
) -> Vec<f32> {
    let weights = sample_weights_s(&track.iter().map(|p| p.time_s).collect::<Vec<_>>());
    let sums = RowSums::new(own, elevation_m);
    let w = target.cols + 1;
    let mut edges = vec![0f64; target.rows * w];
    for (p, wt) in track.iter().zip(weights) {
        let (mut z, mut n) = (0.0, 0u32);
        for (r, c0, c1) in disk_rows(own, p.north_m, p.east_m, footprint.radius_m) {
            let (s, k) = sums.run(r, c0, c1);
            z += s;
            n += k;
        }
        if n == 0 || wt <= 0.0 {
            continue;
        }
        let altitude_m = -z / f64::from(n) - p.down_m;
        if altitude_m > footprint.max_altitude_m || !altitude_m.is_finite() {
            continue;
        }
        let (north, east) = (p.north_m + shift_ne_m[0], p.east_m + shift_ne_m[1]);
        for (r, c0, c1) in disk_rows(target, north, east, footprint.radius_m) {
            edges[r * w + c0] += wt;
            edges[r * w + c1 + 1] -= wt;
        }
    }
    let mut seconds = vec![0f32; target.len()];
    for r in 0..target.rows {
        let mut acc = 0.0;
        for c in 0..target.cols {
            acc += edges[r * w + c];
            // Cancellation leaves ±1e-12 where the runs end; such cells were never covered.
            seconds[r * target.cols + c] = if acc > 1e-9 { acc as f32 } else { 0.0 };
        }
    }
    seconds
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(rows: usize, cols: usize) -> GridSpec {
        GridSpec::at_origin(rows, cols, 0.1)
    }

    #[test]
    fn weights_sum_to_duration_and_cap_gaps() {
        let t = [0.0, 0.5, 1.0, 1.5, 2.0];
        let w = sample_weights_s(&t);
        assert!((w.iter().sum::<f64>() - 2.0).abs() < 1e-12);
        assert_eq!(w[0], 0.25);
        // A 100-s gap counts as at most twice the median interval.
        let w = sample_weights_s(&[0.0, 0.5, 1.0, 101.0, 101.5, 102.0]);
        assert!((w.iter().sum::<f64>() - (2.0 + 1.0)).abs() < 1e-12, "{w:?}");
        assert!(sample_weights_s(&[3.0]).iter().all(|&v| v == 0.0));
    }

    #[test]
    fn disk_matches_brute_force() {
        let s = spec(40, 30);
        for &(n, e, r) in &[
            (2.0, 1.5, 0.5),
            (0.02, 0.03, 0.3),
            (3.9, 2.9, 1.0),
            (-0.5, 1.0, 0.4),
            (10.0, 10.0, 0.5),
        ] {
            let mut got: Vec<usize> = disk_rows(&s, n, e, r)
                .flat_map(|(row, c0, c1)| (c0..=c1).map(move |c| row * s.cols + c))
                .collect();
            got.sort_unstable();
            let want: Vec<usize> = (0..s.len())
                .filter(|k| {
                    let (row, col) = (k / s.cols, k % s.cols);
                    let (cn, ce) = ((row as f64 + 0.5) * 0.1, (col as f64 + 0.5) * 0.1);
                    (cn - n).powi(2) + (ce - e).powi(2) <= r * r + 1e-12
                })
                .collect();
            assert_eq!(got, want, "({n}, {e}, {r})");
        }
    }

    #[test]
    fn runs_match_brute_force_stamping() {
        // A wandering track over a sloping, partly empty seabed, shifted onto a second lattice.
        let own = spec(60, 50);
        let target = GridSpec {
            north0_m: 0.5,
            east0_m: -0.3,
            ..spec(55, 45)
        };
        let elevation: Vec<f32> = (0..own.len())
            .map(|k| {
                if k % 7 == 3 {
                    f32::NAN
                } else {
                    -100.0 - 0.01 * (k / 50) as f32
                }
            })
            .collect();
        let track: Vec<TrackPoint> = (0..400)
            .map(|i| {
                let t = i as f64 * 0.5;
                TrackPoint {
                    time_s: t + if i > 200 { 30.0 } else { 0.0 },
                    north_m: 3.0 + 1.5 * (0.05 * t).sin(),
                    east_m: 2.5 + 1.2 * (0.031 * t).cos(),
                    down_m: 96.5 + (0.02 * t).sin(),
                }
            })
            .collect();
        let fp = Footprint {
            radius_m: 0.7,
            max_altitude_m: 3.8,
        };
        let shift = [0.2, 0.4];
        let got = occupancy_s(&track, &own, &elevation, &target, shift, fp);
        let centre = |g: &GridSpec, k: usize| {
            (
                g.north0_m + ((k / g.cols) as f64 + 0.5) * g.cell_m,
                g.east0_m + ((k % g.cols) as f64 + 0.5) * g.cell_m,
            )
        };
        let within = |g: &GridSpec, k: usize, n: f64, e: f64| {
            let (cn, ce) = centre(g, k);
            (cn - n).powi(2) + (ce - e).powi(2) <= fp.radius_m * fp.radius_m
        };
        let weights = sample_weights_s(&track.iter().map(|p| p.time_s).collect::<Vec<_>>());
        let mut want = vec![0f64; target.len()];
        for (p, w) in track.iter().zip(weights) {
            let zs: Vec<f64> = (0..own.len())
                .filter(|&k| within(&own, k, p.north_m, p.east_m) && elevation[k].is_finite())
                .map(|k| f64::from(elevation[k]))
                .collect();
            if zs.is_empty() {
                continue;
            }
            let alt = -zs.iter().sum::<f64>() / zs.len() as f64 - p.down_m;
            if alt > fp.max_altitude_m {
                continue;
            }
            for (k, v) in want.iter_mut().enumerate() {
                if within(&target, k, p.north_m + shift[0], p.east_m + shift[1]) {
                    *v += w;
                }
            }
        }
        assert!(want.iter().filter(|&&v| v > 0.0).count() > 500);
        let worst = got
            .iter()
            .zip(&want)
            .map(|(g, w)| (f64::from(*g) - w).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "worst {worst}");
    }

    #[test]
    fn hovering_counts_time_flying_high_does_not() {
        let s = spec(50, 50);
        let elevation = vec![-100.0f32; s.len()];
        let fp = Footprint {
            radius_m: 0.5,
            max_altitude_m: 5.0,
        };
        // 60 s hovering at 3 m altitude over (2.5, 2.5), then 60 s at 8 m over (1, 1).
        let mut track: Vec<TrackPoint> = (0..=120)
            .map(|i| TrackPoint {
                time_s: i as f64 * 0.5,
                north_m: 2.5,
                east_m: 2.5,
                down_m: 97.0,
            })
            .collect();
        track.extend((121..=240).map(|i| TrackPoint {
            time_s: i as f64 * 0.5,
            north_m: 1.0,
            east_m: 1.0,
            down_m: 92.0,
        }));
        let occ = occupancy_s(&track, &s, &elevation, &s, [0.0, 0.0], fp);
        let at = |n: f64, e: f64| occ[(n / 0.1) as usize * s.cols + (e / 0.1) as usize];
        assert!((at(2.5, 2.5) - 60.25).abs() < 0.01, "{}", at(2.5, 2.5));
        assert_eq!(at(1.0, 1.0), 0.0);
        assert_eq!(at(4.5, 4.5), 0.0);
        // The shift moves the footprint.
        let moved = occupancy_s(&track, &s, &elevation, &s, [1.0, -1.0], fp);
        let at = |n: f64, e: f64| moved[(n / 0.1) as usize * s.cols + (e / 0.1) as usize];
        assert!(at(3.5, 1.5) > 60.0 && at(2.5, 2.5) == 0.0);
        // No seabed under the track: nothing counted.
        let none = occupancy_s(&track, &s, &vec![f32::NAN; s.len()], &s, [0.0, 0.0], fp);
        assert!(none.iter().all(|&v| v == 0.0));
    }
}
