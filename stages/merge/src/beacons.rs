//! LBL beacons shared between sessions: one variable in the merged problem.
//!
//! A beacon (same `id` in several sessions' `session.toml`) sits where it sits whatever
//! session ranged it. Session `s`'s slam solve places it at `bₛ` in the session's frame
//! (`beacons.csv`), with a covariance *relative to the session's own map* `Σₛ` (the ranges'
//! information about the beacon given the solved track; slam's `beacon_relative`). Its
//! marginal, metres wide from the given position and the session's USBL bias, is not used: the
//! sessions' absolute errors are what the anchors estimate.
//!
//! The merged problem gets one unknown `p_k` per shared beacon (common frame, about the site
//! centre) and, for every session that ranged it, the factor `θₛ(p_k) − bₛ ~ N(0, Σₛ)`
//! (`θₛ` = `session_from_common`). Two sessions that ranged two beacons are tied in
//! translation, depth bias and heading without any terrain in common; one shared beacon ties
//! translation and depth bias. A beacon seen by one session only carries nothing here and is
//! left out.

use nalgebra::Matrix3;
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_core::layout::slam_beacons as b;
use std::collections::BTreeMap;
use std::path::Path;

/// One session's estimate of one beacon.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionBeacon {
    /// Session index.
    pub session: usize,
    /// Beacon id (session.toml).
    pub id: String,
    /// Position in the session's frame, relative to the site centre (NED), m.
    pub position_m: [f64; 3],
    /// Covariance relative to the session's map, m².
    pub covariance_m2: Matrix3<f64>,
}

/// A shared beacon's factor in the anchor problem.
#[derive(Debug, Clone, PartialEq)]
pub struct BeaconObs {
    /// Session index.
    pub session: usize,
    /// Index of the beacon among the shared ones.
    pub beacon: usize,
    /// Position in the session's frame about the centre, m.
    pub position_m: [f64; 3],
    /// Information `Σₛ⁻¹`.
    pub information: Matrix3<f64>,
}

/// The columns of slam's beacons.csv the merge reads.
const COLUMNS: [&str; 10] = [
    b::ID,
    b::NORTH_M,
    b::EAST_M,
    b::DOWN_M,
    b::RELATIVE_COV_NN_M2,
    b::RELATIVE_COV_NE_M2,
    b::RELATIVE_COV_ND_M2,
    b::RELATIVE_COV_EE_M2,
    b::RELATIVE_COV_ED_M2,
    b::RELATIVE_COV_DD_M2,
];

/// The beacons of session `session` from its slam `beacons.csv` (absent file: none), about
/// `centre_ned_m`. Rows without a finite position and positive-definite relative covariance
/// are skipped (the ranges did not observe the beacon in 3-D).
pub fn read_session_beacons(
    path: &Path,
    session: usize,
    centre_ned_m: [f64; 3],
) -> Result<Vec<SessionBeacon>, String> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let rows = read_csv_columns(path, &COLUMNS)?;
    let mut out = Vec::new();
    for r in rows {
        let v: Vec<f64> = r[1..].iter().map(|c| number(c)).collect();
        let c = Matrix3::new(v[3], v[4], v[5], v[4], v[6], v[7], v[5], v[7], v[8]);
        let p = [v[0], v[1], v[2]];
        if !p.iter().all(|x| x.is_finite()) || c.cholesky().is_none() {
            continue;
        }
        out.push(SessionBeacon {
            session,
            id: r[0].trim().to_string(),
            position_m: std::array::from_fn(|k| p[k] - centre_ned_m[k]),
            covariance_m2: c,
        });
    }
    Ok(out)
}

/// The factors of the beacons ranged by two or more sessions, and the shared ids in order
/// (sorted; `BeaconObs::beacon` indexes them).
pub fn shared(all: &[SessionBeacon]) -> (Vec<BeaconObs>, Vec<String>) {
    let mut sessions: BTreeMap<&str, Vec<&SessionBeacon>> = BTreeMap::new();
    for b in all {
        sessions.entry(b.id.as_str()).or_default().push(b);
    }
    let mut ids = Vec::new();
    let mut obs = Vec::new();
    for (id, list) in sessions {
        let mut distinct: Vec<usize> = list.iter().map(|b| b.session).collect();
        distinct.sort_unstable();
        distinct.dedup();
        if distinct.len() < 2 {
            continue;
        }
        for b in list {
            if let Some(info) = b.covariance_m2.try_inverse() {
                obs.push(BeaconObs {
                    session: b.session,
                    beacon: ids.len(),
                    position_m: b.position_m,
                    information: 0.5 * (info + info.transpose()),
                });
            }
        }
        ids.push(id.to_string());
    }
    (obs, ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_keeps_only_shared_beacons() {
        let dir = std::env::temp_dir().join(format!("merge-beacons-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let header = "id,given_north_m,given_east_m,given_down_m,north_m,east_m,down_m,sigma_north_m,sigma_east_m,sigma_down_m,ranges,relative_cov_nn_m2,relative_cov_ne_m2,relative_cov_nd_m2,relative_cov_ee_m2,relative_cov_ed_m2,relative_cov_dd_m2";
        let a = dir.join("a.csv");
        let b = dir.join("b.csv");
        std::fs::write(
            &a,
            format!(
                "{header}\nA,0,0,0,11,2,50,1,1,1,10,1e-4,0,0,1e-4,0,4e-4\nB,0,0,0,1,1,1,1,1,1,10,NaN,NaN,NaN,NaN,NaN,NaN\nC,0,0,0,5,5,50,1,1,1,3,1e-4,0,0,1e-4,0,1e-4\n"
            ),
        )
        .unwrap();
        std::fs::write(
            &b,
            format!("{header}\nA,0,0,0,10,3,50,1,1,1,10,1e-4,0,0,1e-4,0,4e-4\n"),
        )
        .unwrap();
        let mut all = read_session_beacons(&a, 0, [10.0, 0.0, 0.0]).unwrap();
        assert_eq!(all.len(), 2, "B has no relative covariance");
        assert_eq!(all[0].position_m, [1.0, 2.0, 50.0]);
        all.extend(read_session_beacons(&b, 1, [10.0, 0.0, 0.0]).unwrap());
        all.extend(read_session_beacons(&dir.join("missing.csv"), 2, [0.0; 3]).unwrap());
        let (obs, ids) = shared(&all);
        assert_eq!(ids, vec!["A".to_string()]);
        assert_eq!(obs.len(), 2);
        assert!((obs[0].information[(2, 2)] - 2500.0).abs() < 1e-6);
        std::fs::remove_dir_all(&dir).ok();
    }
}
