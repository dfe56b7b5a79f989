//! The merge of all sessions: session-pair links → anchors → merged navigation.

use crate::anchors::{AnchorInputs, AnchorLink, AnchorSolution, solve_anchors};
use crate::apply::{common_sigma, merged_navigation};
use crate::beacons::BeaconObs;
use crate::output::AnchorMode;
use crate::pair::{PairLink, candidate_pairs, register_pair, register_pair_masked};
use crate::params::MergeParams;
use crate::session_map::SessionMap;
use rayon::prelude::*;
use seachange_core::navtable::NavTable;
use seachange_slam::pose4::Pose4;

/// Prior horizontal σ for a session whose navigation carries none, m.
pub const UNKNOWN_ABSOLUTE_SIGMA_M: f64 = 100.0;

/// Everything the merge produced.
#[derive(Debug, Clone)]
pub struct MergeResult {
    /// Every session pair considered.
    pub links: Vec<PairLink>,
    /// For each entry of `links`, its index in the anchor problem (accepted registrations).
    pub link_index: Vec<Option<usize>>,
    /// The anchors.
    pub solution: AnchorSolution,
    /// Per session: aligned or not.
    pub modes: Vec<AnchorMode>,
    /// Per session: its navigation in the common frame.
    pub navigation: Vec<NavTable>,
    /// The prior σ used per session `[north, east, down, yaw rad]`.
    pub prior_sigma: Vec<[f64; 4]>,
}

/// Prior σ of one session's anchor.
pub fn prior_sigma(nav: &NavTable, p: &MergeParams) -> [f64; 4] {
    let [n, e] = common_sigma(nav).map(|s| {
        if s.is_finite() {
            s
        } else {
            UNKNOWN_ABSOLUTE_SIGMA_M
        }
    });
    [n, e, p.depth_bias_sigma_m, p.heading_sigma_deg.to_radians()]
}

/// Sessions reached from `reference` through active links.
fn connected(n: usize, reference: usize, edges: &[(usize, usize)]) -> Vec<bool> {
    let mut seen = vec![false; n];
    seen[reference] = true;
    let mut changed = true;
    while changed {
        changed = false;
        for &(a, b) in edges {
            if seen[a] != seen[b] {
                seen[a] = true;
                seen[b] = true;
                changed = true;
            }
        }
    }
    seen
}

/// The user's exclusion zones as a test on absolute site-NED (north, east), m.
pub type Exclusion<'a> = &'a (dyn Fn(f64, f64) -> bool + Sync);

/// The cells of `map`'s finest lattice whose centre, moved into the common frame by the
/// session's `anchor` (`session_from_common` about `centre_ned_m`), lies in an exclusion zone.
pub fn excluded_cells(
    map: &SessionMap,
    anchor: &Pose4,
    centre_ned_m: [f64; 3],
    exclude: Exclusion<'_>,
) -> Vec<bool> {
    let f = map.finest();
    let inv = anchor.inverse();
    (0..f.rows * f.cols)
        .map(|i| {
            let (x, y) = f.center(i / f.cols, i % f.cols);
            let q = inv.apply(&[x, y, 0.0]);
            exclude(centre_ned_m[0] + q[0], centre_ned_m[1] + q[1])
        })
        .collect()
}

/// Merge the sessions' maps (`maps[i]` and `navs[i]` of one session, all relative to
/// `centre_ned_m`). With `exclude`, a first merge places the sessions, the zones are then
/// masked on every pair's `b` map through its anchor, and the pairs are registered and the
/// anchors solved again (the zones are drawn on merged maps: in the common frame).
pub fn merge_sessions(
    maps: &[SessionMap],
    beacons: &SharedBeacons,
    navs: &[NavTable],
    reference: usize,
    centre_ned_m: [f64; 3],
    p: &MergeParams,
    exclude: Option<Exclusion<'_>>,
) -> MergeResult {
    let pairs = candidate_pairs(maps, p.search_radius_m);
    let links: Vec<PairLink> = pairs
        .par_iter()
        .map(|&(a, b)| register_pair(maps, a, b, p))
        .collect();
    let first = solve_links(links, beacons, navs, reference, centre_ned_m, p);
    let Some(exclude) = exclude else {
        return first;
    };
    let links: Vec<PairLink> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let user = excluded_cells(&maps[b], &first.solution.anchors[b], centre_ned_m, exclude);
            register_pair_masked(maps, a, b, p, user)
        })
        .collect();
    solve_links(links, beacons, navs, reference, centre_ned_m, p)
}

/// Sessions tied through a beacon both ranged (active factors).
fn beacon_edges(obs: &[BeaconObs], active: &[bool]) -> Vec<(usize, usize)> {
    let kept: Vec<&BeaconObs> = obs
        .iter()
        .zip(active)
        .filter(|(_, a)| **a)
        .map(|(o, _)| o)
        .collect();
    let mut edges = Vec::new();
    for (i, a) in kept.iter().enumerate() {
        for b in &kept[i + 1..] {
            if a.beacon == b.beacon && a.session != b.session {
                edges.push((a.session, b.session));
            }
        }
    }
    edges
}

/// The shared LBL beacons of a merge: the factors and the ids they index.
#[derive(Debug, Clone, Default)]
pub struct SharedBeacons {
    /// One factor per (beacon, session).
    pub obs: Vec<BeaconObs>,
    /// Shared beacon ids.
    pub ids: Vec<String>,
}

/// Anchors from the registered pairs and the shared beacons, and the merged navigation.
fn solve_links(
    links: Vec<PairLink>,
    beacons: &SharedBeacons,
    navs: &[NavTable],
    reference: usize,
    centre_ned_m: [f64; 3],
    p: &MergeParams,
) -> MergeResult {
    let mut link_index = Vec::with_capacity(links.len());
    let mut anchor_links = Vec::new();
    for l in &links {
        if l.registration.accepted() {
            link_index.push(Some(anchor_links.len()));
            anchor_links.push(AnchorLink {
                a: l.a,
                b: l.b,
                a_from_b: l.registration.a_from_b,
                information: l.registration.information,
            });
        } else {
            link_index.push(None);
        }
    }
    let prior: Vec<[f64; 4]> = navs.iter().map(|n| prior_sigma(n, p)).collect();
    let inputs = AnchorInputs {
        prior_sigma: &prior,
        links: &anchor_links,
        beacons: &beacons.obs,
        beacon_count: beacons.ids.len(),
    };
    let solution = solve_anchors(&inputs, p.link_gate_chi2);
    let mut edges: Vec<(usize, usize)> = anchor_links
        .iter()
        .zip(&solution.link_active)
        .filter(|(_, a)| **a)
        .map(|(l, _)| (l.a, l.b))
        .collect();
    edges.extend(beacon_edges(&beacons.obs, &solution.beacon_active));
    let reach = connected(navs.len(), reference, &edges);
    let modes = reach
        .iter()
        .map(|&r| {
            if r {
                AnchorMode::Rigid
            } else {
                AnchorMode::Unaligned
            }
        })
        .collect();
    let navigation = navs
        .iter()
        .enumerate()
        .map(|(i, nav)| {
            merged_navigation(
                nav,
                &solution.anchors[i],
                &solution.covariance[i],
                centre_ned_m,
            )
        })
        .collect();
    MergeResult {
        links,
        link_index,
        solution,
        modes,
        navigation,
        prior_sigma: prior,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exclusion_is_applied_in_the_common_frame() {
        let pts: Vec<[f32; 3]> = (0..100)
            .flat_map(|i| (0..100).map(move |j| [i as f32 * 0.05, j as f32 * 0.05, 0.0]))
            .collect();
        let map = crate::session_map::session_map("s", pts, 0.1, 2).unwrap();
        // The session's frame sits 1 m north of the common frame: its cell at x = 1.55 is
        // common north 0.55 (absolute 10.55 with the centre at 10 m north).
        let anchor = Pose4::translation(1.0, 0.0, 0.0);
        let zone = |n: f64, e: f64| (10.5..10.6).contains(&n) && (0.0..0.1).contains(&e);
        let cells = excluded_cells(&map, &anchor, [10.0, 0.0, 0.0], &zone);
        let f = map.finest();
        let hit: Vec<usize> = (0..cells.len()).filter(|&i| cells[i]).collect();
        assert_eq!(hit, vec![f.cell_index(1.55, 0.05).unwrap()]);
    }

    #[test]
    fn connectivity_follows_links() {
        assert_eq!(
            connected(4, 0, &[(0, 1), (2, 3)]),
            vec![true, true, false, false]
        );
        assert_eq!(connected(3, 2, &[(0, 1), (1, 2)]), vec![true, true, true]);
    }
}
