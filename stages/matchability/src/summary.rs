//! A map's key numbers, for `summary.json` and the CLI.

use crate::map::MatchabilityMap;
use seachange_core::robust::{median, quantile};
use serde::Serialize;

/// What a map says about the site, in numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapSummary {
    /// Windows of the map lattice.
    pub windows: usize,
    /// Windows scored (coverage reached).
    pub scored: usize,
    /// Scored windows with no constrained horizontal direction.
    pub unconstrained: usize,
    /// Scored windows with one constrained direction.
    pub one_direction: usize,
    /// Scored windows flagged ambiguous.
    pub ambiguous: usize,
    /// Median weak σ of the windows constrained in both directions, m (null without).
    pub median_sigma_weak_m: Option<f64>,
    /// 90th percentile of that, m.
    pub p90_sigma_weak_m: Option<f64>,
    /// The residual 1-σ the prediction used, m.
    pub residual_sigma_m: f64,
}

/// The summary of `map` predicted with `residual_sigma_m`.
pub fn summarise_map(map: &MatchabilityMap, residual_sigma_m: f64) -> MapSummary {
    let scored: Vec<_> = map.windows.iter().flatten().collect();
    let count = |k: usize| {
        scored
            .iter()
            .filter(|w| w.information.observed_directions == k)
            .count()
    };
    let both: Vec<f64> = scored
        .iter()
        .filter(|w| w.information.observed_directions == 2)
        .map(|w| w.information.sigma_weak_m)
        .collect();
    let finite = |v: f64| v.is_finite().then_some(v);
    MapSummary {
        windows: map.windows.len(),
        scored: scored.len(),
        unconstrained: count(0),
        one_direction: count(1),
        ambiguous: scored.iter().filter(|w| w.ambiguity.ambiguous).count(),
        median_sigma_weak_m: finite(median(both.iter().copied())),
        p90_sigma_weak_m: finite(quantile(both, 0.9)),
        residual_sigma_m,
    }
}
