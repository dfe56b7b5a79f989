//! Registration of two 2.5-D seafloor submaps.
//!
//! Submap `b`'s surface is aligned to submap `a`'s by estimating the 4-DoF transform
//! `θ = (x, y, z, yaw)` of [`Pose4`] between their level frames (see the crate docs for why
//! roll and pitch are left to the attitude sensor):
//!
//! 1. **Global search** over the horizontal offset at the coarsest pyramid level: `b` is
//!    resampled (under the prior `θ₀`) on `a`'s lattice extended by the search radius, and for
//!    every integer-cell offset `o` inside `±search_radius_m` the score is the variance of the
//!    height difference over the overlap, `s(o) = mean((d − d̄)²)`, `d = z_a − z_b(· − o)`.
//!    Removing `d̄` per offset makes the score blind to the vertical offset and to a common
//!    slope, so it measures shape only. The minimum seeds the refinement; the second-best
//!    local minimum (far from the best along an *observable* direction) measures ambiguity.
//! 2. **Coarse-to-fine robust Gauss–Newton** on the height-field residual of every non-empty
//!    cell `p` of `b`: `r = (p_z + t_z) − h_a(Rz(yaw)·p_xy + t_xy)`, `h_a` bilinear on `a`'s
//!    grid, with Jacobian `[−h_x, −h_y, 1, −∇h·(∂(Rz p)/∂yaw)]`, Huber weights at
//!    `k·σ̂` (σ̂ = 1.4826·MAD), steps from the eigen-truncated pseudo-inverse of `JᵀWJ` so that
//!    directions the terrain does not constrain never move.
//! 3. **Information** `Λ = η · JᵀWJ / σ̂²` at the finest level, `σ̂² = Σ w r² / (Σ w − 4)`,
//!    `η = ((1−ρ_x)/(1+ρ_x))·((1−ρ_y)/(1+ρ_y))` the effective-sample-size factor of an AR(1)
//!    residual field with lag-one correlations ρ (neighbouring cells are not independent).
//!    Λ is eigen-decomposed in units where yaw is scaled by the RMS radius of `b`'s cells
//!    (so every eigenvalue is an inverse squared metre); eigenvalues with `1/√λ` above
//!    `max_sigma_m` or below `relative_eigen_floor·λ_max` are set to zero: flat seafloor and
//!    the crest direction of ripples stay uninformative instead of falsely certain.
//! 4. **Validation**, each with a reason: no/low overlap, best offset on the search-window
//!    edge, residual RMS too high, no informative horizontal direction (featureless), an
//!    ambiguous minimum, and a Mahalanobis gate (χ², 99.9 %, in the informative subspace)
//!    against the prior's covariance when one is given.
//!
//! [`register`] runs these as named steps, each in the file named for its idea:
//! `search.rs` (the exhaustive offset search), `gauss_newton.rs` (residuals, normal
//! equations, coarse-to-fine refinement, subspace re-convergence), `information.rs` (Λ, its
//! truncation [`Spectrum`], per-axis σ), `ambiguity.rs` (second minima, distinctiveness) and
//! `gate.rs` (the Mahalanobis gate and the decision).

mod ambiguity;
mod gate;
mod gauss_newton;
mod information;
mod search;

pub use ambiguity::{distinctiveness_of, second_minimum};
pub use information::{Spectrum, effective_sample_factor, horizontal_information};
pub use search::{SearchMap, best_offset, check_search_memory, search};

use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use nalgebra::Matrix4;
use serde::{Deserialize, Serialize};

/// Registration parameters (`[slam.registration]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationParams {
    /// Half-width of the horizontal search window around the prior, m.
    pub search_radius_m: f64,
    /// Gauss–Newton iterations per pyramid level.
    pub max_iterations: usize,
    /// Huber threshold in units of the robust residual σ.
    pub huber_k: f64,
    /// Minimum overlap, as a fraction of the smaller submap's cells.
    pub min_overlap_fraction: f64,
    /// Minimum overlapping cells at the finest level.
    pub min_overlap_cells: usize,
    /// Maximum residual RMS after alignment, m.
    pub max_residual_rms_m: f64,
    /// Minimum distinctiveness `(s₂ − s₁)/s₂` of the best search minimum.
    pub min_distinctiveness: f64,
    /// Half-width of the second ambiguity search at the finest level around the refined
    /// offset, m (0: off). Coarse levels alias short-wavelength texture (ripples), so a pair
    /// can refine onto the wrong crest with no second minimum visible at the coarse level.
    pub fine_ambiguity_radius_m: f64,
    /// Directions whose 1-σ exceeds this are treated as unobserved, m.
    pub max_sigma_m: f64,
    /// Eigenvalues below this fraction of the largest are treated as unobserved.
    pub relative_eigen_floor: f64,
    /// No direction is reported more certain than this 1-σ (unmodelled errors), m.
    pub min_sigma_m: f64,
    /// Estimate yaw; when false (the default) links are 3-DoF translations and heading is
    /// left to the attitude sensor like roll and pitch.
    pub estimate_yaw: bool,
    /// A direction is observed only when its (noise-free) information exceeds this many
    /// standard deviations of that information's estimate on a featureless floor.
    pub min_signal_to_noise: f64,
    /// Chi-square probability of the Mahalanobis gate against the prior.
    pub gate_probability: f64,
}

impl RegistrationParams {
    /// An overlap of `cells` finest cells, a fraction `fraction` of the smaller submap's, is
    /// enough to register on (`min_overlap_cells`, `min_overlap_fraction`).
    pub fn overlap_enough(&self, cells: usize, fraction: f64) -> bool {
        cells >= self.min_overlap_cells && fraction >= self.min_overlap_fraction
    }
}

impl Default for RegistrationParams {
    fn default() -> Self {
        RegistrationParams {
            search_radius_m: 3.0,
            max_iterations: 12,
            huber_k: 1.345,
            min_overlap_fraction: 0.25,
            min_overlap_cells: 200,
            max_residual_rms_m: 0.10,
            min_distinctiveness: 0.3,
            fine_ambiguity_radius_m: 1.0,
            max_sigma_m: 0.25,
            relative_eigen_floor: 1e-6,
            min_sigma_m: 0.01,
            min_signal_to_noise: 4.0,
            estimate_yaw: false,
            gate_probability: 0.999,
        }
    }
}

/// Why a link was accepted or rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkReason {
    /// All checks passed.
    Accepted,
    /// No offset in the search window had enough overlap.
    NoOverlap,
    /// The aligned overlap is below `min_overlap_fraction` / `min_overlap_cells`.
    LowOverlap,
    /// The best offset lies on the edge of the search window (the true one may be outside).
    SearchBoundary,
    /// Residual RMS above `max_residual_rms_m`.
    HighResidual,
    /// No horizontal direction is constrained by the terrain.
    Featureless,
    /// A second minimum is nearly as good as the best.
    Ambiguous,
    /// The estimate is inconsistent with the prior (Mahalanobis gate).
    InconsistentWithPrior,
    /// The session's solution contradicts the link (its residual there is beyond 3σ of its
    /// rank): the graph rejected it.
    InconsistentWithSolution,
}

impl LinkReason {
    /// The reason as written in links.csv.
    pub fn as_str(&self) -> &'static str {
        match self {
            LinkReason::Accepted => "accepted",
            LinkReason::NoOverlap => "no_overlap",
            LinkReason::LowOverlap => "low_overlap",
            LinkReason::SearchBoundary => "search_boundary",
            LinkReason::HighResidual => "high_residual",
            LinkReason::Featureless => "featureless",
            LinkReason::Ambiguous => "ambiguous",
            LinkReason::InconsistentWithPrior => "inconsistent_with_prior",
            LinkReason::InconsistentWithSolution => "inconsistent_with_solution",
        }
    }
}

/// A submap surface as a pyramid, level 0 finest, each level twice coarser.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// Height fields in the submap's level frame.
    pub levels: Vec<HeightField>,
}

impl Surface {
    /// Build a pyramid of `levels` levels from the finest field.
    pub fn from_finest(finest: HeightField, levels: usize) -> Surface {
        let mut v = vec![finest];
        for _ in 1..levels.max(1) {
            if let Some(last) = v.last() {
                let next = last.coarsen(2);
                v.push(next);
            }
        }
        Surface { levels: v }
    }

    /// Finest level.
    pub fn finest(&self) -> Option<&HeightField> {
        self.levels.first()
    }
}

/// The starting point of a registration and the prior it is gated against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// Initial `a_from_b` (the current estimate); unobserved directions stay here.
    pub a_from_b: Pose4,
    /// Gate: an independent prior (usually dead reckoning) and its covariance in
    /// `[x, y, z, yaw]`; enables the Mahalanobis gate.
    pub gate: Option<(Pose4, Matrix4<f64>)>,
}

/// The outcome of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Estimated `a_from_b` (level frames); unobserved directions stay at the prior.
    pub a_from_b: Pose4,
    /// Information matrix of `[x, y, z, yaw]` (rank-deficient where unobserved).
    pub information: Matrix4<f64>,
    /// Pseudo-inverse of the information.
    pub covariance: Matrix4<f64>,
    /// 1-σ per axis; infinite for axes with a component in the unobserved subspace.
    pub sigma: [f64; 4],
    /// Rank of the information.
    pub rank: usize,
    /// Robust residual RMS at the finest level, m.
    pub residual_rms_m: f64,
    /// Overlapping cells / cells of the smaller submap, at the finest level.
    pub overlap_fraction: f64,
    /// Overlapping cells at the finest level.
    pub overlap_cells: usize,
    /// Best search score (variance of the height difference), m².
    pub best_score_m2: f64,
    /// Second-best qualifying minimum, m² (infinite when none).
    pub second_score_m2: f64,
    /// `(s₂ − s₁)/s₂`.
    pub distinctiveness: f64,
    /// Where the second minimum that decided `distinctiveness` lies, as an `a_from_b` to
    /// register from (`None` without one): a caller can refine it and compare the two fits.
    pub rival_a_from_b: Option<Pose4>,
    /// Squared Mahalanobis distance to the prior in the informative subspace (NaN without).
    pub mahalanobis2: f64,
    /// Gauss–Newton iterations, all levels.
    pub iterations: usize,
    /// The decision.
    pub reason: LinkReason,
}

impl Registration {
    /// True when accepted.
    pub fn accepted(&self) -> bool {
        self.reason == LinkReason::Accepted
    }

    /// A registration that ended with `reason` before producing an estimate: the prior's
    /// pose, no information.
    pub(crate) fn failed(prior: &Prior, reason: LinkReason) -> Registration {
        Registration {
            a_from_b: prior.a_from_b,
            information: Matrix4::zeros(),
            covariance: Matrix4::zeros(),
            sigma: [f64::INFINITY; 4],
            rank: 0,
            residual_rms_m: f64::NAN,
            overlap_fraction: 0.0,
            overlap_cells: 0,
            best_score_m2: f64::NAN,
            second_score_m2: f64::NAN,
            distinctiveness: f64::NAN,
            rival_a_from_b: None,
            mahalanobis2: f64::NAN,
            iterations: 0,
            reason,
        }
    }
}

impl Registration {
    /// Add an independent horizontal error of covariance `s` (m², north/east of the level
    /// frame) to the link: `Λ ← Λ(I + SΛ)⁻¹` (the information of the sum), σ and covariance
    /// grown on the observed axes.
    pub fn add_horizontal_covariance(&mut self, s: &nalgebra::Matrix2<f64>) {
        let mut s4 = Matrix4::zeros();
        s4.fixed_view_mut::<2, 2>(0, 0).copy_from(s);
        if !s4.iter().all(|v| v.is_finite()) {
            return;
        }
        let Some(inv) = (Matrix4::identity() + s4 * self.information).try_inverse() else {
            return;
        };
        let info = self.information * inv;
        self.information = 0.5 * (info + info.transpose());
        for k in 0..2 {
            if self.sigma[k].is_finite() {
                self.sigma[k] = (self.sigma[k].powi(2) + s4[(k, k)]).sqrt();
                self.covariance[(k, k)] += s4[(k, k)];
            }
        }
        if self.sigma[0].is_finite() && self.sigma[1].is_finite() {
            self.covariance[(0, 1)] += s4[(0, 1)];
            self.covariance[(1, 0)] += s4[(1, 0)];
        }
    }
}

/// Overlap (cells, fraction of the smaller submap's cells) and robust residual RMS of the
/// finest level's normal equations `nm`.
fn overlap_and_rms(
    a0: &HeightField,
    b0: &HeightField,
    nm: &gauss_newton::Normal,
) -> (usize, f64, f64) {
    let overlap_cells = nm.n;
    let smaller = a0.valid_cells().min(b0.valid_cells()).max(1);
    let overlap_fraction = overlap_cells as f64 / smaller as f64;
    let residual_rms_m = if nm.wsum > 0.0 {
        (nm.wrr / nm.wsum).sqrt()
    } else {
        f64::NAN
    };
    (overlap_cells, overlap_fraction, residual_rms_m)
}

/// Register surface `b` to surface `a`, starting from `prior` (a_from_b in level frames).
pub fn register(a: &Surface, b: &Surface, prior: &Prior, p: &RegistrationParams) -> Registration {
    let levels = a.levels.len().min(b.levels.len());
    if levels == 0 {
        return Registration::failed(prior, LinkReason::NoOverlap);
    }
    let (Some(a0), Some(b0)) = (a.levels.first(), b.levels.first()) else {
        return Registration::failed(prior, LinkReason::NoOverlap);
    };
    // 1. Global search at the coarsest level.
    let top = levels - 1;
    let (map, best) =
        search::coarse_search(&a.levels[top], &b.levels[top], top, &prior.a_from_b, p);
    let Some((bi, bj)) = best else {
        return Registration::failed(prior, LinkReason::NoOverlap);
    };
    let best_score = map.at(bi, bj);
    let start = Pose4 {
        x_m: prior.a_from_b.x_m + bi as f64 * map.cell_m,
        y_m: prior.a_from_b.y_m + bj as f64 * map.cell_m,
        ..prior.a_from_b
    };

    // 2. Coarse-to-fine robust Gauss–Newton.
    let rho = gauss_newton::rms_radius(b0);
    let (th, mut iterations, last) = gauss_newton::refine(a, b, levels, start, rho, p);
    let Some(fin) = last else {
        return Registration::failed(prior, LinkReason::NoOverlap);
    };
    let (overlap_cells, overlap_fraction, residual_rms_m) = overlap_and_rms(a0, b0, &fin.normal);

    // 3. Information; unobserved directions stay at the prior, observed ones re-converge.
    let b_pts = gauss_newton::cell_points(b0, &fin.cells);
    let spec = information::link_information(a0, b0, &fin, &b_pts, &th, rho, p);
    let information = spec.information();
    let covariance = spec.pinv();
    let proj = spec.projector();
    let th = gauss_newton::hold_unobserved_at_prior(&th, &prior.a_from_b, &proj);
    let (th, n) = gauss_newton::reconverge_in_subspace(a0, &b_pts, th, &spec, rho, fin.sigma, p);
    iterations += n;
    let sigma = information::sigma_per_axis(&covariance, &proj);

    // 4. Ambiguity: best qualifying local minimum separated along an observable direction.
    let informative = ambiguity::informative_directions(&information, p.max_sigma_m);
    let coarse = (&map, &prior.a_from_b);
    let amb = ambiguity::assess(coarse, (bi, bj), best_score, &informative, (a0, b0), &th, p);

    // 5. Validation.
    let (mahalanobis2, gate_fail) =
        gate::mahalanobis_gate(&spec, &th, prior.gate, &covariance, p.gate_probability);
    let checks = gate::Checks {
        overlap_cells,
        overlap_fraction,
        horizontal_rank: informative.len(),
        search_radius_cells: map.radius_cells,
        on_edge: gate::on_search_edge(&map, (bi, bj), &informative),
        residual_rms_m,
        distinctiveness: amb.distinctiveness,
        gate_fail,
    };
    Registration {
        a_from_b: th,
        information,
        covariance,
        sigma,
        rank: spec.rank(),
        residual_rms_m,
        overlap_fraction,
        overlap_cells,
        best_score_m2: amb.best_score_m2,
        second_score_m2: amb.second_score_m2,
        distinctiveness: amb.distinctiveness,
        rival_a_from_b: amb.rival(),
        mahalanobis2,
        iterations,
        reason: gate::decide(&checks, p),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{SymmetricEigen, Vector4};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use seachange_core::chi2::chi2_quantile;
    use seachange_core::memory::MemoryBudget;

    /// Non-periodic textured terrain: incommensurate waves in several directions + bumps.
    pub(crate) fn textured(x: f64, y: f64) -> f64 {
        let mut z = 20.0 + 0.02 * x - 0.01 * y;
        let waves = [
            (0.15, 3.1, 0.3, 0.0),
            (0.10, 4.7, 1.4, 1.0),
            (0.08, 2.3, 2.2, 2.0),
            (0.05, 1.7, 0.9, 0.5),
        ];
        for (amp, lam, dir, ph) in waves {
            let (s, c): (f64, f64) = f64::sin_cos(dir);
            z += amp * (2.0 * std::f64::consts::PI * (c * x + s * y) / lam + ph).sin();
        }
        for (cx, cy, a, w) in [
            (3.0, -2.0, 0.4, 1.5),
            (-4.0, 5.0, -0.3, 2.0),
            (8.0, 7.0, 0.5, 1.2),
        ] {
            let d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
            z += a * (-d2 / (2.0 * w * w)).exp();
        }
        z
    }

    /// Points of a square patch of the world terrain, seen from a level frame at `origin`
    /// rotated by `yaw` (p_world = origin + Rz(yaw) p_frame).
    pub(crate) fn patch(
        f: &dyn Fn(f64, f64) -> f64,
        center: [f64; 2],
        half_m: f64,
        origin: [f64; 3],
        yaw: f64,
        noise_m: f64,
        seed: u64,
    ) -> Vec<[f32; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let step = 0.05;
        let n = (2.0 * half_m / step) as i64;
        let (s, c) = yaw.sin_cos();
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let x = center[0] - half_m + (i as f64 + rng.r#gen::<f64>()) * step;
                let y = center[1] - half_m + (j as f64 + rng.r#gen::<f64>()) * step;
                let z = f(x, y) + noise_m * (rng.r#gen::<f64>() - 0.5) * 3.464;
                let (dx, dy, dz) = (x - origin[0], y - origin[1], z - origin[2]);
                v.push([
                    (c * dx + s * dy) as f32,
                    (-s * dx + c * dy) as f32,
                    dz as f32,
                ]);
            }
        }
        v
    }

    pub(crate) fn surface(pts: &[[f32; 3]]) -> Surface {
        Surface::from_finest(HeightField::from_points(pts.iter(), 0.1).unwrap(), 3)
    }

    /// `a` around the origin, `b` the same textured terrain seen from a frame at
    /// (4, 3, 0.5), and that frame as the true `a_from_b`.
    pub(crate) fn shifted_pair() -> (Surface, Surface, Pose4) {
        let a = surface(&patch(&textured, [0.0, 0.0], 8.0, [0.0; 3], 0.0, 0.003, 1));
        let b = surface(&patch(
            &textured,
            [3.0, 2.0],
            8.0,
            [4.0, 3.0, 0.5],
            0.0,
            0.003,
            2,
        ));
        (a, b, Pose4::translation(4.0, 3.0, 0.5))
    }

    struct Case {
        a: Surface,
        b: Surface,
        truth: Pose4,
    }

    fn case(f: &dyn Fn(f64, f64) -> f64, yaw_b: f64, noise: f64) -> Case {
        let oa = [0.0, 0.0, 0.0];
        let ob = [4.0, 3.0, 0.5];
        let a = patch(f, [0.0, 0.0], 10.0, oa, 0.0, noise, 1);
        let b = patch(f, [3.0, 2.0], 10.0, ob, yaw_b, noise, 2);
        Case {
            a: surface(&a),
            b: surface(&b),
            truth: Pose4 {
                x_m: ob[0],
                y_m: ob[1],
                z_m: ob[2],
                yaw_rad: yaw_b,
            },
        }
    }

    #[test]
    fn textured_offset_recovered_from_2m_error() {
        let c = case(&textured, 0.004, 0.005);
        let prior = Prior {
            a_from_b: Pose4 {
                x_m: c.truth.x_m + 1.6,
                y_m: c.truth.y_m - 1.2,
                z_m: c.truth.z_m + 0.1,
                yaw_rad: 0.0,
            },
            gate: None,
        };
        let yaw = RegistrationParams {
            estimate_yaw: true,
            ..RegistrationParams::default()
        };
        let r = register(&c.a, &c.b, &prior, &yaw);
        let e = r.a_from_b.difference(&c.truth);
        assert_eq!(r.reason, LinkReason::Accepted, "{r:?}");
        assert!(e[0].hypot(e[1]) < 0.01, "horizontal error {e} {r:?}");
        assert!(e[2].abs() < 0.01 && e[3].abs() < 1e-3, "{e}");
        assert_eq!(r.rank, 4);
        assert!(
            r.sigma.iter().all(|s| s.is_finite() && *s < 0.05),
            "{:?}",
            r.sigma
        );
        assert!(r.residual_rms_m < 0.02);
    }

    #[test]
    fn ripples_leave_crest_direction_uninformative() {
        // Ripples with crests along y (height varies with x only), plus a non-periodic ridge.
        let ripple = |x: f64, _y: f64| {
            20.0 + 0.1 * (2.0 * std::f64::consts::PI * x / 1.3).sin()
                + 0.3 * (-(x - 2.0) * (x - 2.0) / 8.0).exp()
        };
        let c = case(&ripple, 0.0, 0.003);
        let prior = Prior {
            a_from_b: Pose4 {
                x_m: c.truth.x_m + 0.3,
                y_m: c.truth.y_m + 0.7,
                ..c.truth
            },
            gate: None,
        };
        let r = register(&c.a, &c.b, &prior, &RegistrationParams::default());
        // x observed, y (along the crests) and yaw not.
        let e = r.a_from_b.difference(&c.truth);
        assert!(e[0].abs() < 0.01, "{e} {r:?}");
        assert!(
            (r.a_from_b.y_m - prior.a_from_b.y_m).abs() < 1e-3,
            "y stays at prior: {r:?}"
        );
        assert!(
            r.sigma[0].is_finite() && r.sigma[1].is_infinite(),
            "{:?}",
            r.sigma
        );
        let eig = SymmetricEigen::new(r.information).eigenvalues;
        let zeros = eig.iter().filter(|l| l.abs() < 1e-9).count();
        assert!(zeros >= 1, "{eig}");
        // Horizontally (z, yaw marginalised): x well constrained, y (along the crests) not.
        let h = horizontal_information(&r.information);
        assert!(h[(0, 0)] > 5e3 && h[(1, 1)].abs() < 1e-6 * h[(0, 0)], "{h}");
        assert_eq!(r.reason, LinkReason::Accepted, "{r:?}");
    }

    #[test]
    fn flat_terrain_is_rejected_as_featureless() {
        let flat = |x: f64, y: f64| 20.0 + 0.01 * x + 0.02 * y;
        let c = case(&flat, 0.0, 0.005);
        let prior = Prior {
            a_from_b: Pose4 {
                x_m: c.truth.x_m + 1.0,
                ..c.truth
            },
            gate: None,
        };
        let r = register(&c.a, &c.b, &prior, &RegistrationParams::default());
        assert_eq!(r.reason, LinkReason::Featureless, "{r:?}");
        assert!(r.sigma[0].is_infinite() && r.sigma[1].is_infinite());
        // No horizontal direction is constrained once z and yaw are marginalised.
        let h = horizontal_information(&r.information);
        assert!(h.norm() < 1.0, "{h}");
    }

    #[test]
    fn periodic_terrain_is_ambiguous() {
        let egg = |x: f64, y: f64| {
            let w = 2.0 * std::f64::consts::PI / 1.6;
            20.0 + 0.1 * (w * x).sin() * (w * y).sin()
        };
        let c = case(&egg, 0.0, 0.003);
        let prior = Prior {
            a_from_b: Pose4 {
                x_m: c.truth.x_m + 0.5,
                y_m: c.truth.y_m - 0.3,
                ..c.truth
            },
            gate: None,
        };
        let r = register(&c.a, &c.b, &prior, &RegistrationParams::default());
        assert_eq!(r.reason, LinkReason::Ambiguous, "{r:?}");
        // The same pair on textured terrain is distinctive.
        let t = case(&textured, 0.0, 0.003);
        let r = register(&t.a, &t.b, &prior, &RegistrationParams::default());
        assert!(r.distinctiveness > 0.5, "{r:?}");
    }

    /// A pair refined onto the wrong crest of short ripples (here forced: no coarse search, a
    /// prior one wavelength off across the crests) has no second minimum at the coarse level,
    /// so without the finest-level search it is accepted one wavelength off; the finest-level
    /// search sees the better-fitting crest next to it and rejects the pair as ambiguous.
    #[test]
    fn wrong_crest_of_short_ripples_is_caught_at_the_finest_level() {
        let lambda = 0.55;
        let (dx, dy) = (0.8, 0.6); // across-crest unit vector
        let ripples = move |x: f64, y: f64| {
            let w = 2.0 * std::f64::consts::PI / lambda;
            20.0 + 0.01 * (textured(x, y) - 20.0) + 0.05 * (w * (dx * x + dy * y)).sin()
        };
        let c = case(&ripples, 0.0, 0.003);
        let off = |k: f64| Prior {
            a_from_b: Pose4 {
                x_m: c.truth.x_m + k * lambda * dx,
                y_m: c.truth.y_m + k * lambda * dy,
                ..c.truth
            },
            gate: None,
        };
        let no_search = RegistrationParams {
            search_radius_m: 0.0,
            fine_ambiguity_radius_m: 0.0,
            ..RegistrationParams::default()
        };
        let r0 = register(&c.a, &c.b, &off(1.0), &no_search);
        let err = (r0.a_from_b.x_m - c.truth.x_m).hypot(r0.a_from_b.y_m - c.truth.y_m);
        assert_eq!(r0.reason, LinkReason::Accepted, "{r0:?}");
        assert!(err > 0.4, "not on the wrong crest: {err}");
        let with_fine = RegistrationParams {
            search_radius_m: 0.0,
            ..RegistrationParams::default()
        };
        let r = register(&c.a, &c.b, &off(1.0), &with_fine);
        assert_eq!(r.reason, LinkReason::Ambiguous, "{r:?}");
        assert!(r.second_score_m2 < r.best_score_m2, "{r:?}");
    }

    #[test]
    fn gate_rejects_registration_far_from_a_confident_prior() {
        let c = case(&textured, 0.0, 0.003);
        let mut prior = Prior {
            a_from_b: Pose4 {
                x_m: c.truth.x_m + 1.0,
                ..c.truth
            },
            gate: Some((
                c.truth.compose(&Pose4::translation(1.0, 0.0, 0.0)),
                Matrix4::from_diagonal(&Vector4::new(0.01, 0.01, 0.01, 1e-6)),
            )),
        };
        let r = register(&c.a, &c.b, &prior, &RegistrationParams::default());
        assert_eq!(r.reason, LinkReason::InconsistentWithPrior, "{r:?}");
        assert!(r.mahalanobis2 > 50.0);
        prior.gate = Some((
            prior.a_from_b,
            Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 0.01, 1e-6)),
        ));
        let r = register(&c.a, &c.b, &prior, &RegistrationParams::default());
        assert_eq!(r.reason, LinkReason::Accepted, "{r:?}");
    }

    #[test]
    fn disjoint_patches_have_low_or_no_overlap() {
        let a = surface(&patch(&textured, [0.0, 0.0], 5.0, [0.0; 3], 0.0, 0.0, 1));
        let b = surface(&patch(
            &textured,
            [30.0, 0.0],
            5.0,
            [30.0, 0.0, 0.0],
            0.0,
            0.0,
            2,
        ));
        let prior = Prior {
            a_from_b: Pose4::translation(30.0, 0.0, 0.0),
            gate: None,
        };
        let r = register(&a, &b, &prior, &RegistrationParams::default());
        assert!(matches!(
            r.reason,
            LinkReason::NoOverlap | LinkReason::LowOverlap
        ));
    }

    #[test]
    fn search_memory_is_bounded_by_the_budget() {
        let p = RegistrationParams::default();
        let budget = MemoryBudget::bytes(64 << 20);
        assert!(check_search_memory(&p, 0.1, 3, 4, &budget).is_ok());
        let wide = RegistrationParams {
            search_radius_m: 50.0,
            ..p
        };
        // 50 m at 0.01 m × 4 = 0.04 m cells: 2501² offsets × 2 × 4 threads × 8 B = 400 MB.
        let e = check_search_memory(&wide, 0.01, 3, 4, &budget)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("2501 × 2501 offsets (search_radius_m = 50 m"),
            "{e}"
        );
        assert!(e.contains("above the memory budget of 64.0 MiB"), "{e}");
        assert!(
            e.contains("use a smaller [slam.registration] search_radius_m"),
            "{e}"
        );
    }

    #[test]
    fn gate_threshold_is_the_exact_quantile() {
        // The former table's 99.9 % points, now exact for any probability.
        assert!((chi2_quantile(2, 0.999) - 13.8155).abs() < 1e-4);
        assert!(chi2_quantile(1, 0.95) < chi2_quantile(1, 0.97));
        assert!(chi2_quantile(1, 0.97) < chi2_quantile(1, 0.99));
    }
}
