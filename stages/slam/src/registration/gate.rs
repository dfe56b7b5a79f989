//! Validation (step 5 of [`register`](super::register)): the Mahalanobis gate against an
//! independent prior, the search-window edge test, and the decision with its reason.

use super::information::Spectrum;
use super::search::SearchMap;
use super::{LinkReason, RegistrationParams};
use crate::pose4::Pose4;
use nalgebra::{Matrix4, Vector2};
use seachange_core::chi2::chi2_quantile;

/// Squared Mahalanobis distance of `th` from the `gate` prior (mean, covariance) in the
/// informative subspace of `spec`, with the link's own `covariance` added, and whether it
/// exceeds the χ² quantile of `probability` for that subspace's dimension. `(NaN, false)`
/// without a gate, without an informative direction, or when the combined covariance is
/// not positive definite there.
pub(super) fn mahalanobis_gate(
    spec: &Spectrum,
    th: &Pose4,
    gate: Option<(Pose4, Matrix4<f64>)>,
    covariance: &Matrix4<f64>,
    probability: f64,
) -> (f64, bool) {
    let mut mahalanobis2 = f64::NAN;
    let mut gate_fail = false;
    if let Some((gate_mean, pc)) = gate {
        let r = spec.rank();
        if r > 0 {
            let sc = spec.scale();
            // Informative eigenvectors u (scaled units): components of an unscaled vector
            // e along them are uᵀ S e.
            let cols = spec.informative_vectors();
            let e = th.difference(&gate_mean);
            let s_tot = sc * (pc + covariance) * sc;
            let mut m = nalgebra::DMatrix::<f64>::zeros(r, r);
            let mut v = nalgebra::DVector::<f64>::zeros(r);
            for (x, u) in cols.iter().enumerate() {
                v[x] = u.dot(&(sc * e));
                for (y, w) in cols.iter().enumerate() {
                    m[(x, y)] = (u.transpose() * s_tot * w)[(0, 0)];
                }
            }
            if let Some(ch) = m.cholesky() {
                let d2 = v.dot(&ch.solve(&v));
                mahalanobis2 = d2;
                gate_fail = d2 > chi2_quantile(r, probability);
            }
        }
    }
    (mahalanobis2, gate_fail)
}

/// True when the `best` offset of `map` lies on the window's edge along an observable
/// direction (`informative`, unit vectors): the true minimum may lie outside.
pub(super) fn on_search_edge(
    map: &SearchMap,
    best: (i64, i64),
    informative: &[Vector2<f64>],
) -> bool {
    let (bi, bj) = best;
    let rad = map.radius_cells;
    let best_off = Vector2::new(bi as f64, bj as f64) * map.cell_m;
    (bi.abs() == rad || bj.abs() == rad)
        && informative
            .iter()
            .any(|u| u.dot(&best_off).abs() >= (rad as f64 - 1.0) * map.cell_m)
}

/// What the decision looks at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Checks {
    /// Overlapping cells at the finest level.
    pub overlap_cells: usize,
    /// Overlapping cells / cells of the smaller submap.
    pub overlap_fraction: f64,
    /// Observed horizontal directions.
    pub horizontal_rank: usize,
    /// Half-width of the coarse search map, cells.
    pub search_radius_cells: i64,
    /// The best offset is on the window's edge along an observable direction.
    pub on_edge: bool,
    /// Robust residual RMS, m.
    pub residual_rms_m: f64,
    /// `(s₂ − s₁)/s₂` of the deciding search.
    pub distinctiveness: f64,
    /// The Mahalanobis gate failed.
    pub gate_fail: bool,
}

/// The first failed check, in order: overlap, features, search edge, residual, ambiguity,
/// the prior's gate; [`LinkReason::Accepted`] when none fails.
pub(super) fn decide(c: &Checks, p: &RegistrationParams) -> LinkReason {
    if !p.overlap_enough(c.overlap_cells, c.overlap_fraction) {
        LinkReason::LowOverlap
    } else if c.horizontal_rank == 0 {
        LinkReason::Featureless
    } else if c.search_radius_cells > 0 && c.on_edge {
        LinkReason::SearchBoundary
    } else if c.residual_rms_m.is_nan() || c.residual_rms_m > p.max_residual_rms_m {
        LinkReason::HighResidual
    } else if c.distinctiveness < p.min_distinctiveness {
        LinkReason::Ambiguous
    } else if c.gate_fail {
        LinkReason::InconsistentWithPrior
    } else {
        LinkReason::Accepted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    fn full_rank() -> Spectrum {
        Spectrum::new(
            &Matrix4::identity().scale(1e4),
            1.0,
            0.25,
            1e-6,
            f64::INFINITY,
            None,
        )
    }

    #[test]
    fn gate_rejects_an_inconsistent_prior_and_passes_a_consistent_one() {
        let spec = full_rank();
        let cov = spec.pinv();
        let th = Pose4::translation(1.0, 0.0, 0.0);
        let tight = Matrix4::from_diagonal(&Vector4::new(0.01, 0.01, 0.01, 1e-6));
        let far = Some((Pose4::translation(0.0, 0.0, 0.0), tight));
        let (d2, fail) = mahalanobis_gate(&spec, &th, far, &cov, 0.999);
        // 1 m against σ² = 0.01 + 10⁻⁴ m².
        assert!((d2 - 1.0 / 0.0101).abs() < 1e-6, "{d2}");
        assert!(fail);
        let (d2, fail) = mahalanobis_gate(&spec, &th, Some((th, tight)), &cov, 0.999);
        assert!(d2.abs() < 1e-12 && !fail, "{d2}");
        // A loose prior accepts the same metre.
        let loose = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0));
        let (_, fail) = mahalanobis_gate(
            &spec,
            &th,
            Some((Pose4::translation(0.0, 0.0, 0.0), loose)),
            &cov,
            0.999,
        );
        assert!(!fail);
        let (d2, fail) = mahalanobis_gate(&spec, &th, None, &cov, 0.999);
        assert!(d2.is_nan() && !fail);
    }

    #[test]
    fn gate_looks_only_at_observed_directions() {
        // Only y observed: a 1 m error in x is invisible.
        let h = Matrix4::from_diagonal(&Vector4::new(0.0, 1e4, 0.0, 0.0));
        let spec = Spectrum::new(&h, 1.0, 0.25, 1e-6, f64::INFINITY, None);
        let tight = Matrix4::from_diagonal(&Vector4::new(0.01, 0.01, 0.01, 1e-6));
        let th = Pose4::translation(1.0, 0.0, 0.0);
        let gate = Some((Pose4::translation(0.0, 0.0, 0.0), tight));
        let (d2, fail) = mahalanobis_gate(&spec, &th, gate, &spec.pinv(), 0.999);
        assert!(d2.abs() < 1e-12 && !fail, "{d2}");
        let none = Spectrum::new(&Matrix4::zeros(), 1.0, 0.25, 1e-6, f64::INFINITY, None);
        let (d2, fail) = mahalanobis_gate(&none, &th, gate, &none.pinv(), 0.999);
        assert!(d2.is_nan() && !fail);
    }

    #[test]
    fn on_search_edge_needs_the_edge_along_an_observed_direction() {
        let m = SearchMap {
            radius_cells: 3,
            cell_m: 1.0,
            score: vec![1.0; 49],
        };
        let x = [Vector2::new(1.0, 0.0)];
        let y = [Vector2::new(0.0, 1.0)];
        assert!(on_search_edge(&m, (3, 0), &x));
        assert!(on_search_edge(&m, (-3, 1), &x));
        assert!(!on_search_edge(&m, (3, 0), &y));
        assert!(!on_search_edge(&m, (2, 2), &x));
        assert!(!on_search_edge(&m, (3, 0), &[]));
    }

    #[test]
    fn decide_reports_the_first_failed_check() {
        let p = RegistrationParams::default();
        let ok = Checks {
            overlap_cells: 10_000,
            overlap_fraction: 0.8,
            horizontal_rank: 2,
            search_radius_cells: 8,
            on_edge: false,
            residual_rms_m: 0.01,
            distinctiveness: 0.9,
            gate_fail: false,
        };
        assert_eq!(decide(&ok, &p), LinkReason::Accepted);
        let gate = Checks {
            gate_fail: true,
            ..ok
        };
        assert_eq!(decide(&gate, &p), LinkReason::InconsistentWithPrior);
        let amb = Checks {
            distinctiveness: 0.1,
            ..gate
        };
        assert_eq!(decide(&amb, &p), LinkReason::Ambiguous);
        let rms = Checks {
            residual_rms_m: f64::NAN,
            ..amb
        };
        assert_eq!(decide(&rms, &p), LinkReason::HighResidual);
        let edge = Checks {
            on_edge: true,
            ..rms
        };
        assert_eq!(decide(&edge, &p), LinkReason::SearchBoundary);
        // Without a search window there is no edge.
        assert_eq!(
            decide(
                &Checks {
                    search_radius_cells: 0,
                    ..edge
                },
                &p
            ),
            LinkReason::HighResidual
        );
        let flat = Checks {
            horizontal_rank: 0,
            ..edge
        };
        assert_eq!(decide(&flat, &p), LinkReason::Featureless);
        assert_eq!(
            decide(
                &Checks {
                    overlap_cells: 10,
                    ..flat
                },
                &p
            ),
            LinkReason::LowOverlap
        );
        assert_eq!(
            decide(
                &Checks {
                    overlap_fraction: 0.1,
                    ..flat
                },
                &p
            ),
            LinkReason::LowOverlap
        );
    }
}
