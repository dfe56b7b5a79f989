//! The merge's inter-session submap links against the simulator's truth
//! (`evaluation_links.json`).
//!
//! A link measured `m`, the shift of submap b's cloud onto submap a's under the rigid
//! placement; its true value is `e_rigid(a) − e_rigid(b)`, with `e(k)` a submap's mean
//! horizontal navigation error over its pings. The published merged navigation is the rigid
//! placement moved by the solve's corrections, `e_final = e_rigid + Δ`, and the link's solve
//! residual is `r = (Δ_b − Δ_a) − m`, so the link's error is
//! `ε = m − m_true = e_final(b) − e_final(a) − r`, scored by `εᵀΛε` against the χ²(2)
//! 99.73 % point (11.83): the share of accepted links beyond "3σ".

use crate::cache::StatCache;
use crate::engine;
use crate::evaluate::session_truth;
use crate::evaluate_link_ground::{changed_ground, format_changed_ground};
use crate::evaluate_mask::MaskTruth;
use crate::evaluate_overlap::mean_error_over;
use crate::plan::Plan;
use seachange_core::csv_columns::{number, read_csv_columns};
use seachange_core::navtable::NavTable;
use seachange_merge::link_information::information_rank;
use seachange_sim::Truth;
use serde::Serialize;
use std::collections::BTreeMap;

/// χ²(2) at 99.73 % (the two-dimensional "3σ").
pub const CHI2_2_3SIGMA: f64 = 11.829;

/// χ²(1) at 99.73 % (the one-dimensional 3σ, for a link constraining one direction).
pub const CHI2_1_3SIGMA: f64 = 9.0;

/// The links' scores.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinkMetrics {
    /// Links in `merge/submap_links.csv`.
    pub links: usize,
    /// Of them accepted by the solve.
    pub accepted: usize,
    /// Accepted links with `εᵀΛε` beyond [`CHI2_2_3SIGMA`].
    pub accepted_beyond_3sigma: usize,
    /// Rejected links whose error was beyond 3σ (the gate caught a bad link).
    pub rejected_beyond_3sigma: usize,
    /// Median |ε| of accepted links, m.
    pub accepted_error_median_m: f64,
    /// Mean `εᵀΛε / 2` of accepted links (1 when the link σ is calibrated).
    pub accepted_nees_mean: f64,
    /// The links over truly changed ground (with the merge's mask and truth).
    pub changed_ground: Option<crate::evaluate_link_ground::ChangedGround>,
    /// Per session pair, the accepted links' errors together ([`PairLinkErrors`]).
    pub pairs: Vec<PairLinkErrors>,
}

/// The accepted links of one session pair: is there a common bias the solve cannot average
/// away?
#[derive(Debug, Clone, Default, Serialize)]
pub struct PairLinkErrors {
    /// Session a.
    pub session_a: String,
    /// Session b.
    pub session_b: String,
    /// Accepted links (full rank or not).
    pub accepted: usize,
    /// Mean ε (north, east), m.
    pub mean_error_ne_m: [f64; 2],
    /// The information-weighted mean `(ΣΛ)⁻¹ ΣΛε` (what the links together pull by), m;
    /// NaN when ΣΛ is not of full rank (`information_rank`, as the merge judges its links).
    pub weighted_error_ne_m: [f64; 2],
    /// Its 1-σ from `(ΣΛ)⁻¹` if the links were independent, m.
    pub weighted_sigma_ne_m: [f64; 2],
}

/// Running sums of one pair's accepted links.
#[derive(Default)]
struct PairSums {
    n: usize,
    eps: [f64; 2],
    info: [f64; 3],
    info_eps: [f64; 2],
}

impl PairSums {
    fn add(&mut self, eps: [f64; 2], (a, b, c): (f64, f64, f64)) {
        self.n += 1;
        self.eps = [self.eps[0] + eps[0], self.eps[1] + eps[1]];
        self.info = [self.info[0] + a, self.info[1] + b, self.info[2] + c];
        self.info_eps[0] += a * eps[0] + b * eps[1];
        self.info_eps[1] += b * eps[0] + c * eps[1];
    }

    fn finish(&self, session_a: &str, session_b: &str) -> PairLinkErrors {
        let [a, b, c] = self.info;
        let det = a * c - b * b;
        let n = self.n.max(1) as f64;
        let (weighted, sigma) = if information_rank(a, b, c) == 2 {
            let [u, v] = self.info_eps;
            (
                [(c * u - b * v) / det, (a * v - b * u) / det],
                [(c / det).sqrt(), (a / det).sqrt()],
            )
        } else {
            ([f64::NAN; 2], [f64::NAN; 2])
        };
        PairLinkErrors {
            session_a: session_a.to_string(),
            session_b: session_b.to_string(),
            accepted: self.n,
            mean_error_ne_m: [self.eps[0] / n, self.eps[1] / n],
            weighted_error_ne_m: weighted,
            weighted_sigma_ne_m: sigma,
        }
    }
}

/// Every submap's mean horizontal error of `nav` against `truth` over its pings
/// ([`crate::evaluate_overlap::mean_error_over`]), by submap id.
fn submap_errors(nav: &NavTable, truth: &Truth, submaps: &[Vec<String>]) -> Vec<Option<[f64; 2]>> {
    let truth_at = |t: f64| truth.pose_at(t).map(|p| [p.north_m, p.east_m]);
    submaps
        .iter()
        .map(|r| {
            let (first, n) = (number(&r[0]) as usize, number(&r[1]) as usize);
            let (e, k) = mean_error_over(nav, first..first + n, &truth_at, &|_, _| true);
            (k > 0).then_some(e)
        })
        .collect()
}

/// Score the merge's submap links (and, with `mask`, the ground under them); `None` without
/// links, truth or merged navigation.
pub fn evaluate_links(plan: &Plan, mask: Option<&MaskTruth>) -> Option<LinkMetrics> {
    use seachange_core::layout::{merge_submap_links as l, slam_submaps as sm};
    let out = &plan.site.output_dir;
    let rows = read_csv_columns(
        &out.join("merge").join(l::FILE),
        &[
            l::SESSION_A,
            l::SUBMAP_A,
            l::SESSION_B,
            l::SUBMAP_B,
            l::STATUS,
            l::INFO_NN,
            l::INFO_NE,
            l::INFO_EE,
            l::RESIDUAL_NORTH_M,
            l::RESIDUAL_EAST_M,
        ],
    )
    .ok()?;
    let stat = StatCache::load(out);
    let statuses = engine::decide(plan, &stat, &[]).ok()?;
    let mut errors: BTreeMap<String, Vec<Option<[f64; 2]>>> = BTreeMap::new();
    for s in &plan.site.sessions {
        let dir = out.join("sessions").join(s.name());
        let truth = session_truth(plan, &statuses, s.name()).ok()?;
        let nav = NavTable::read_csv(&dir.join(seachange_core::methods::MERGED.nav_file)).ok()?;
        let submaps = read_csv_columns(&dir.join(sm::FILE), &[sm::FIRST_PING, sm::PINGS]).ok()?;
        errors.insert(s.name().to_string(), submap_errors(&nav, &truth, &submaps));
    }
    let mut m = LinkMetrics {
        links: rows.len(),
        ..LinkMetrics::default()
    };
    let (mut abs, mut nees) = (Vec::new(), Vec::new());
    let mut pairs: BTreeMap<(String, String), PairSums> = BTreeMap::new();
    for r in &rows {
        let e = |s: &str, k: &str| errors.get(s)?.get(number(k) as usize).copied().flatten();
        let (Some(ea), Some(eb)) = (e(&r[0], &r[1]), e(&r[2], &r[3])) else {
            continue;
        };
        let eps = [eb[0] - ea[0] - number(&r[8]), eb[1] - ea[1] - number(&r[9])];
        let (a, b, c) = (number(&r[5]), number(&r[6]), number(&r[7]));
        let chi2 = a * eps[0] * eps[0] + 2.0 * b * eps[0] * eps[1] + c * eps[1] * eps[1];
        let accepted = r[4] == "accepted";
        let (dof, limit) = match information_rank(a, b, c) {
            0 => continue,
            1 => (1.0, CHI2_1_3SIGMA),
            _ => (2.0, CHI2_2_3SIGMA),
        };
        if accepted {
            m.accepted += 1;
            m.accepted_beyond_3sigma += usize::from(chi2 > limit);
            abs.push(eps[0].hypot(eps[1]));
            nees.push(chi2 / dof);
            let key = (r[0].clone(), r[2].clone());
            pairs.entry(key).or_default().add(eps, (a, b, c));
        } else {
            m.rejected_beyond_3sigma += usize::from(chi2 > limit);
        }
    }
    m.pairs = pairs.iter().map(|((a, b), p)| p.finish(a, b)).collect();
    m.changed_ground = mask.and_then(|mt| changed_ground(plan, mt));
    m.accepted_error_median_m = seachange_core::robust::median(abs);
    m.accepted_nees_mean = if nees.is_empty() {
        f64::NAN
    } else {
        nees.iter().sum::<f64>() / nees.len() as f64
    };
    Some(m)
}

/// One line of text (two with the changed-ground score).
pub fn format_links(m: &LinkMetrics) -> String {
    let ground = m
        .changed_ground
        .as_ref()
        .map_or_else(String::new, format_changed_ground);
    let pairs: String = m
        .pairs
        .iter()
        .map(|p| {
            format!(
                "  {} / {}: {} accepted links, mean error ({:+.4}, {:+.4}) m, information-weighted ({:+.4}, {:+.4}) ± ({:.4}, {:.4}) m\n",
                p.session_a,
                p.session_b,
                p.accepted,
                p.mean_error_ne_m[0],
                p.mean_error_ne_m[1],
                p.weighted_error_ne_m[0],
                p.weighted_error_ne_m[1],
                p.weighted_sigma_ne_m[0],
                p.weighted_sigma_ne_m[1]
            )
        })
        .collect();
    ground
        + &format!(
            "merge submap links: {} ({} accepted); accepted beyond 3σ of truth: {} ({:.2} %); rejected that were beyond: {}; median |error| {:.4} m; mean NEES {:.2}\n",
            m.links,
            m.accepted,
            m.accepted_beyond_3sigma,
            100.0 * m.accepted_beyond_3sigma as f64 / m.accepted.max(1) as f64,
            m.rejected_beyond_3sigma,
            m.accepted_error_median_m,
            m.accepted_nees_mean
        )
        + &pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pair_s_weighted_error_is_the_information_weighted_mean() {
        let mut p = PairSums::default();
        // Two links: one knows north only (a ridge), one both directions, equally.
        p.add([0.02, 0.5], (1e4, 0.0, 0.0));
        p.add([0.0, 0.01], (1e4, 0.0, 1e4));
        let e = p.finish("a", "b");
        assert_eq!(e.accepted, 2);
        assert!((e.mean_error_ne_m[0] - 0.01).abs() < 1e-12);
        assert!((e.mean_error_ne_m[1] - 0.255).abs() < 1e-12);
        // North: (1e4·0.02 + 1e4·0)/2e4 = 0.01; east only from the second link: 0.01.
        assert!((e.weighted_error_ne_m[0] - 0.01).abs() < 1e-12, "{e:?}");
        assert!((e.weighted_error_ne_m[1] - 0.01).abs() < 1e-12, "{e:?}");
        assert!((e.weighted_sigma_ne_m[0] - (0.5e-4f64).sqrt()).abs() < 1e-12);
        assert!((e.weighted_sigma_ne_m[1] - 0.01).abs() < 1e-12);
        let mut ridge = PairSums::default();
        ridge.add([0.01, 0.0], (1e4, 0.0, 0.0));
        assert!(ridge.finish("a", "b").weighted_error_ne_m[0].is_nan());
    }
}
