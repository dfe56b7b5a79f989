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

use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use nalgebra::{Matrix2, Matrix4, SymmetricEigen, Vector2, Vector4};
use rayon::prelude::*;
use seachange_core::chi2::chi2_quantile;
use seachange_core::memory::{MemoryBudget, MemoryError, array_bytes};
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

    fn failed(prior: &Prior, reason: LinkReason) -> Registration {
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

/// Horizontal information with z and yaw marginalised (Schur complement of the `[z, yaw]`
/// block, pseudo-inverted): a sloping plane constrains a mix of x, y and z, and yaw about
/// the submap's centroid mixes with translation, but neither constrains a horizontal
/// direction on its own.
pub fn horizontal_information(information: &Matrix4<f64>) -> Matrix2<f64> {
    let ixx = information.fixed_view::<2, 2>(0, 0).into_owned();
    let ixo = information.fixed_view::<2, 2>(0, 2).into_owned();
    let ioo = information.fixed_view::<2, 2>(2, 2).into_owned();
    let e = SymmetricEigen::new(ioo);
    let lmax = e.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let inv = e.eigenvalues.map(|l| {
        if l > 1e-12 * lmax && l > 0.0 {
            1.0 / l
        } else {
            0.0
        }
    });
    let pinv = e.eigenvectors * Matrix2::from_diagonal(&inv) * e.eigenvectors.transpose();
    let h = ixx - ixo * pinv * ixo.transpose();
    (h + h.transpose()) * 0.5
}

/// Check the memory of the exhaustive offset searches against `budget`: per registration
/// (one per worker thread) a score map of (2r + 1)² offsets and the second surface resampled
/// on a lattice at least as large, r = radius / cell, for the coarse search
/// (`search_radius_m` at the coarsest of `levels` levels of `cell_m`) and the fine ambiguity
/// search (`fine_ambiguity_radius_m` at `cell_m`).
pub fn check_search_memory(
    p: &RegistrationParams,
    cell_m: f64,
    levels: usize,
    threads: usize,
    budget: &MemoryBudget,
) -> Result<(), MemoryError> {
    let coarse_m = cell_m * f64::from(1u32 << levels.saturating_sub(1).min(31));
    for (key, radius_m, cell, level) in [
        ("search_radius_m", p.search_radius_m, coarse_m, "coarsest"),
        (
            "fine_ambiguity_radius_m",
            p.fine_ambiguity_radius_m,
            cell_m,
            "finest",
        ),
    ] {
        let side = 2.0 * (radius_m / cell).round() + 1.0;
        let bytes = array_bytes(2.0 * side * side * threads.max(1) as f64, 8);
        budget.check(
            &format!(
                "slam registration search: {side:.0} × {side:.0} offsets ({key} = {radius_m} m at the {level} cell {cell} m) × 2 arrays × {threads} threads"
            ),
            bytes,
            &format!("use a smaller [slam.registration] {key} or a larger [slam.submaps] cell_m"),
        )?;
    }
    Ok(())
}

/// The exhaustive search: score map over integer-cell offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchMap {
    /// Half-width of the map, cells.
    pub radius_cells: i64,
    /// Cell size of the searched level, m.
    pub cell_m: f64,
    /// Scores `(2r + 1)²`, row-major over `(i, j) ∈ [−r, r]²` (NaN: too little overlap), m².
    pub score: Vec<f64>,
}

impl SearchMap {
    /// Score at offset `(i, j)` cells, NaN outside the map.
    pub fn at(&self, i: i64, j: i64) -> f64 {
        let w = 2 * self.radius_cells + 1;
        if i.abs() > self.radius_cells || j.abs() > self.radius_cells {
            return f64::NAN;
        }
        self.score[((i + self.radius_cells) * w + (j + self.radius_cells)) as usize]
    }
}

impl SearchMap {
    /// The lowest score within one cell of the centre (the refined offset), if any.
    pub fn best_near_centre(&self) -> Option<(i64, i64, f64)> {
        let mut best: Option<(i64, i64, f64)> = None;
        for i in -1..=1 {
            for j in -1..=1 {
                let s = self.at(i, j);
                if s.is_finite() && best.is_none_or(|(_, _, b)| s < b) {
                    best = Some((i, j, s));
                }
            }
        }
        best
    }
}

/// The lowest local minimum of `map` (lower than its 8 neighbours) separated from `best` by
/// more than 1.5 cells along an observable direction (`informative`, unit vectors).
pub fn second_minimum(map: &SearchMap, best: (i64, i64), informative: &[Vector2<f64>]) -> f64 {
    let rad = map.radius_cells;
    let mut second = f64::INFINITY;
    for i in -rad..=rad {
        for j in -rad..=rad {
            let s = map.at(i, j);
            if !s.is_finite() || (i, j) == best {
                continue;
            }
            let is_min = (-1..=1).all(|di| {
                (-1..=1).all(|dj| {
                    let t = map.at(i + di, j + dj);
                    (di == 0 && dj == 0) || !(t.is_finite() && t < s)
                })
            });
            if !is_min {
                continue;
            }
            let dv = Vector2::new((i - best.0) as f64, (j - best.1) as f64) * map.cell_m;
            let along: f64 = informative
                .iter()
                .map(|u| u.dot(&dv).powi(2))
                .sum::<f64>()
                .sqrt();
            if along > 1.5 * map.cell_m {
                second = second.min(s);
            }
        }
    }
    second
}

/// `(s₂ − s₁)/s₂`, 1 when there is no second minimum.
pub fn distinctiveness_of(best: f64, second: f64) -> f64 {
    if second.is_finite() && second > 0.0 {
        ((second - best) / second).max(0.0)
    } else {
        1.0
    }
}

/// Score map of `b` (under `prior`) shifted against `a` by every integer-cell offset within
/// `radius_m`: the variance of the height difference over the overlap (at least `min_n`
/// cells; every `stride`-th row and column of `a`), blind to a vertical offset.
pub fn search(
    a: &HeightField,
    b: &HeightField,
    prior: &Pose4,
    radius_m: f64,
    min_n: usize,
    stride: usize,
) -> SearchMap {
    let rad = (radius_m / a.cell_m).round().max(0.0) as i64;
    let (ra, ca) = (a.rows as i64, a.cols as i64);
    let (er, ec) = (ra + 2 * rad, ca + 2 * rad);
    // b resampled at the centres of a's lattice extended by `rad` cells, in a's z.
    let inv = prior.inverse();
    let mut bres = vec![f64::NAN; (er * ec) as usize];
    for r in 0..er {
        for c in 0..ec {
            let x = a.x0_m + ((r - rad) as f64 + 0.5) * a.cell_m;
            let y = a.y0_m + ((c - rad) as f64 + 0.5) * a.cell_m;
            let pb = inv.apply(&[x, y, 0.0]);
            if let Some(s) = b.sample(pb[0], pb[1]) {
                bres[(r * ec + c) as usize] = s.z_m + prior.z_m;
            }
        }
    }
    let st = stride.max(1);
    let cells: Vec<(i64, i64, f64)> = (0..ra)
        .step_by(st)
        .flat_map(|r| (0..ca).step_by(st).map(move |c| (r, c)))
        .filter_map(|(r, c)| {
            let z = a.z_m[(r * ca + c) as usize];
            z.is_finite().then_some((r, c, z))
        })
        .collect();
    // Offsets are independent: rows of the score map run in parallel (thread-count free).
    let score_at = |i: i64, j: i64| {
        // b shifted by (i, j) cells: b's lattice cell (r − i, c − j) lands on a's (r, c).
        let (mut n, mut s1, mut s2) = (0usize, 0.0, 0.0);
        for &(r, c, za) in &cells {
            let zb = bres[((r - i + rad) * ec + c - j + rad) as usize];
            if zb.is_finite() {
                let d = za - zb;
                n += 1;
                s1 += d;
                s2 += d * d;
            }
        }
        if n >= min_n.max(3) {
            let nf = n as f64;
            ((s2 - s1 * s1 / nf) / nf).max(0.0)
        } else {
            f64::NAN
        }
    };
    let score: Vec<f64> = (-rad..=rad)
        .into_par_iter()
        .flat_map_iter(|i| {
            (-rad..=rad)
                .map(move |j| score_at(i, j))
                .collect::<Vec<_>>()
        })
        .collect();
    SearchMap {
        radius_cells: rad,
        cell_m: a.cell_m,
        score,
    }
}

/// Residuals with Jacobians, `None` off the target surface.
type Residuals = Vec<Option<(f64, Vector4<f64>)>>;
/// The finest level's normal equations, robust σ, residuals and their cell indices.
type FinalLevel = (Normal, f64, Residuals, Vec<usize>);

/// Per-iteration normal equations of the height-field residuals.
struct Normal {
    h: Matrix4<f64>,
    g: Vector4<f64>,
    wrr: f64,
    wsum: f64,
    n: usize,
}

/// Cross-gradient normal matrix `Σ w ½(J_a J_bᵀ + J_b J_aᵀ)`: `J_a` uses a's gradient at the
/// transformed point, `J_b` b's own gradient at the point (rotated into a). Their noises are
/// independent, so the expectation is the noise-free `E[J Jᵀ]`. `spread` is the standard
/// deviation `√n · v_g` of a horizontal entry when the terrain is flat (`v_g` the per-axis
/// gradient-noise variance, from `E|g_a − g_b|² = 4 v_g`).
struct Cross {
    h: Matrix4<f64>,
    spread: f64,
}

fn cross_normal(
    a: &HeightField,
    b: &HeightField,
    pts: &[[f64; 3]],
    th: &Pose4,
    sigma: f64,
    k: f64,
    yaw: bool,
) -> Cross {
    let (s, c) = th.yaw_rad.sin_cos();
    let thr = k * sigma;
    let mut h = Matrix4::zeros();
    let (mut dg2, mut n) = (0.0, 0usize);
    for p in pts {
        let Some(sb) = b.sample(p[0], p[1]) else {
            continue;
        };
        let xr = c * p[0] - s * p[1];
        let yr = s * p[0] + c * p[1];
        let Some(sa) = a.sample(xr + th.x_m, yr + th.y_m) else {
            continue;
        };
        let r = p[2] + th.z_m - sa.z_m;
        let w = if thr.is_nan() || thr <= 0.0 || r.abs() <= thr {
            1.0
        } else {
            thr / r.abs()
        };
        let gbx = c * sb.dz_dx - s * sb.dz_dy;
        let gby = s * sb.dz_dx + c * sb.dz_dy;
        let yf = if yaw { 1.0 } else { 0.0 };
        let ja = Vector4::new(
            -sa.dz_dx,
            -sa.dz_dy,
            1.0,
            -yf * (sa.dz_dx * (-yr) + sa.dz_dy * xr),
        );
        let jb = Vector4::new(-gbx, -gby, 1.0, -yf * (gbx * (-yr) + gby * xr));
        h += (ja * jb.transpose() + jb * ja.transpose()) * (0.5 * w);
        dg2 += (sa.dz_dx - gbx).powi(2) + (sa.dz_dy - gby).powi(2);
        n += 1;
    }
    let vg = if n > 0 { dg2 / (4.0 * n as f64) } else { 0.0 };
    Cross {
        h,
        spread: (n as f64).sqrt() * vg,
    }
}

/// Residuals of b's cells against a under θ; `None` entries for cells off a.
fn residuals(
    a: &HeightField,
    pts: &[[f64; 3]],
    th: &Pose4,
    yaw: bool,
) -> Vec<Option<(f64, Vector4<f64>)>> {
    let (s, c) = th.yaw_rad.sin_cos();
    pts.iter()
        .map(|p| {
            let xr = c * p[0] - s * p[1];
            let yr = s * p[0] + c * p[1];
            let smp = a.sample(xr + th.x_m, yr + th.y_m)?;
            let r = p[2] + th.z_m - smp.z_m;
            let jy = if yaw {
                -(smp.dz_dx * (-yr) + smp.dz_dy * xr)
            } else {
                0.0
            };
            let j = Vector4::new(-smp.dz_dx, -smp.dz_dy, 1.0, jy);
            Some((r, j))
        })
        .collect()
}

fn robust_sigma(res: &[Option<(f64, Vector4<f64>)>]) -> f64 {
    let mut a: Vec<f64> = res.iter().flatten().map(|(r, _)| r.abs()).collect();
    if a.is_empty() {
        return f64::NAN;
    }
    let mid = a.len() / 2;
    let (_, m, _) = a.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * *m).max(1e-6)
}

fn normal(res: &[Option<(f64, Vector4<f64>)>], sigma: f64, k: f64) -> Normal {
    let mut nm = Normal {
        h: Matrix4::zeros(),
        g: Vector4::zeros(),
        wrr: 0.0,
        wsum: 0.0,
        n: 0,
    };
    let thr = k * sigma;
    for (r, j) in res.iter().flatten() {
        let w = if r.abs() <= thr { 1.0 } else { thr / r.abs() };
        nm.h += j * j.transpose() * w;
        nm.g += j * (w * r);
        nm.wrr += w * r * r;
        nm.wsum += w;
        nm.n += 1;
    }
    nm
}

/// The truncated eigen-decomposition of an information matrix in scaled units: what the
/// registration reports as observed.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// Scale: θ_scaled = S θ, S = diag(1, 1, 1, rho).
    rho: f64,
    vectors: Matrix4<f64>,
    values: Vector4<f64>,
}

impl Spectrum {
    /// Truncate `h` (`[x, y, z, yaw]`, yaw scaled by `rho` m): eigenvalues with `1/√λ` above
    /// `max_sigma_m` or below `rel_floor·λ_max` become zero, the others are capped at `cap`.
    /// `noise = (F, κ)` (scaled units, same scale as `h`): `F` the standard deviation of each
    /// direction's information estimate; eigenvalues below `κ·uᵀ F u` are unobserved.
    pub fn new(
        h: &Matrix4<f64>,
        rho: f64,
        max_sigma_m: f64,
        rel_floor: f64,
        cap: f64,
        noise: Option<(&Matrix4<f64>, f64)>,
    ) -> Spectrum {
        let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / rho));
        let hs = sinv * h * sinv;
        let hs = (hs + hs.transpose()) * 0.5;
        let eig = SymmetricEigen::new(hs);
        let lmax = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
        let floor = (1.0 / (max_sigma_m * max_sigma_m)).max(rel_floor * lmax);
        let mut values = eig.eigenvalues.map(|l| {
            if l.is_finite() && l > floor && l > 0.0 {
                l.min(cap)
            } else {
                0.0
            }
        });
        if let Some((f, kappa)) = noise {
            for k in 0..4 {
                let u = eig.eigenvectors.column(k);
                let fl = (u.transpose() * f * u)[(0, 0)];
                if eig.eigenvalues[k] <= kappa * fl {
                    values[k] = 0.0;
                }
            }
        }
        Spectrum {
            rho,
            vectors: eig.eigenvectors,
            values,
        }
    }

    fn scale(&self) -> Matrix4<f64> {
        Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, self.rho))
    }

    /// The clamped matrix in unscaled units.
    pub fn information(&self) -> Matrix4<f64> {
        let s = self.scale();
        let hs = self.vectors * Matrix4::from_diagonal(&self.values) * self.vectors.transpose();
        s * hs * s
    }

    /// Pseudo-inverse in unscaled units.
    fn pinv(&self) -> Matrix4<f64> {
        let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / self.rho));
        let inv = self.values.map(|l| if l > 0.0 { 1.0 / l } else { 0.0 });
        let ps = self.vectors * Matrix4::from_diagonal(&inv) * self.vectors.transpose();
        sinv * ps * sinv
    }

    /// Projector onto the informative subspace, unscaled units (S⁻¹ P S).
    fn projector(&self) -> Matrix4<f64> {
        let mask = self.values.map(|l| if l > 0.0 { 1.0 } else { 0.0 });
        let p = self.vectors * Matrix4::from_diagonal(&mask) * self.vectors.transpose();
        let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / self.rho));
        sinv * p * self.scale()
    }

    /// Number of observed directions.
    pub fn rank(&self) -> usize {
        self.values.iter().filter(|&&l| l > 0.0).count()
    }
}

/// Lag-one correlations of the residual field of b's cells along rows and columns.
fn lag_one(
    b: &HeightField,
    cell_of_pt: &[usize],
    res: &[Option<(f64, Vector4<f64>)>],
) -> (f64, f64) {
    let mut grid = vec![f64::NAN; b.rows * b.cols];
    for (k, r) in res.iter().enumerate() {
        if let (Some((v, _)), Some(&i)) = (r, cell_of_pt.get(k)) {
            grid[i] = *v;
        }
    }
    let vals: Vec<f64> = grid.iter().copied().filter(|v| v.is_finite()).collect();
    if vals.len() < 10 {
        return (0.0, 0.0);
    }
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    let var = vals.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / vals.len() as f64;
    if var.is_nan() || var <= 0.0 {
        return (0.0, 0.0);
    }
    let corr = |dr: usize, dc: usize| {
        let (mut s, mut n) = (0.0, 0usize);
        for r in 0..b.rows.saturating_sub(dr) {
            for c in 0..b.cols.saturating_sub(dc) {
                let u = grid[r * b.cols + c];
                let v = grid[(r + dr) * b.cols + c + dc];
                if u.is_finite() && v.is_finite() {
                    s += (u - mean) * (v - mean);
                    n += 1;
                }
            }
        }
        if n == 0 { 0.0 } else { s / n as f64 / var }
    };
    (corr(1, 0), corr(0, 1))
}

/// The effective-sample factor `η = ((1−ρ_x)/(1+ρ_x))·((1−ρ_y)/(1+ρ_y))` of an AR(1) residual
/// field with lag-one correlations `ρ` along rows and columns (each clamped to [0, 0.99]),
/// kept within [10⁻³, 1].
pub fn effective_sample_factor(rho_x: f64, rho_y: f64) -> f64 {
    let eta = |r: f64| {
        let r = r.clamp(0.0, 0.99);
        (1.0 - r) / (1.0 + r)
    };
    (eta(rho_x) * eta(rho_y)).clamp(1e-3, 1.0)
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
    let top = levels - 1;
    let (ac, bc) = (&a.levels[top], &b.levels[top]);
    let scale_cells = (1usize << top).pow(2);
    let min_coarse = (p.min_overlap_cells / scale_cells).max(10);
    let map = search(ac, bc, &prior.a_from_b, p.search_radius_m, min_coarse, 1);
    // Best offset, ties broken toward the prior by a tiny penalty.
    let mut best: Option<(i64, i64, f64)> = None;
    let rad = map.radius_cells;
    for i in -rad..=rad {
        for j in -rad..=rad {
            let s = map.at(i, j);
            if !s.is_finite() {
                continue;
            }
            let pen = s * (1.0 + 1e-9 * (i * i + j * j) as f64) + 1e-15 * (i * i + j * j) as f64;
            if best.is_none_or(|(_, _, bs)| pen < bs) {
                best = Some((i, j, pen));
            }
        }
    }
    let Some((bi, bj, _)) = best else {
        return Registration::failed(prior, LinkReason::NoOverlap);
    };
    let mut best_score = map.at(bi, bj);
    let mut th = Pose4 {
        x_m: prior.a_from_b.x_m + bi as f64 * map.cell_m,
        y_m: prior.a_from_b.y_m + bj as f64 * map.cell_m,
        ..prior.a_from_b
    };

    // Coarse-to-fine robust Gauss–Newton.
    let rho = {
        let pts = b0.cell_points();
        let s: f64 = pts.iter().map(|(q, _)| q[0] * q[0] + q[1] * q[1]).sum();
        (s / pts.len().max(1) as f64).sqrt().max(1.0)
    };
    let mut iterations = 0;
    let mut last: Option<FinalLevel> = None;
    for lvl in (0..levels).rev() {
        let (al, bl) = (&a.levels[lvl], &b.levels[lvl]);
        let idx: Vec<usize> = (0..bl.count.len()).filter(|&i| bl.count[i] > 0).collect();
        let pts: Vec<[f64; 3]> = idx
            .iter()
            .map(|&i| [bl.mx_m[i], bl.my_m[i], bl.zmean_m[i]])
            .collect();
        let mut sigma = f64::NAN;
        for it in 0..p.max_iterations.max(1) {
            let res = residuals(al, &pts, &th, p.estimate_yaw);
            if it == 0 || !sigma.is_finite() {
                sigma = robust_sigma(&res);
            }
            if !sigma.is_finite() {
                break;
            }
            let nm = normal(&res, sigma, p.huber_k);
            iterations += 1;
            if nm.n < 10 {
                break;
            }
            let spec = Spectrum::new(&nm.h, rho, 1e6, 1e-9, f64::INFINITY, None);
            let step = -(spec.pinv() * nm.g);
            th = Pose4::from_vector(&(th.to_vector() + step));
            sigma = robust_sigma(&residuals(al, &pts, &th, p.estimate_yaw));
            let small = step[0].hypot(step[1]).hypot(step[2]) < 1e-5 && step[3].abs() < 1e-7;
            if small {
                break;
            }
        }
        if lvl == 0 {
            let res = residuals(al, &pts, &th, p.estimate_yaw);
            let sg = robust_sigma(&res);
            let nm = normal(&res, sg, p.huber_k);
            last = Some((nm, sg, res, idx));
        }
    }
    let Some((nm, sg_final, res, idx)) = last else {
        return Registration::failed(prior, LinkReason::NoOverlap);
    };
    let overlap_cells = nm.n;
    let smaller = a0.valid_cells().min(b0.valid_cells()).max(1);
    let overlap_fraction = overlap_cells as f64 / smaller as f64;
    let dof = (nm.wsum - 4.0).max(1.0);
    let var = nm.wrr / dof;
    let residual_rms_m = if nm.wsum > 0.0 {
        (nm.wrr / nm.wsum).sqrt()
    } else {
        f64::NAN
    };
    let (rx, ry) = lag_one(b0, &idx, &res);
    let inflation = effective_sample_factor(rx, ry);
    // Signal information from independent gradient estimates of a and b (noise-free in
    // expectation), and the spread of that estimate on a featureless floor.
    let b_pts: Vec<[f64; 3]> = idx
        .iter()
        .map(|&i| [b0.mx_m[i], b0.my_m[i], b0.zmean_m[i]])
        .collect();
    let cross = cross_normal(a0, b0, &b_pts, &th, sg_final, p.huber_k, p.estimate_yaw);
    let scale = if var > 0.0 { inflation / var } else { 0.0 };
    let info_raw = cross.h * scale;
    let fl = cross.spread * scale;
    let noise_floor = Matrix4::from_diagonal(&Vector4::new(fl, fl, 0.0, fl));
    let spec = Spectrum::new(
        &info_raw,
        rho,
        p.max_sigma_m,
        p.relative_eigen_floor,
        1.0 / (p.min_sigma_m * p.min_sigma_m).max(1e-12),
        Some((&noise_floor, p.min_signal_to_noise)),
    );
    let information = spec.information();
    let covariance = spec.pinv();
    let proj = spec.projector();
    // Unobserved directions stay at the prior: project, then re-converge with steps confined
    // to the observed subspace (the projection alone would leak the search's arbitrary
    // offset along unobserved directions into observed ones that mix with them).
    let d = th.difference(&prior.a_from_b);
    th = Pose4::from_vector(&(prior.a_from_b.to_vector() + proj * d));
    if spec.rank() < 4 && spec.rank() > 0 {
        let sc = spec.scale();
        let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / rho));
        let cols: Vec<Vector4<f64>> = (0..4)
            .filter(|&k| spec.values[k] > 0.0)
            .map(|k| spec.vectors.column(k).into_owned())
            .collect();
        let r = cols.len();
        for _ in 0..p.max_iterations.max(1) {
            let res = residuals(a0, &b_pts, &th, p.estimate_yaw);
            let nm = normal(&res, sg_final, p.huber_k);
            iterations += 1;
            if nm.n < 10 {
                break;
            }
            let hs = sinv * nm.h * sinv;
            let gs = sinv * nm.g;
            let mut m = nalgebra::DMatrix::<f64>::zeros(r, r);
            let mut v = nalgebra::DVector::<f64>::zeros(r);
            for (x, u) in cols.iter().enumerate() {
                v[x] = u.dot(&gs);
                for (y, w) in cols.iter().enumerate() {
                    m[(x, y)] = (u.transpose() * hs * w)[(0, 0)];
                }
            }
            let Some(ch) = m.cholesky() else {
                break;
            };
            let c = ch.solve(&v);
            let mut step_s = Vector4::zeros();
            for (x, u) in cols.iter().enumerate() {
                step_s -= u * c[x];
            }
            let step = sinv * step_s;
            th = Pose4::from_vector(&(th.to_vector() + step));
            let _ = sc;
            if step[0].hypot(step[1]).hypot(step[2]) < 1e-5 && step[3].abs() < 1e-7 {
                break;
            }
        }
    }
    let mut sigma = [f64::INFINITY; 4];
    for (k, s) in sigma.iter_mut().enumerate() {
        let mut e = Vector4::zeros();
        e[k] = 1.0;
        let leak = (e - proj * e).norm();
        if leak < 0.1 && covariance[(k, k)] > 0.0 {
            *s = covariance[(k, k)].sqrt();
        }
    }

    // Ambiguity: best qualifying local minimum separated along an observable direction.
    let hxy = horizontal_information(&information);
    let exy = SymmetricEigen::new(hxy);
    let floor = 1.0 / (p.max_sigma_m * p.max_sigma_m);
    let informative: Vec<Vector2<f64>> = (0..2)
        .filter(|&k| exy.eigenvalues[k] > floor)
        .map(|k| exy.eigenvectors.column(k).into_owned())
        .collect();
    let second = second_minimum(&map, (bi, bj), &informative);
    let mut distinctiveness = distinctiveness_of(best_score, second);
    let mut second = second;
    // The same test at the finest level around the refined offset (aliased short texture).
    if p.fine_ambiguity_radius_m > 0.0 && !informative.is_empty() {
        // Every other row and column: the score is a mean over the overlap, and ripples of
        // the wavelengths that alias at the coarse level are still resolved.
        let fine = search(
            a0,
            b0,
            &th,
            p.fine_ambiguity_radius_m,
            p.min_overlap_cells / 8,
            2,
        );
        if let Some((fi, fj, fs)) = fine.best_near_centre() {
            let f2 = second_minimum(&fine, (fi, fj), &informative);
            let d = distinctiveness_of(fs, f2);
            if d < distinctiveness {
                // report the pair of scores that decided, both from the finest level
                distinctiveness = d;
                best_score = fs;
                second = f2;
            }
        }
    }

    // Mahalanobis gate in the informative subspace.
    let mut mahalanobis2 = f64::NAN;
    let mut gate_fail = false;
    if let Some((gate_mean, pc)) = prior.gate {
        let r = spec.rank();
        if r > 0 {
            let sc = spec.scale();
            // Informative eigenvectors u (scaled units): components of an unscaled vector
            // e along them are uᵀ S e.
            let cols: Vec<Vector4<f64>> = (0..4)
                .filter(|&k| spec.values[k] > 0.0)
                .map(|k| spec.vectors.column(k).into_owned())
                .collect();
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
                gate_fail = d2 > chi2_quantile(r, p.gate_probability);
            }
        }
    }

    // On the window edge along an observable direction: the true minimum may lie outside.
    let best_off = Vector2::new(bi as f64, bj as f64) * map.cell_m;
    let on_edge = (bi.abs() == rad || bj.abs() == rad)
        && informative
            .iter()
            .any(|u| u.dot(&best_off).abs() >= (rad as f64 - 1.0) * map.cell_m);
    let horizontal_rank = informative.len();
    let reason = if overlap_cells < p.min_overlap_cells || overlap_fraction < p.min_overlap_fraction
    {
        LinkReason::LowOverlap
    } else if horizontal_rank == 0 {
        LinkReason::Featureless
    } else if rad > 0 && on_edge {
        LinkReason::SearchBoundary
    } else if residual_rms_m.is_nan() || residual_rms_m > p.max_residual_rms_m {
        LinkReason::HighResidual
    } else if distinctiveness < p.min_distinctiveness {
        LinkReason::Ambiguous
    } else if gate_fail {
        LinkReason::InconsistentWithPrior
    } else {
        LinkReason::Accepted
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
        best_score_m2: best_score,
        second_score_m2: second,
        distinctiveness,
        mahalanobis2,
        iterations,
        reason,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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
