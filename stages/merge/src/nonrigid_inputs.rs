//! What the non-rigid merge reads of a session's upstream artifacts, and how its solution
//! moves the session's navigation.
//!
//! From `slam`: `submaps.csv` (each submap's ping range and times) and `links.csv` (the
//! accepted intra-session links and their 1-σ); from `navigation`: the dead-reckoning table,
//! whose horizontal variance growth between two submaps' middle pings is the chain variance
//! `Qₖ`. Nothing is recomputed.

use crate::nonrigid::{NonRigid, SessionSubmaps, submap_clouds};
use crate::session_map::SessionMap;
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_core::navtable::NavTable;
use seachange_slam::pose4::Pose4;
use std::path::Path;

/// One session's submaps with their clouds, chain variances and intra-session links.
pub fn session_submaps(
    slam_dir: &Path,
    dr: &NavTable,
    map: &SessionMap,
    ping_of_point: &[u32],
    session: usize,
) -> Result<SessionSubmaps, String> {
    use seachange_core::layout::{slam_links as l, slam_submaps as s};
    let submaps_path = slam_dir.join(s::FILE);
    let rows = read_csv_columns(
        &submaps_path,
        &[
            s::ID,
            s::FIRST_PING,
            s::PINGS,
            s::FIRST_PING_TIME,
            s::LAST_PING_TIME,
        ],
    )?;
    let mut ranges = Vec::with_capacity(rows.len());
    for (k, r) in rows.iter().enumerate() {
        let (id, first, n) = (number(&r[0]), number(&r[1]), number(&r[2]));
        if id != k as f64 || !(first >= 0.0 && n >= 0.0) {
            return Err(format!(
                "{}: row {} has id {} (submaps must be numbered 0, 1, … in order)",
                submaps_path.display(),
                k + 2,
                r[0]
            ));
        }
        let t = 0.5 * (number(&r[3]) + number(&r[4]));
        ranges.push((first as usize, (first + n) as usize, t));
    }
    let submaps = submap_clouds(map, ping_of_point, &ranges, session);
    let var_at = |ping: usize| -> [f64; 2] {
        let i = ping.min(dr.len().saturating_sub(1));
        let s = |v: &[f64]| v.get(i).map_or(f64::NAN, |x| x * x);
        [s(&dr.sigma_north_m), s(&dr.sigma_east_m)]
    };
    let chain_var_m2 = ranges
        .windows(2)
        .map(|w| {
            let (a, b) = (var_at((w[0].0 + w[0].1) / 2), var_at((w[1].0 + w[1].1) / 2));
            std::array::from_fn(|k| {
                let d = b[k] - a[k];
                if d.is_finite() { d.max(1e-6) } else { 1.0 }
            })
        })
        .collect();
    let links = read_csv_columns(
        &slam_dir.join(l::FILE),
        &[l::A, l::B, l::ACCEPTED, l::SIGMA_X_M, l::SIGMA_Y_M],
    )?
    .iter()
    .filter(|r| r[2].trim() == "1")
    .filter_map(|r| {
        let (a, b) = (number(&r[0]), number(&r[1]));
        let ok = |v: f64| v >= 0.0 && (v as usize) < ranges.len();
        (ok(a) && ok(b)).then(|| (a as usize, b as usize, [number(&r[3]), number(&r[4])]))
    })
    .collect();
    Ok(SessionSubmaps {
        submaps,
        chain_var_m2,
        links,
    })
}

/// `δ(t)` of a session: linear between its submaps' middle times, held beyond the ends.
pub fn delta_at(t: f64, times: &[f64], delta: &[[f64; 2]]) -> [f64; 2] {
    let k = times.partition_point(|&x| x <= t);
    match (k.checked_sub(1), times.get(k)) {
        (None, _) => delta.first().copied().unwrap_or([0.0; 2]),
        (Some(i), None) => delta.get(i).copied().unwrap_or([0.0; 2]),
        (Some(i), Some(&t1)) => {
            let t0 = times[i];
            let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            std::array::from_fn(|a| delta[i][a] + w * (delta[i + 1][a] - delta[i][a]))
        }
    }
}

/// A session's single-session navigation with its submaps' corrections applied (still in the
/// session's frame), and its corrected anchor and anchor covariance.
pub fn corrected(
    nav: &NavTable,
    session: usize,
    sub: &SessionSubmaps,
    first_global: usize,
    nr: &NonRigid,
    anchor: &Pose4,
    anchor_cov: &nalgebra::Matrix4<f64>,
) -> (NavTable, Pose4, nalgebra::Matrix4<f64>) {
    let times: Vec<f64> = sub.submaps.iter().map(|c| c.t_mid_s).collect();
    let delta = &nr.delta_m[first_global..first_global + sub.submaps.len()];
    let mut out = nav.clone();
    for i in 0..out.len() {
        let d = delta_at(out.time_s[i], &times, delta);
        out.north_m[i] += d[0];
        out.east_m[i] += d[1];
    }
    let a = nr.anchor_delta[session];
    let moved = Pose4 {
        x_m: anchor.x_m + a[0],
        y_m: anchor.y_m + a[1],
        yaw_rad: anchor.yaw_rad + a[2],
        ..*anchor
    };
    let mut cov = *anchor_cov;
    let c3 = nr.anchor_cov[session];
    for (i, ii) in [0usize, 1, 3].iter().enumerate() {
        for (j, jj) in [0usize, 1, 3].iter().enumerate() {
            cov[(*ii, *jj)] = c3[(i, j)];
        }
        cov[(*ii, 2)] = 0.0;
        cov[(2, *ii)] = 0.0;
    }
    (out, moved, cov)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_is_linear_between_submaps_and_held_outside() {
        let t = [10.0, 20.0];
        let d = [[0.0, 1.0], [1.0, 3.0]];
        assert_eq!(delta_at(5.0, &t, &d), [0.0, 1.0]);
        assert_eq!(delta_at(15.0, &t, &d), [0.5, 2.0]);
        assert_eq!(delta_at(25.0, &t, &d), [1.0, 3.0]);
    }
}
