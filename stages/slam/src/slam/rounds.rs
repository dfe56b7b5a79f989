//! The rounds of a SLAM pass: candidate pairs under the current estimate, registration of
//! the new (or moved, retryable) pairs, and a solve whenever the accepted link set changes.

use super::problem::{LinkChi2, Problem, Solved, Unfinished};
use super::{
    Link, SlamError, SlamParams, dr_relative_cov, internal_growth_covariance, internal_growth_m2,
    world_from_level,
};
use crate::link_truth::beyond_3sigma_d2;
use crate::misalignment;
use crate::pairs::{self, Candidate};
use crate::pose4::Pose4;
use crate::registration::{self, LinkReason, Prior, RegistrationParams};
use crate::submaps::Submap;
use nalgebra::SMatrix;
use rayon::prelude::*;
use seachange_core::chi2::gate_rejections;
use seachange_core::state;
use seachange_nav::NavSolution;
use std::collections::{BTreeMap, BTreeSet};

/// Every registration of a pass, by submap pair, with the initial `a_from_b` it started from.
pub(super) type LinkCache = BTreeMap<(usize, usize), (Pose4, Link)>;

/// What every round's registrations share.
pub(super) struct Registrar<'a> {
    pub(super) params: &'a SlamParams,
    pub(super) dr: &'a NavSolution,
    pub(super) maps: &'a [Submap],
    /// The submaps' DR origin states.
    pub(super) dr_origins: Vec<[f64; 12]>,
    /// The links' registration parameters.
    pub(super) registration: RegistrationParams,
    /// 1-σ of an unmodelled DVL yaw misalignment (the heading sensor's σ), rad.
    pub(super) alignment_sigma_rad: f64,
    pub(super) with_yaw: bool,
}

impl Registrar<'_> {
    /// The DR covariance at submap `k`'s origin.
    fn cov_at(&self, k: usize) -> Option<SMatrix<f64, 12, 12>> {
        self.dr.covariance.get(self.maps[k].first_ping).copied()
    }

    /// Register, solve, repeat (at most `max_rounds`) until the accepted link set no longer
    /// changes. Returns every registration, the last solve (if any) and the rounds run.
    pub(super) fn rounds(
        &self,
        prob: &Problem<'_>,
    ) -> Result<(LinkCache, Option<Solved>, usize), SlamError> {
        let prints = pairs::footprints(self.maps);
        let rel_sigma = |a: usize, b: usize| match (self.cov_at(a), self.cov_at(b)) {
            (Some(pa), Some(pb)) => {
                let c = dr_relative_cov(&pa, &pb);
                (c[(0, 0)] + c[(1, 1)]).sqrt()
            }
            _ => f64::INFINITY,
        };
        let mut est = self.dr_origins.clone();
        let mut cache: LinkCache = BTreeMap::new();
        let mut accepted_prev: Option<BTreeSet<(usize, usize)>> = None;
        let mut solved: Option<Unfinished> = None;
        let mut rounds = 0;
        for round in 0..self.params.max_rounds.max(1) {
            rounds = round + 1;
            let w: Vec<Pose4> = est
                .iter()
                .zip(&self.dr_origins)
                .map(|(e, d)| world_from_level(e, d, self.with_yaw))
                .collect();
            let cands: Vec<Candidate> =
                pairs::candidates(&prints, &w, &rel_sigma, &self.params.pairs);
            let todo = to_register(&cands, &w, &cache);
            let new: Vec<((usize, usize), (Pose4, Link))> = todo
                .par_iter()
                .filter_map(|(c, init)| self.register(c, init, round))
                .collect();
            cache.extend(new);
            let accepted = accepted_pairs(&cache);
            // Converged: the accepted link set did not change (new registrations that were
            // all rejected do not change the graph).
            if solved.is_some() && accepted_prev.as_ref() == Some(&accepted) {
                break;
            }
            let mut s = prob.solve(&est, &accepted_links(&cache))?;
            if self.params.solution_gate {
                s = gate_on_solution(prob, &est, &mut cache, s)?;
            }
            est = s.states.clone();
            solved = Some(s);
            // The set the last solve used (the gate may have taken links out of it).
            accepted_prev = Some(accepted_pairs(&cache));
        }
        let solved = solved.map(Unfinished::finish).transpose()?;
        Ok((cache, solved, rounds))
    }

    /// Register candidate `c` from `init`, gated against the DR relative pose, with the
    /// link's covariance grown by the DVL misalignment and the submaps' internal DR drift
    /// when accepted. `None` when a submap has no surface or no DR covariance.
    fn register(
        &self,
        c: &Candidate,
        init: &Pose4,
        round: usize,
    ) -> Option<((usize, usize), (Pose4, Link))> {
        let (maps, dr_origins, with_yaw) = (self.maps, &self.dr_origins, self.with_yaw);
        let sa = maps[c.a].surface.as_ref()?;
        let sb = maps[c.b].surface.as_ref()?;
        let (pa, pb) = (self.cov_at(c.a)?, self.cov_at(c.b)?);
        let gate_mean = world_from_level(&dr_origins[c.a], &dr_origins[c.a], with_yaw)
            .inverse()
            .compose(&world_from_level(
                &dr_origins[c.b],
                &dr_origins[c.b],
                with_yaw,
            ));
        let prior = Prior {
            a_from_b: *init,
            gate: Some((gate_mean, dr_relative_cov(&pa, &pb))),
        };
        let mut r = registration::register(sa, sb, &prior, &self.registration);
        if r.accepted()
            && !depth_consistent(
                r.a_from_b.z_m,
                dr_origins[c.b][state::D] - dr_origins[c.a][state::D],
                pa[(2, 2)] + pb[(2, 2)],
                self.params.depth_gate_chi2,
            )
        {
            r.reason = LinkReason::InconsistentWithPrior;
        }
        // Submap internal distortion from an unmodelled yaw misalignment of the DVL
        // relative to the heading sensor, 1-σ taken as the heading sensor's σ.
        let jacobian = (r.accepted() && !with_yaw)
            .then(|| {
                let t = [r.a_from_b.x_m, r.a_from_b.y_m];
                misalignment::link_jacobian(&maps[c.a], &maps[c.b], t)
            })
            .flatten();
        if let Some(j) = jacobian
            && self.params.alignment_uncertainty
        {
            misalignment::inflate(&mut r, j, self.alignment_sigma_rad);
        }
        // The submaps' internal DR drift: their clouds are rigid only up to the DR
        // growth from each origin to its last ping.
        if r.accepted() {
            let g = |m: &Submap| internal_growth_m2(self.dr, m);
            let (ga, gb) = (g(&maps[c.a]), g(&maps[c.b]));
            r.add_horizontal_covariance(&internal_growth_covariance(ga, gb));
        }
        Some((
            (c.a, c.b),
            (
                *init,
                Link {
                    a: c.a,
                    b: c.b,
                    round,
                    candidate_overlap: c.overlap_fraction,
                    registration: r,
                    solver_weight: f64::NAN,
                    misalignment_jacobian_m: jacobian,
                },
            ),
        ))
    }
}

/// Most re-solves of [`gate_on_solution`] per solve.
pub(super) const MAX_SOLUTION_GATE_SOLVES: usize = 30;

/// The accepted links of `cache` that solution `s` contradicts: squared whitened residual
/// `rᵀΩr` beyond the χ² 99.73 % point of the link's rank ([`beyond_3sigma_d2`]), as
/// `(pair, rᵀΩr / limit)`, worst first.
pub(super) fn contradicted(chi2: &LinkChi2) -> Vec<((usize, usize), f64)> {
    let mut out: Vec<((usize, usize), f64)> = chi2
        .iter()
        .filter_map(|(ab, &(c, dof))| {
            let ratio = c / beyond_3sigma_d2(dof.max(1));
            (ratio > 1.0).then_some((*ab, ratio))
        })
        .collect();
    out.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    out
}

/// Reject the links the solution contradicts and solve again, until it contradicts none (at
/// most [`MAX_SOLUTION_GATE_SOLVES`] times), one round of the worst-first gate at a time
/// ([`gate_rejections`]: every link beyond four times its limit, or else the worst). The
/// robust kernel has already reduced such a link's pull; this
/// takes it out of the graph (`inconsistent_with_solution`), so the accepted links are the
/// ones the solution agrees with.
fn gate_on_solution(
    prob: &Problem<'_>,
    est: &[[f64; 12]],
    cache: &mut LinkCache,
    mut s: Unfinished,
) -> Result<Unfinished, SlamError> {
    for _ in 0..MAX_SOLUTION_GATE_SOLVES {
        let bad = contradicted(&s.link_chi2()?);
        if bad.is_empty() {
            break;
        }
        for ab in gate_rejections(&bad) {
            if let Some((_, l)) = cache.get_mut(&ab) {
                l.registration.reason = LinkReason::InconsistentWithSolution;
            }
        }
        s = prob.solve(est, &accepted_links(cache))?;
    }
    Ok(s)
}

/// Whether a link's vertical offset `link_dz_m` agrees with the dead-reckoned depth difference
/// of its origins `dr_dz_m` (pressure depth: absolute, so the two origins' DR depth variances
/// `dr_var_m2` are its whole uncertainty; the registration's own z is far more precise): a
/// 1-dof χ² test at `chi2` (0 = off). A registration whose clouds overlay at a depth offset
/// the depth sensor contradicts has matched the wrong place, however good its fit.
pub(super) fn depth_consistent(link_dz_m: f64, dr_dz_m: f64, dr_var_m2: f64, chi2: f64) -> bool {
    if chi2 <= 0.0 || !(dr_var_m2.is_finite() && dr_var_m2 > 0.0) {
        return true;
    }
    let d = link_dz_m - dr_dz_m;
    d * d <= chi2 * dr_var_m2
}

/// The candidates to register this round, with their initial `a_from_b` under the current
/// world-from-level poses `w`: those never registered, and those whose earlier registration
/// failed for want of overlap or on the search edge and whose initial pose has since moved
/// by more than 0.5 m horizontally.
pub(super) fn to_register(
    cands: &[Candidate],
    w: &[Pose4],
    cache: &LinkCache,
) -> Vec<(Candidate, Pose4)> {
    cands
        .iter()
        .filter_map(|c| {
            let init = w[c.a].inverse().compose(&w[c.b]);
            match cache.get(&(c.a, c.b)) {
                None => Some((*c, init)),
                Some((old, l)) => {
                    let moved = init.difference(old);
                    let retry = matches!(
                        l.registration.reason,
                        LinkReason::SearchBoundary | LinkReason::LowOverlap | LinkReason::NoOverlap
                    );
                    (retry && moved[0].hypot(moved[1]) > 0.5).then_some((*c, init))
                }
            }
        })
        .collect()
}

/// The accepted links of `cache`, in submap-pair order: what a solve uses.
fn accepted_links(cache: &LinkCache) -> Vec<&Link> {
    cache
        .values()
        .filter(|(_, l)| l.registration.accepted())
        .map(|(_, l)| l)
        .collect()
}

/// The submap pairs of the accepted registrations.
pub(super) fn accepted_pairs(cache: &LinkCache) -> BTreeSet<(usize, usize)> {
    cache
        .iter()
        .filter(|(_, (_, l))| l.registration.accepted())
        .map(|(k, _)| *k)
        .collect()
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::registration::{Prior, Registration};

    /// A link `a`–`b` whose registration ended with `reason`.
    pub(in crate::slam) fn link(a: usize, b: usize, reason: LinkReason) -> Link {
        Link {
            a,
            b,
            round: 0,
            candidate_overlap: 0.5,
            registration: Registration::failed(
                &Prior {
                    a_from_b: Pose4::translation(0.0, 0.0, 0.0),
                    gate: None,
                },
                reason,
            ),
            solver_weight: f64::NAN,
            misalignment_jacobian_m: None,
        }
    }

    fn cand(a: usize, b: usize) -> Candidate {
        Candidate {
            a,
            b,
            overlap_fraction: 0.5,
        }
    }

    #[test]
    fn to_register_takes_new_pairs_and_retries_moved_failures_only() {
        let w: Vec<Pose4> = (0..6)
            .map(|k| Pose4::translation(10.0 * k as f64, 0.0, 0.0))
            .collect();
        let init = |a: usize, b: usize| w[a].inverse().compose(&w[b]);
        let moved = |a: usize, b: usize| Pose4 {
            x_m: init(a, b).x_m + 0.6,
            ..init(a, b)
        };
        let mut cache = LinkCache::new();
        // Registered from where the pair still is: not again, whatever the outcome.
        cache.insert((0, 2), (init(0, 2), link(0, 2, LinkReason::SearchBoundary)));
        // Moved by 0.6 m since: retried when the failure was for the window or overlap.
        cache.insert((1, 3), (moved(1, 3), link(1, 3, LinkReason::LowOverlap)));
        cache.insert((2, 4), (moved(2, 4), link(2, 4, LinkReason::Ambiguous)));
        cache.insert((0, 3), (moved(0, 3), link(0, 3, LinkReason::Accepted)));
        let cands = [cand(0, 2), cand(1, 3), cand(2, 4), cand(0, 3), cand(3, 5)];
        let todo = to_register(&cands, &w, &cache);
        let pairs: Vec<(usize, usize)> = todo.iter().map(|(c, _)| (c.a, c.b)).collect();
        assert_eq!(pairs, vec![(1, 3), (3, 5)]);
        assert_eq!(todo[1].1, init(3, 5));
        assert!((todo[1].1.x_m - 20.0).abs() < 1e-12);
    }

    #[test]
    fn the_depth_gate_is_one_dof_against_the_dr_depth_variance() {
        // σ = 1 cm: 2.9 cm passes at 3σ, 3.1 cm does not; off at 0; no variance, no test.
        assert!(depth_consistent(0.529, 0.5, 1e-4, 9.0));
        assert!(!depth_consistent(0.531, 0.5, 1e-4, 9.0));
        assert!(!depth_consistent(0.469, 0.5, 1e-4, 9.0));
        assert!(depth_consistent(0.9, 0.5, 1e-4, 0.0));
        assert!(depth_consistent(0.9, 0.5, f64::NAN, 9.0));
        assert!(depth_consistent(0.9, 0.5, 0.0, 9.0));
    }

    #[test]
    fn contradicted_links_are_those_beyond_their_ranks_3_sigma_worst_first() {
        // 3σ points: rank 1 9.0, rank 2 11.83, rank 3 14.16.
        let chi2: BTreeMap<(usize, usize), (f64, usize)> = [
            ((0, 1), (8.9, 1)),
            ((0, 2), (9.1, 1)),
            ((1, 2), (11.0, 2)),
            ((1, 3), (47.3, 2)),
            ((2, 3), (15.0, 3)),
            ((2, 4), (f64::NAN, 3)),
        ]
        .into_iter()
        .collect();
        let bad = contradicted(&chi2);
        let pairs: Vec<(usize, usize)> = bad.iter().map(|b| b.0).collect();
        assert_eq!(pairs, vec![(1, 3), (2, 3), (0, 2)]);
        assert!((bad[0].1 - 47.3 / beyond_3sigma_d2(2)).abs() < 1e-12);
        assert!(bad.iter().all(|b| b.1 > 1.0));
    }

    #[test]
    fn accepted_pairs_are_the_accepted_registrations() {
        let mut cache = LinkCache::new();
        let p = Pose4::translation(0.0, 0.0, 0.0);
        cache.insert((0, 2), (p, link(0, 2, LinkReason::Accepted)));
        cache.insert((1, 3), (p, link(1, 3, LinkReason::Ambiguous)));
        cache.insert((2, 5), (p, link(2, 5, LinkReason::Accepted)));
        let acc: Vec<(usize, usize)> = accepted_pairs(&cache).into_iter().collect();
        assert_eq!(acc, vec![(0, 2), (2, 5)]);
        assert!(accepted_pairs(&LinkCache::new()).is_empty());
    }
}
