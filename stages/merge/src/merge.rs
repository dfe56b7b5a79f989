//! The merge of all sessions: session-pair links → anchors → merged navigation.

use crate::anchors::{AnchorLink, AnchorSolution, solve_anchors};
use crate::apply::{common_sigma, merged_navigation};
use crate::output::AnchorMode;
use crate::pair::{PairLink, candidate_pairs, register_pair};
use crate::params::MergeParams;
use crate::session_map::SessionMap;
use rayon::prelude::*;
use seachange_core::navtable::NavTable;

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

/// Merge the sessions' maps (`maps[i]` and `navs[i]` of one session, all relative to
/// `centre_ned_m`).
pub fn merge_sessions(
    maps: &[SessionMap],
    navs: &[NavTable],
    reference: usize,
    centre_ned_m: [f64; 3],
    p: &MergeParams,
) -> MergeResult {
    let pairs = candidate_pairs(maps, p.search_radius_m);
    let links: Vec<PairLink> = pairs
        .par_iter()
        .map(|&(a, b)| register_pair(maps, a, b, p))
        .collect();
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
    let solution = solve_anchors(&prior, &anchor_links, p.link_gate_chi2);
    let edges: Vec<(usize, usize)> = anchor_links
        .iter()
        .zip(&solution.link_active)
        .filter(|(_, a)| **a)
        .map(|(l, _)| (l.a, l.b))
        .collect();
    let reach = connected(maps.len(), reference, &edges);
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
    fn connectivity_follows_links() {
        assert_eq!(
            connected(4, 0, &[(0, 1), (2, 3)]),
            vec![true, true, false, false]
        );
        assert_eq!(connected(3, 2, &[(0, 1), (1, 2)]), vec![true, true, true]);
    }
}
