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

/// The NED extent `[min_n, min_e, max_n, max_e]` of a navigation table (None when empty or
/// not finite).
pub fn extent_of(nav: &NavTable) -> Option<[f64; 4]> {
    let lo_hi = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            })
    };
    let (n, e) = (lo_hi(&nav.north_m), lo_hi(&nav.east_m));
    let ext = [n.0, e.0, n.1, e.1];
    ext.iter().all(|v| v.is_finite()).then_some(ext)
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

/// Cells of `spec` whose centres lie within `radius_m` of (north, east), as flat indices.
fn disk(spec: &GridSpec, north_m: f64, east_m: f64, radius_m: f64) -> impl Iterator<Item = usize> {
    let c = spec.cell_m;
    let (fr, fc) = (
        (north_m - spec.north0_m) / c - 0.5,
        (east_m - spec.east0_m) / c - 0.5,
    );
    let k = radius_m / c;
    let clamp = |v: f64, n: usize| v.max(0.0).min(n as f64 - 1.0) as usize;
    let inside =
        fr + k >= 0.0 && fc + k >= 0.0 && fr - k < spec.rows as f64 && fc - k < spec.cols as f64;
    let (r0, r1) = (
        clamp((fr - k).ceil(), spec.rows),
        clamp((fr + k).floor(), spec.rows),
    );
    let (c0, c1) = (
        clamp((fc - k).ceil(), spec.cols),
        clamp((fc + k).floor(), spec.cols),
    );
    let cols = spec.cols;
    let rows = if inside && spec.rows > 0 && cols > 0 {
        r0..r1 + 1
    } else {
        0..0
    };
    rows.flat_map(move |r| {
        (c0..=c1).filter_map(move |col| {
            let (dr, dc) = (r as f64 - fr, col as f64 - fc);
            (dr * dr + dc * dc <= k * k).then_some(r * cols + col)
        })
    })
}

/// Mean finite elevation within the footprint, m (None when the grid has no data there).
fn seabed_elevation_m(
    spec: &GridSpec,
    elevation_m: &[f32],
    p: &TrackPoint,
    radius_m: f64,
) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for k in disk(spec, p.north_m, p.east_m, radius_m) {
        let z = elevation_m[k];
        if z.is_finite() {
            sum += f64::from(z);
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Seconds the vehicle spent over each cell of `target` near the seabed. `own` and
/// `elevation_m` are the session's own grid (for the altitude); `shift_ne_m` moves the track
/// onto `target`'s frame.
pub fn occupancy_s(
    track: &[TrackPoint],
    own: &GridSpec,
    elevation_m: &[f32],
    target: &GridSpec,
    shift_ne_m: [f64; 2],
    footprint: Footprint,
) -> Vec<f32> {
    let weights = sample_weights_s(&track.iter().map(|p| p.time_s).collect::<Vec<_>>());
    let mut seconds = vec![0f64; target.len()];
    for (p, w) in track.iter().zip(weights) {
        let Some(z) = seabed_elevation_m(own, elevation_m, p, footprint.radius_m) else {
            continue;
        };
        let altitude_m = -z - p.down_m;
        let near_seabed = altitude_m <= footprint.max_altitude_m;
        if !near_seabed || w <= 0.0 {
            continue;
        }
        let (n, e) = (p.north_m + shift_ne_m[0], p.east_m + shift_ne_m[1]);
        for k in disk(target, n, e, footprint.radius_m) {
            seconds[k] += w;
        }
    }
    seconds.into_iter().map(|s| s as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(rows: usize, cols: usize) -> GridSpec {
        GridSpec {
            north0_m: 0.0,
            east0_m: 0.0,
            cell_m: 0.1,
            rows,
            cols,
        }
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
            let mut got: Vec<usize> = disk(&s, n, e, r).collect();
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
