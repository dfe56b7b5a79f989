//! The CSV outputs of the merge: `merge/anchors.csv`, `merge/links.csv`, `merge/beacons.csv`
//! and `merge/submap_links.csv`.
//!
//! Anchors are `session_from_common` (see [`crate::anchors`]): `north_m`, `east_m` the
//! session's horizontal offset from the common frame, `down_m` its depth bias (+ = the
//! session reads deeper), `heading_deg` its map's heading error, each with its 1-σ. Links are
//! `a_from_b` between the two sessions' maps (both relative to the site centre, NED axes).

use crate::anchors::AnchorSolution;
use crate::pair::PairLink;
use seachange_core::CoreError;
use seachange_core::atomic::write_atomic_with;
use seachange_core::layout::{merge_anchors, merge_beacons, merge_links, merge_submap_links};
use std::io::Write;
use std::path::Path;

/// How a session is placed in the common frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnchorMode {
    /// Registered (through accepted links) to the reference session's map.
    Rigid,
    /// Rigidly registered, then moved with its submaps by the non-rigid joint solve.
    Anchored,
    /// No accepted link reaches it: its anchor is its own absolute prior only.
    Unaligned,
}

impl AnchorMode {
    /// As written in anchors.csv.
    pub fn as_str(&self) -> &'static str {
        match self {
            AnchorMode::Rigid => "rigid",
            AnchorMode::Anchored => "anchored",
            AnchorMode::Unaligned => "unaligned",
        }
    }
}

/// Write beacons.csv: one row per (shared beacon, session that ranged it) — the beacon's
/// solved position in the common frame (absolute site NED), the factor's residual
/// `θₛ(p) − bₛ` and χ², and whether the gate kept it (`accepted` | `rejected_gate`).
pub fn write_beacons(
    path: &Path,
    names: &[String],
    beacons: &crate::merge::SharedBeacons,
    s: &AnchorSolution,
    centre_ned_m: [f64; 3],
) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", merge_beacons::HEADER)?;
        let mut rows: Vec<usize> = (0..beacons.obs.len()).collect();
        rows.sort_by_key(|&i| (beacons.obs[i].beacon, beacons.obs[i].session));
        for i in rows {
            let o = &beacons.obs[i];
            let p = s.beacons_m.get(o.beacon).copied().unwrap_or([f64::NAN; 3]);
            let e = s.beacon_residual_m.get(i).copied().unwrap_or([f64::NAN; 3]);
            let active = s.beacon_active.get(i).copied().unwrap_or(false);
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{}",
                beacons.ids[o.beacon],
                names[o.session],
                if active { "accepted" } else { "rejected_gate" },
                centre_ned_m[0] + p[0],
                centre_ned_m[1] + p[1],
                centre_ned_m[2] + p[2],
                e[0],
                e[1],
                e[2],
                s.beacon_chi2.get(i).copied().unwrap_or(f64::NAN)
            )?;
        }
        Ok(())
    })
}

/// Write submap_links.csv: every accepted inter-session submap registration, whether the
/// joint solve kept it (`accepted`) or its χ² gate rejected it (`rejected_gate`), and its
/// overlap (bounds in site NED: the common frame plus `centre`).
pub fn write_submap_links(
    path: &Path,
    names: &[String],
    owner: &[(usize, usize)],
    links: &[crate::nonrigid::InterLink],
    centre: [f64; 3],
) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", merge_submap_links::HEADER)?;
        for l in links {
            let (sa, ka) = owner[l.a];
            let (sb, kb) = owner[l.b];
            let status = if l.active {
                "accepted"
            } else {
                "rejected_gate"
            };
            let o = &l.overlap;
            let b = [
                o.bounds_m[0] + centre[0],
                o.bounds_m[1] + centre[1],
                o.bounds_m[2] + centre[0],
                o.bounds_m[3] + centre[1],
            ];
            writeln!(
                w,
                "{},{},{},{},{status},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                names[sa],
                ka,
                names[sb],
                kb,
                l.m[0],
                l.m[1],
                l.info[(0, 0)],
                l.info[(0, 1)],
                l.info[(1, 1)],
                l.residual_m[0],
                l.residual_m[1],
                l.chi2,
                o.cells,
                o.masked,
                b[0],
                b[1],
                b[2],
                b[3]
            )?;
        }
        Ok(())
    })
}

/// What links.csv says of a link.
pub fn link_status(link: &PairLink, active: bool) -> &'static str {
    match (link.registration.accepted(), active) {
        (true, true) => "accepted",
        (true, false) => "rejected_gate",
        (false, _) => "rejected_registration",
    }
}

/// Write anchors.csv.
pub fn write_anchors(
    path: &Path,
    names: &[String],
    modes: &[AnchorMode],
    sol: &AnchorSolution,
) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", merge_anchors::HEADER)?;
        for (i, name) in names.iter().enumerate() {
            let a = &sol.anchors[i];
            let c = &sol.covariance[i];
            writeln!(
                w,
                "{name},{},{},{},{},{},{},{},{},{}",
                modes[i].as_str(),
                a.x_m,
                a.y_m,
                a.z_m,
                a.yaw_rad.to_degrees(),
                c[(0, 0)].sqrt(),
                c[(1, 1)].sqrt(),
                c[(2, 2)].sqrt(),
                c[(3, 3)].sqrt().to_degrees()
            )?;
        }
        Ok(())
    })
}

/// Write links.csv.
pub fn write_links(
    path: &Path,
    names: &[String],
    links: &[PairLink],
    sol: &AnchorSolution,
    link_index: &[Option<usize>],
    cell_m: f64,
) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", merge_links::HEADER)?;
        for (k, l) in links.iter().enumerate() {
            let r = &l.registration;
            let (active, chi2) = match link_index[k] {
                Some(j) => (sol.link_active[j], sol.link_chi2[j]),
                None => (false, f64::NAN),
            };
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                names[l.a],
                names[l.b],
                link_status(l, active),
                r.reason.as_str(),
                l.rounds,
                l.mask_stable,
                r.a_from_b.x_m,
                r.a_from_b.y_m,
                r.a_from_b.z_m,
                r.a_from_b.yaw_rad.to_degrees(),
                r.sigma[0],
                r.sigma[1],
                r.sigma[2],
                r.sigma[3].to_degrees(),
                r.overlap_cells,
                l.compared_cells,
                l.masked_cells(),
                l.masked_cells() as f64 * cell_m * cell_m,
                r.residual_rms_m,
                l.residual_sigma_m,
                r.distinctiveness,
                chi2,
                l.user_masked_cells()
            )?;
        }
        Ok(())
    })
}
