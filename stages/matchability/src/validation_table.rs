//! The experiment's numbers per terrain type: predicted σ, registration outcomes, and the
//! ratio of predicted to empirical spread along each predicted axis.

use crate::metrics::informative_directions;
use crate::synthetic::{TERRAIN_KINDS, TerrainKind};
use crate::validation::{Experiment, PairOutcome};
use nalgebra::{Matrix2, Vector2};
use seachange_core::robust::median;
use seachange_slam::registration::LinkReason;
use std::fmt::Write;

/// Spread along one predicted axis over the accepted registrations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisSpread {
    /// Pairs that entered.
    pub pairs: usize,
    /// RMS of the predicted σ, m.
    pub predicted_rms_m: f64,
    /// RMS of the error along the axis, m.
    pub empirical_rms_m: f64,
    /// `1 / RMS(z)`, `z = e·u/σ_pred`: predicted over empirical spread (1 = calibrated).
    pub ratio: f64,
    /// `1 / (1.4826·median|z|)`: the same, robust to a few gross errors.
    pub robust_ratio: f64,
    /// Fraction of pairs with `|z| > 3`.
    pub beyond_3_sigma: f64,
    /// `1 / RMS(e·u/σ_reg)` with the registration's own σ along the axis.
    pub registration_ratio: f64,
}

/// One terrain type's outcomes.
#[derive(Debug, Clone, PartialEq)]
pub struct KindSummary {
    /// Terrain type.
    pub kind: TerrainKind,
    /// Pairs simulated.
    pub pairs: usize,
    /// Registrations accepted.
    pub accepted: usize,
    /// Registrations rejected as featureless.
    pub featureless: usize,
    /// Registrations rejected as ambiguous.
    pub ambiguous: usize,
    /// Registrations rejected for low overlap (the search's best offset was far off).
    pub low_overlap: usize,
    /// RMS per axis of the accepted registrations' errors, m.
    pub accepted_rms_error_m: f64,
    /// Accepted registrations more than 10 cm off.
    pub accepted_gross: usize,
    /// Windows predicted ambiguous.
    pub predicted_ambiguous: usize,
    /// Windows predicted with 0, 1 and 2 observed directions.
    pub predicted_observed: [usize; 3],
    /// Pairs whose predicted and registered numbers of observed directions agree.
    pub observed_agree: usize,
    /// Median predicted weak σ, m.
    pub median_sigma_weak_m: f64,
    /// Median predicted strong σ, m.
    pub median_sigma_strong_m: f64,
    /// Along the predicted strong axis.
    pub strong: AxisSpread,
    /// Along the predicted weak axis (where observed).
    pub weak: AxisSpread,
}

/// One pair along an axis: (predicted σ, error, registration σ).
type AxisSample = (f64, f64, f64);

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}

fn spread(samples: &[AxisSample]) -> AxisSpread {
    if samples.is_empty() {
        return AxisSpread::default();
    }
    let z: Vec<f64> = samples.iter().map(|s| s.1 / s.0).collect();
    let reg = samples.iter().filter(|s| s.2 > 0.0 && s.2.is_finite());
    let beyond = z.iter().filter(|z| z.abs() > 3.0).count();
    AxisSpread {
        pairs: samples.len(),
        predicted_rms_m: rms(samples.iter().map(|s| s.0)),
        empirical_rms_m: rms(samples.iter().map(|s| s.1)),
        ratio: 1.0 / rms(z.iter().copied()),
        robust_ratio: 1.0 / (1.4826 * median(z.iter().map(|z| z.abs()))),
        beyond_3_sigma: beyond as f64 / z.len() as f64,
        registration_ratio: 1.0 / rms(reg.map(|s| s.1 / s.2)),
    }
}

fn axis_sample(p: &PairOutcome, u: Vector2<f64>, sigma: f64) -> AxisSample {
    let e = Vector2::new(p.run.error_m[0], p.run.error_m[1]);
    let c: &Matrix2<f64> = &p.run.covariance_m2;
    let v = (u.transpose() * c * u)[(0, 0)];
    (sigma, e.dot(&u), if v > 0.0 { v.sqrt() } else { f64::NAN })
}

/// Samples along the strong (index 0) or weak (index 1) observed axis of accepted pairs.
fn axis_samples(pairs: &[&PairOutcome], index: usize) -> Vec<AxisSample> {
    pairs
        .iter()
        .filter(|p| p.run.reason == LinkReason::Accepted)
        .filter_map(|p| {
            let m = p.predicted?;
            let u = *informative_directions(&m.information).get(index)?;
            let sigma = [m.information.sigma_strong_m, m.information.sigma_weak_m][index];
            Some(axis_sample(p, u, sigma))
        })
        .collect()
}

/// The row of one terrain type.
pub fn summarise_kind(e: &Experiment, kind: TerrainKind) -> KindSummary {
    let pairs: Vec<&PairOutcome> = e.pairs.iter().filter(|p| p.run.kind == kind).collect();
    let count = |f: &dyn Fn(&PairOutcome) -> bool| pairs.iter().filter(|p| f(p)).count();
    let reason = |r: LinkReason| count(&|p| p.run.reason == r);
    let predicted = |f: &dyn Fn(&crate::WindowMetrics) -> f64| {
        median(pairs.iter().filter_map(|p| p.predicted.map(|m| f(&m))))
    };
    let observed = |k: usize| {
        count(&|p| {
            p.predicted
                .is_some_and(|m| m.information.observed_directions == k)
        })
    };
    KindSummary {
        kind,
        pairs: pairs.len(),
        accepted: reason(LinkReason::Accepted),
        featureless: reason(LinkReason::Featureless),
        ambiguous: reason(LinkReason::Ambiguous),
        low_overlap: reason(LinkReason::LowOverlap),
        accepted_rms_error_m: rms(pairs
            .iter()
            .filter(|p| p.run.reason == LinkReason::Accepted)
            .flat_map(|p| p.run.error_m)),
        accepted_gross: count(&|p| {
            p.run.reason == LinkReason::Accepted && p.run.error_m[0].hypot(p.run.error_m[1]) > 0.1
        }),
        predicted_ambiguous: count(&|p| p.predicted.is_some_and(|m| m.ambiguity.ambiguous)),
        predicted_observed: [observed(0), observed(1), observed(2)],
        observed_agree: count(&|p| {
            p.predicted
                .is_some_and(|m| m.information.observed_directions == p.run.observed_directions)
        }),
        median_sigma_weak_m: predicted(&|m| m.information.sigma_weak_m),
        median_sigma_strong_m: predicted(&|m| m.information.sigma_strong_m),
        strong: spread(&axis_samples(&pairs, 0)),
        weak: spread(&axis_samples(&pairs, 1)),
    }
}

/// Every terrain type's row, in [`TERRAIN_KINDS`] order.
pub fn summarise(e: &Experiment) -> Vec<KindSummary> {
    TERRAIN_KINDS
        .iter()
        .map(|&k| summarise_kind(e, k))
        .collect()
}

/// The outcomes as a markdown table.
pub fn format_outcomes(rows: &[KindSummary]) -> String {
    let mut s = String::from(
        "| terrain | pairs | registration: accepted / featureless / ambiguous / low overlap | accepted: RMS error per axis, > 10 cm | predicted observed directions 0 / 1 / 2 | predicted ambiguous | observed directions agree | median σ_weak | median σ_strong |\n|---|---:|---|---|---|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let [o0, o1, o2] = r.predicted_observed;
        let _ = writeln!(
            s,
            "| {} | {} | {} / {} / {} / {} | {} | {o0} / {o1} / {o2} | {} | {} | {:.4} m | {:.4} m |",
            r.kind.name(),
            r.pairs,
            r.accepted,
            r.featureless,
            r.ambiguous,
            r.low_overlap,
            if r.accepted > 0 {
                format!(
                    "{:.1} mm, {}",
                    1e3 * r.accepted_rms_error_m,
                    r.accepted_gross
                )
            } else {
                "—".to_string()
            },
            r.predicted_ambiguous,
            r.observed_agree,
            r.median_sigma_weak_m,
            r.median_sigma_strong_m,
        );
    }
    s
}

/// The calibration along each observed predicted axis as a markdown table.
pub fn format_calibration(rows: &[KindSummary]) -> String {
    let mut s = String::from(
        "| terrain | axis | accepted pairs | RMS predicted σ | RMS error | predicted / empirical | robust (NMAD) | \\|z\\| > 3 | registration's own σ / empirical |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        for (axis, a) in [("strong", &r.strong), ("weak", &r.weak)] {
            if a.pairs == 0 {
                continue;
            }
            let _ = writeln!(
                s,
                "| {} | {axis} | {} | {:.2} mm | {:.2} mm | {:.2} | {:.2} | {:.1} % | {:.2} |",
                r.kind.name(),
                a.pairs,
                1e3 * a.predicted_rms_m,
                1e3 * a.empirical_rms_m,
                a.ratio,
                a.robust_ratio,
                100.0 * a.beyond_3_sigma,
                a.registration_ratio,
            );
        }
    }
    s
}
