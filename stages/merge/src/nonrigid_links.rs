//! The non-rigid solve's inter-session links ([`crate::nonrigid`]): every submap in the
//! common frame under its session's rigid anchor, candidate pairs between sessions by centroid
//! distance, and their terrain registrations with the change mask left out.

use crate::link_information::{gate_for, horizontal_information};
use crate::link_overlap::{occupied_cells, overlap};
use crate::nonrigid::{
    InterLink, LINK_DISTANCE_M, LINK_MIN_SIGMA_M, LINK_SEARCH_RADIUS_M, LINKS_PER_SUBMAP,
    SessionSubmaps, SubmapCloud,
};
use rayon::prelude::*;
use seachange_slam::heightfield::HeightField;
use seachange_slam::pose4::Pose4;
use seachange_slam::registration::{Prior, RegistrationParams, Surface, register};
use std::collections::BTreeMap;

/// The common-frame points of a submap under `anchor` (about the centre).
fn common_points(c: &SubmapCloud, anchor: &Pose4) -> Vec<[f32; 3]> {
    let inv = anchor.inverse();
    c.points
        .iter()
        .map(|p| {
            let q = inv.apply(&[f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
            [q[0] as f32, q[1] as f32, q[2] as f32]
        })
        .collect()
}

fn centroid(points: &[[f32; 3]]) -> Option<[f64; 2]> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + f64::from(p[0]), a.1 + f64::from(p[1]))
    });
    Some([sx / n, sy / n])
}

/// A registrable surface of common-frame points, changed ground (`masked`, about the centre)
/// left out.
fn surface(points: &[[f32; 3]], masked: &(dyn Fn(f64, f64) -> bool + Sync)) -> Option<Surface> {
    let kept: Vec<[f32; 3]> = points
        .iter()
        .filter(|p| !masked(f64::from(p[0]), f64::from(p[1])))
        .copied()
        .collect();
    let f = HeightField::from_points(kept.iter(), 0.1)?;
    Some(Surface::from_finest(f, 3))
}

/// Candidate inter-session pairs between submaps of different sessions whose common cells of
/// `cells` ([`crate::link_overlap::occupied_cells`]) pass the registration's own overlap test
/// (`params`, [`RegistrationParams::overlap_enough`] on the smaller submap), centroids within
/// [`LINK_DISTANCE_M`]: a pair is kept when it is among the [`LINKS_PER_SUBMAP`] most
/// overlapping partners in the other session of either of its submaps (so short submaps
/// of one session under a long one of another are linked too). `(earlier, later)`, sorted.
fn candidates(
    centroids: &[Option<[f64; 2]>],
    session_of: &[usize],
    cells: &[Vec<(i32, i32)>],
    params: &RegistrationParams,
) -> Vec<(usize, usize)> {
    let none = |_: f64, _: f64| false;
    let enough = |a: usize, b: usize, common: u32| {
        let smaller = cells[a].len().min(cells[b].len()).max(1);
        params.overlap_enough(common as usize, f64::from(common) / smaller as f64)
    };
    // Every passing pair (a earlier, b later) with its common cells.
    let mut all: Vec<(usize, usize, u32)> = Vec::new();
    for b in 0..centroids.len() {
        let Some(cb) = centroids[b] else { continue };
        for a in (0..centroids.len()).filter(|&a| session_of[a] < session_of[b]) {
            let Some(ca) = centroids[a] else { continue };
            if (ca[0] - cb[0]).hypot(ca[1] - cb[1]) > LINK_DISTANCE_M {
                continue;
            }
            let common = overlap(&cells[a], &cells[b], &none).cells;
            if enough(a, b, common) {
                all.push((a, b, common));
            }
        }
    }
    // Each submap's partners per other session, most overlap first.
    let mut partners: BTreeMap<(usize, usize), Vec<(u32, usize)>> = BTreeMap::new();
    for &(a, b, common) in &all {
        partners
            .entry((a, session_of[b]))
            .or_default()
            .push((common, b));
        partners
            .entry((b, session_of[a]))
            .or_default()
            .push((common, a));
    }
    let mut keep = std::collections::BTreeSet::new();
    for ((k, _), mut list) in partners {
        list.sort_by(|x, y| y.0.cmp(&x.0).then(x.1.cmp(&y.1)));
        for &(_, other) in list.iter().take(LINKS_PER_SUBMAP) {
            let pair = if session_of[k] < session_of[other] {
                (k, other)
            } else {
                (other, k)
            };
            keep.insert(pair);
        }
    }
    keep.into_iter().collect()
}

/// Register every candidate pair in the common frame under the rigid anchors; also returns
/// every submap's common-frame centroid (global order; `[0, 0]` for an empty submap), which
/// the joint solve linearises the anchors' yaw about.
pub fn inter_links(
    sessions: &[SessionSubmaps],
    anchors: &[Pose4],
    masked: &(dyn Fn(f64, f64) -> bool + Sync),
) -> (Vec<InterLink>, Vec<[f64; 2]>) {
    let flat: Vec<&SubmapCloud> = sessions.iter().flat_map(|s| s.submaps.iter()).collect();
    let common: Vec<Vec<[f32; 3]>> = flat
        .par_iter()
        .map(|c| common_points(c, &anchors[c.session]))
        .collect();
    let centroids: Vec<Option<[f64; 2]>> = common.iter().map(|p| centroid(p)).collect();
    let session_of: Vec<usize> = flat.iter().map(|c| c.session).collect();
    // The finest-level ambiguity search needs to look no farther than the search window:
    // a second minimum beyond it cannot be chosen.
    let params = RegistrationParams {
        search_radius_m: LINK_SEARCH_RADIUS_M,
        fine_ambiguity_radius_m: LINK_SEARCH_RADIUS_M,
        min_sigma_m: LINK_MIN_SIGMA_M,
        estimate_yaw: false,
        ..RegistrationParams::default()
    };
    let cells: Vec<Vec<(i32, i32)>> = common.par_iter().map(|p| occupied_cells(p)).collect();
    let pairs = candidates(&centroids, &session_of, &cells, &params);
    let surfaces: Vec<Option<Surface>> = common.par_iter().map(|p| surface(p, masked)).collect();
    let links = pairs
        .par_iter()
        .filter_map(|&(a, b)| {
            let (sa, sb) = (surfaces[a].as_ref()?, surfaces[b].as_ref()?);
            let prior = Prior {
                a_from_b: Pose4::default(),
                gate: None,
            };
            let r = register(sa, sb, &prior, &params);
            if !r.accepted() {
                return None;
            }
            let info = horizontal_information(&r.information)?;
            Some(InterLink {
                gate_chi2: gate_for(&info),
                a,
                b,
                m: [r.a_from_b.x_m, r.a_from_b.y_m],
                info,
                residual_m: [f64::NAN; 2],
                chi2: f64::NAN,
                active: true,
                overlap: overlap(&cells[a], &cells[b], masked),
            })
        })
        .collect();
    let centroids = centroids
        .into_iter()
        .map(|c| c.unwrap_or([0.0; 2]))
        .collect();
    (links, centroids)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cells of rows r0..r1, columns c0..c1, sorted.
    fn block(r: [i32; 2], c: [i32; 2]) -> Vec<(i32, i32)> {
        (r[0]..r[1])
            .flat_map(|i| (c[0]..c[1]).map(move |j| (i, j)))
            .collect()
    }

    #[test]
    fn candidates_are_each_submap_s_most_overlapping_partners() {
        // Submap 0 (session 1) covers rows 0..40 × cols 0..40 (1 600 cells); session 0's
        // submaps 1–5 overlap it by 600, 800, 150 (below 200 cells), 720 and 560 cells, and
        // one (6) overlaps it by 1 600 cells with its centroid beyond LINK_DISTANCE_M; 7 is of
        // session 1 (the same overlaps; no link within a session). Submap 0's three best are
        // 2, 4 and 1; 5 (560 cells, fourth for 0) is kept too, since 0 and 7 are its own
        // best partners in session 1.
        let cells = vec![
            block([0, 40], [0, 40]),
            block([0, 15], [0, 40]),
            block([0, 20], [0, 40]),
            block([30, 50], [0, 15]),
            block([0, 40], [0, 18]),
            block([26, 40], [0, 40]),
            block([0, 40], [0, 40]),
            block([0, 40], [0, 40]),
        ];
        let at = |n: f64| Some([n, 0.0]);
        let centroids = vec![
            at(0.0),
            at(1.0),
            at(1.0),
            at(2.0),
            at(0.5),
            at(3.0),
            at(LINK_DISTANCE_M + 0.5),
            at(0.0),
        ];
        let session_of = [1, 0, 0, 0, 0, 0, 0, 1];
        let params = RegistrationParams {
            min_overlap_cells: 200,
            min_overlap_fraction: 0.25,
            ..RegistrationParams::default()
        };
        let got = candidates(&centroids, &session_of, &cells, &params);
        let want = vec![
            (1, 0),
            (1, 7),
            (2, 0),
            (2, 7),
            (4, 0),
            (4, 7),
            (5, 0),
            (5, 7),
        ];
        assert_eq!(got, want);
    }
}
