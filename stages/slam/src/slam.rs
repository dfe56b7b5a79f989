//! Graph assembly and the register → solve → re-detect loop.
//!
//! One 12-D state per submap origin. Factors:
//! * the navigation stage's prior on the first origin and its conditional DR factors between
//!   consecutive origins ([`crate::factors`]), including each interval's information about
//!   its first state;
//! * USBL fixes as absolute positions of the transponder, LBL ranges to beacons that are
//!   point unknowns with the session.toml positions as prior — both attached to the state of
//!   the submap holding the measurement time through the (rigid) DR-relative pose of the
//!   sensor in the origin frame, with a Huber kernel;
//! * accepted registrations as relative poses between origins with a robust kernel.
//!
//! After each solve the candidate pairs are re-detected under the new estimate, new pairs
//! registered (in parallel), and the loop stops when the accepted link set is unchanged.
//! Corrected navigation at ping `i` of submap `k`: `T_i = T'_k ∘ (T_k,DR⁻¹ ∘ T_i,DR)`.

use crate::georef::BodyPose;
use crate::misalignment;
use crate::pairs::{self, Candidate, PairParams};
use crate::pose4::Pose4;
use crate::registration::{self, LinkReason, Prior, Registration, RegistrationParams};
use crate::submaps::{self, Submap, SubmapParams};
use nalgebra::{Matrix2, Matrix3, Matrix4, Matrix6, SMatrix, Vector3, Vector4};
use rayon::prelude::*;
use seachange_core::frames::{rotation_from_rpy, rpy_from_rotation, slerp_rpy, wrap_pi};
use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_core::series::bracket;
use seachange_core::state;
use seachange_nav::{Mode, NavParams, NavSolution};
use seachange_survey::Bundle;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Robust kernel of registration links.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkKernel {
    /// Cauchy.
    Cauchy,
    /// Huber.
    Huber,
    /// Graduated non-convexity (truncated least squares).
    Gnc,
    /// Plain least squares.
    None,
}

/// `[slam]` parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamParams {
    /// Submap rules.
    pub submaps: SubmapParams,
    /// Registration.
    pub registration: RegistrationParams,
    /// Candidate pairs.
    pub pairs: PairParams,
    /// Maximum register → solve rounds.
    pub max_rounds: usize,
    /// Kernel of registration links.
    pub link_kernel: LinkKernel,
    /// Kernel scale on the whitened residual norm.
    pub link_kernel_scale: f64,
    /// Use USBL fixes.
    pub use_usbl: bool,
    /// Use LBL ranges (beacons estimated jointly).
    pub use_lbl: bool,
    /// Huber threshold of USBL and LBL factors (whitened).
    pub absolute_kernel_scale: f64,
    /// USBL fixes whose horizontal distance from the dead-reckoned track (georeferenced by
    /// the fixes' median) exceeds this chi-square value (2 dof, variance `σ_usbl²` plus the
    /// DR variance) are left out of the graph (13.82 = 99.9 %).
    pub usbl_gate_chi2: f64,
    /// Add the link-offset uncertainty of a DVL/heading-sensor yaw misalignment of 1-σ =
    /// session.toml `noise.heading_deg` to every 3-DoF link ([`misalignment::inflate`]).
    pub alignment_uncertainty: bool,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            submaps: SubmapParams::default(),
            registration: RegistrationParams::default(),
            pairs: PairParams::default(),
            max_rounds: 4,
            link_kernel: LinkKernel::Cauchy,
            link_kernel_scale: 3.0,
            use_usbl: true,
            use_lbl: true,
            absolute_kernel_scale: 3.0,
            usbl_gate_chi2: 13.82,
            alignment_uncertainty: true,
        }
    }
}

impl SlamParams {
    /// Check every value against its declared range ([`crate::stage::PARAM_DOCS`]); the
    /// message names the key, the value and the range.
    pub fn check(&self) -> Result<(), String> {
        seachange_core::params::check_typed(crate::stage::PARAM_DOCS, self)
    }
}

/// Errors of a SLAM run.
#[derive(Debug, thiserror::Error)]
pub enum SlamError {
    /// Navigation failed.
    #[error("session `{session}`: navigation: {source}")]
    Nav {
        /// Session.
        session: String,
        /// Cause.
        #[source]
        source: seachange_nav::NavError,
    },
    /// The solver failed.
    #[error("session `{session}`: graph solver: {source}")]
    Graph {
        /// Session.
        session: String,
        /// Cause.
        #[source]
        source: seachange_graph::GraphError,
    },
    /// Bad parameters.
    #[error("invalid [slam] parameters: {0}")]
    Params(String),
    /// The parameters would need more memory than the budget.
    #[error(transparent)]
    Memory(#[from] seachange_core::memory::MemoryError),
    /// Nothing to do.
    #[error("session `{session}`: {message}")]
    Data {
        /// Session.
        session: String,
        /// What is wrong.
        message: String,
    },
}

/// One registered pair as recorded in links.csv.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Earlier submap.
    pub a: usize,
    /// Later submap.
    pub b: usize,
    /// Round in which it was (last) registered.
    pub round: usize,
    /// Footprint overlap of the candidate test.
    pub candidate_overlap: f64,
    /// The registration.
    pub registration: Registration,
    /// Final robust weight in the solve (1 = fully trusted), NaN when not in the graph.
    pub solver_weight: f64,
}

/// An LBL beacon estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Beacon {
    /// Id.
    pub id: String,
    /// Given (session.toml) position, NED m.
    pub given_ned_m: [f64; 3],
    /// Estimated position, NED m.
    pub estimated_ned_m: [f64; 3],
    /// 1-σ of the estimate, m.
    pub sigma_ned_m: [f64; 3],
    /// Ranges used.
    pub ranges: usize,
    /// Covariance of the estimate relative to the session's solved track (the ranges' own
    /// information; `beacon_relative`), m²; `None` when the ranges do not observe all three
    /// axes.
    pub relative_covariance_m2: Option<Matrix3<f64>>,
}

/// Everything a SLAM run produces.
#[derive(Debug, Clone)]
pub struct SlamResult {
    /// Submaps (points dropped from the output are still inside).
    pub submaps: Vec<Submap>,
    /// Solved origin states, one per submap.
    pub origins_after: Vec<[f64; 12]>,
    /// Every registered pair.
    pub links: Vec<Link>,
    /// LBL beacons.
    pub beacons: Vec<Beacon>,
    /// Corrected navigation at every ping.
    pub navigation: NavTable,
    /// Dead reckoning at every ping (for comparison).
    pub dead_reckoning: NavTable,
    /// Rounds run.
    pub rounds: usize,
    /// USBL fixes used.
    pub usbl_used: usize,
    /// USBL fixes left out by the gate against the dead-reckoned track.
    pub usbl_rejected: usize,
    /// LBL ranges used.
    pub lbl_used: usize,
    /// Final solver report.
    pub solve: Option<seachange_graph::SolveReport>,
    /// DR covariance at each submap origin (of the pass that produced this result).
    pub dr_covariance_at_origin: Vec<SMatrix<f64, 12, 12>>,
    /// DVL yaw misalignment suggested by the accepted 3-DoF links (not applied), degrees;
    /// NaN when not estimated.
    pub dvl_misalignment_deg: f64,
    /// Its 1-σ (ignores the correlation of DR drift between links), degrees; NaN when none.
    pub dvl_misalignment_sigma_deg: f64,
    /// The DVL bottom-lock dropouts the submaps were split at.
    pub dropouts: Vec<crate::dropouts::Dropout>,
}

/// The navigation of a dropout submap's pings, bridged between the corrected origins of the
/// dropout submap and of the next one: from the first corrected origin along a track with the
/// body-frame velocity held (`held_track`), plus the track's miss of the next corrected origin
/// spread linearly in time (the graph placed the next origin with the links after the
/// dropout, so what the held track gets wrong is distributed over the dropout instead of
/// appearing as a jump at lock regain). Attitude stays the DR attitude (absolute
/// measurements). σ² per axis: the two origins' marginal variances interpolated,
/// plus the Brownian-bridge variance `a·b/(a + b)` of the DR growth `a` since the first origin
/// and `b` until the dropout's last ping.
struct Bridge<'a> {
    dr: &'a NavSolution,
    /// The dropout submap, its corrected origin state and marginal covariance.
    from: (&'a Submap, &'a [f64; 12], &'a SMatrix<f64, 12, 12>),
    /// The next submap, its corrected origin state and marginal covariance.
    to: (&'a Submap, &'a [f64; 12], &'a SMatrix<f64, 12, 12>),
}

impl Bridge<'_> {
    /// The dropout track relative to the first origin at each ping and at the next origin's
    /// time: the horizontal body-frame velocity at the dropout's start held and turned with the
    /// measured heading (an ROV keeps its surge and sway through a bottom-lock loss far better
    /// than its north and east velocity when it turns), depth from the DR (pressure).
    fn held_track(
        &self,
        pings: std::ops::Range<usize>,
        tb: f64,
    ) -> (Vec<Vector3<f64>>, Vector3<f64>) {
        let (ma, ..) = self.from;
        let x0 = &ma.origin;
        let (s0, c0) = x0[state::HEADING].sin_cos();
        let (vn, ve) = (x0[state::VN], x0[state::VE]);
        let body = [c0 * vn + s0 * ve, -s0 * vn + c0 * ve];
        let ned = |psi: f64| {
            let (s, c) = psi.sin_cos();
            [c * body[0] - s * body[1], s * body[0] + c * body[1]]
        };
        let mut q = Vector3::zeros();
        let mut prev: Option<(f64, f64)> = None;
        let mut out = Vec::new();
        for i in pings {
            let (t, psi) = (self.dr.time_s[i], self.dr.state[i][state::HEADING]);
            if let Some((tp, pp)) = prev {
                let mid = pp + 0.5 * wrap_pi(psi - pp);
                let v = ned(mid);
                q.x += v[0] * (t - tp);
                q.y += v[1] * (t - tp);
            }
            q.z = self.dr.state[i][state::D] - x0[state::D];
            out.push(q);
            prev = Some((t, psi));
        }
        let mut end = q;
        if let Some((tp, pp)) = prev {
            let v = ned(pp);
            end.x += v[0] * (tb - tp);
            end.y += v[1] * (tb - tp);
        }
        (out, end)
    }

    fn push(&self, nav: &mut NavTable, pings: std::ops::Range<usize>, from_new: Vector3<f64>) {
        let (ma, _, pa) = self.from;
        let (mb, xb, pb) = self.to;
        let pos = |x: &[f64; 12]| Vector3::new(x[state::N], x[state::E], x[state::D]);
        let (ta, tb) = (ma.first_time_s, mb.first_time_s);
        let last = ma.end_ping.saturating_sub(1).max(ma.first_ping);
        let (track, end) = self.held_track(pings.clone(), tb);
        // The held track misses the next (corrected) origin by `miss`; spread it over the
        // dropout linearly in time.
        let mut miss = pos(xb) - (from_new + end);
        // Depth is absolute (pressure): only the origins' depth corrections are interpolated.
        miss.z = (xb[state::D] - mb.origin[state::D]) - (from_new.z - ma.origin[state::D]);
        let (ca, cb) = (
            &self.dr.covariance[ma.first_ping],
            &self.dr.covariance[last],
        );
        for (i, q) in pings.zip(track) {
            let xi = &self.dr.state[i];
            let t = self.dr.time_s[i];
            let w = if tb > ta {
                ((t - ta) / (tb - ta)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let p = from_new + q + miss * w;
            let pi = &self.dr.covariance[i];
            let sigma = [0, 1, 2].map(|j| {
                let a = (pi[(j, j)] - ca[(j, j)]).max(0.0);
                let b = (cb[(j, j)] - pi[(j, j)]).max(0.0);
                let bridge = if a + b > 0.0 { a * b / (a + b) } else { 0.0 };
                ((1.0 - w) * pa[(j, j)] + w * pb[(j, j)] + bridge)
                    .max(0.0)
                    .sqrt()
            });
            let rpy = [xi[state::ROLL], xi[state::PITCH], xi[state::HEADING]];
            nav.push(t, [p.x, p.y, p.z], rpy, sigma);
        }
    }
}

/// The dead reckoning at every ping as a navigation table (the submaps partition the pings, so
/// this is the same row order as the corrected navigation).
fn dr_table(dr: &NavSolution) -> NavTable {
    let mut out = NavTable::default();
    for (i, (x, p)) in dr.state.iter().zip(&dr.covariance).enumerate() {
        out.push(
            dr.time_s[i],
            [x[state::N], x[state::E], x[state::D]],
            [x[state::ROLL], x[state::PITCH], x[state::HEADING]],
            [0, 1, 2].map(|j| p[(j, j)].max(0.0).sqrt()),
        );
    }
    out
}

/// Growth of the DR variance (north, east) from a submap's origin to its last ping, m². A
/// rigid cloud built on DR is distorted by this random walk; the best-fit offset of two such
/// clouds carries the variance of the walk's mean over the submap, one third of its growth
/// (the mean of a Wiener process on [0, T] has variance T/3), added to the link.
fn internal_growth_m2(dr: &NavSolution, m: &Submap) -> [f64; 2] {
    let last = m.end_ping.saturating_sub(1).max(m.first_ping);
    match (dr.covariance.get(m.first_ping), dr.covariance.get(last)) {
        (Some(a), Some(b)) => [0, 1].map(|j| (b[(j, j)] - a[(j, j)]).max(0.0)),
        _ => [0.0; 2],
    }
}

/// DR pose and horizontal variance at an arbitrary time, interpolated between pings.
fn dr_at(dr: &NavSolution, t: f64) -> Option<(BodyPose, [f64; 3])> {
    let i = bracket(&dr.time_s, t)?;
    let (t0, t1) = (dr.time_s[i], dr.time_s[i + 1]);
    let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    let (a, b) = (dr.state.get(i)?, dr.state.get(i + 1)?);
    let lerp = |k: usize| a[k] + s * (b[k] - a[k]);
    let rpy = slerp_rpy(
        [a[state::ROLL], a[state::PITCH], a[state::HEADING]],
        [b[state::ROLL], b[state::PITCH], b[state::HEADING]],
        s,
    );
    let (pa, pb) = (dr.covariance.get(i)?, dr.covariance.get(i + 1)?);
    let var = [
        pa[(0, 0)] + s * (pb[(0, 0)] - pa[(0, 0)]),
        pa[(1, 1)] + s * (pb[(1, 1)] - pa[(1, 1)]),
        pa[(2, 2)] + s * (pb[(2, 2)] - pa[(2, 2)]),
    ];
    Some((
        BodyPose {
            position: Vector3::new(lerp(state::N), lerp(state::E), lerp(state::D)),
            rotation: rotation_from_rpy(rpy[0], rpy[1], rpy[2]),
        },
        var,
    ))
}

/// The level frame of a submap under an estimate of its origin: position of the origin,
/// yaw = estimated heading − DR heading with 4-DoF links; with 3-DoF links the cloud is
/// translated only (yaw 0).
fn world_from_level(est: &[f64; 12], dr_origin: &[f64; 12], with_yaw: bool) -> Pose4 {
    Pose4 {
        x_m: est[state::N],
        y_m: est[state::E],
        z_m: est[state::D],
        yaw_rad: if with_yaw {
            wrap_pi(est[state::HEADING] - dr_origin[state::HEADING])
        } else {
            0.0
        },
    }
}

/// DR relative covariance of `[x, y, z, yaw]` between two origins: horizontal drift as the
/// growth of the DR variance between them (a random walk), depth and heading (absolute in
/// DR) as independent.
fn dr_relative_cov(pa: &SMatrix<f64, 12, 12>, pb: &SMatrix<f64, 12, 12>) -> Matrix4<f64> {
    let floor = 1e-4;
    Matrix4::from_diagonal(&Vector4::new(
        (pb[(0, 0)] - pa[(0, 0)]).abs() + floor,
        (pb[(1, 1)] - pa[(1, 1)]).abs() + floor,
        pa[(2, 2)] + pb[(2, 2)] + floor,
        pa[(5, 5)] + pb[(5, 5)] + 1e-8,
    ))
}

/// The 6×6 information (`[ω; v]`) of the body-frame relative pose from the level-frame 4-DoF
/// information: with `T_a⁻¹T_b = M·Exp(ξ)`, the level transform moves by
/// `Exp(Ad_{X_b} ξ)` (`X_b = (R_b,DR, 0)` the body in its level frame), i.e.
/// `δt = R_M4 v'`, `δyaw = ω'_z` with `[ω'; v'] = Ad_{X_b} ξ`.
fn info6_from_info4(info4: &Matrix4<f64>, m4: &Pose4, r_b: &Matrix3<f64>) -> Matrix6<f64> {
    let mut g = SMatrix::<f64, 4, 6>::zeros();
    g.fixed_view_mut::<3, 3>(0, 3).copy_from(&m4.rotation());
    g[(3, 2)] = 1.0;
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(r_b);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(r_b);
    let gt = g * ad;
    let o = gt.transpose() * info4 * gt;
    (o + o.transpose()) * 0.5
}

mod problem;
use problem::{Problem, Solved};

/// Run submap SLAM on one session.
///
/// With 3-DoF links the result also carries the DVL yaw misalignment the accepted links
/// suggest ([`crate::misalignment`]), as a diagnostic: it is not applied (on the demo the
/// links observe it only to ±0.3°).
pub fn run_slam(
    bundle: &Bundle,
    frame: &LocalFrame,
    nav_params: &NavParams,
    params: &SlamParams,
) -> Result<SlamResult, SlamError> {
    let mut r = run_slam_pass(bundle, frame, nav_params, params)?;
    if !params.registration.estimate_yaw
        && let Some(e) = estimate_misalignment(&r)
    {
        r.dvl_misalignment_deg = e.misalignment_rad.to_degrees();
        r.dvl_misalignment_sigma_deg = e.sigma_rad.to_degrees();
    }
    Ok(r)
}

/// The misalignment estimate from a pass's accepted 3-DoF links.
fn estimate_misalignment(r: &SlamResult) -> Option<misalignment::Estimate> {
    let obs: Vec<misalignment::LinkObservation> = r
        .links
        .iter()
        .filter(|l| l.registration.accepted())
        .filter_map(|l| {
            let (a, b) = (r.submaps.get(l.a)?, r.submaps.get(l.b)?);
            let t = &l.registration.a_from_b;
            let jacobian = misalignment::link_jacobian(a, b, [t.x_m, t.y_m])?;
            let pa = r.dr_covariance_at_origin.get(l.a)?;
            let pb = r.dr_covariance_at_origin.get(l.b)?;
            let c = dr_relative_cov(pa, pb);
            Some(misalignment::LinkObservation {
                jacobian,
                disagreement: [
                    t.x_m - (b.origin[state::N] - a.origin[state::N]),
                    t.y_m - (b.origin[state::E] - a.origin[state::E]),
                ],
                information: registration::horizontal_information(&l.registration.information),
                dr_covariance: c.fixed_view::<2, 2>(0, 0).into_owned(),
            })
        })
        .collect();
    misalignment::estimate(&obs)
}

/// One SLAM pass.
fn run_slam_pass(
    bundle: &Bundle,
    frame: &LocalFrame,
    nav_params: &NavParams,
    params: &SlamParams,
) -> Result<SlamResult, SlamError> {
    let session = bundle.meta.name.clone();
    params.check().map_err(SlamError::Params)?;
    crate::registration::check_search_memory(
        &params.registration,
        params.submaps.cell_m,
        params.submaps.levels,
        rayon::current_num_threads(),
        &seachange_core::memory::MemoryBudget::from_env()?,
    )?;
    let nav_err = |source| SlamError::Nav {
        session: session.clone(),
        source,
    };
    let dr = seachange_nav::run_navigation(bundle, frame, nav_params, Mode::Dr).map_err(nav_err)?;
    let n = bundle.pings.len();
    if dr.state.len() != n || dr.covariance.len() != n || dr.time_s.len() != n || n == 0 {
        return Err(SlamError::Data {
            session,
            message: format!(
                "no pings to build submaps from, or the navigation solution does not cover \
                 every ping ({} pings, {} navigation rows)",
                n,
                dr.state.len()
            ),
        });
    }
    let sigma_h2: Vec<f64> = dr
        .covariance
        .iter()
        .map(|p| p[(0, 0)] + p[(1, 1)])
        .collect();
    let dropouts = crate::dropouts::dvl_dropouts(&bundle.dvl, params.submaps.max_dvl_gap_s);
    let in_dropout = if params.submaps.split_at_dvl_dropouts {
        crate::dropouts::pings_in_dropout(&bundle.pings.ping_time_s, &dropouts)
    } else {
        Vec::new()
    };
    let maps = submaps::build(
        &bundle.pings,
        &bundle.meta.sensors.sonar,
        &dr.state,
        &sigma_h2,
        &in_dropout,
        &params.submaps,
    );
    let times: Vec<f64> = maps.iter().map(|m| m.first_time_s).collect();
    let chain =
        seachange_nav::conditional_chain(bundle, frame, nav_params, &times).map_err(nav_err)?;
    let prob = Problem {
        bundle,
        frame,
        dr: &dr,
        maps: &maps,
        chain: &chain,
        params,
    };
    let prints = pairs::footprints(&maps);
    let dr_origins: Vec<[f64; 12]> = maps.iter().map(|m| m.origin).collect();
    let cov_at = |k: usize| dr.covariance.get(maps[k].first_ping).copied();
    let rel_sigma = |a: usize, b: usize| match (cov_at(a), cov_at(b)) {
        (Some(pa), Some(pb)) => {
            let c = dr_relative_cov(&pa, &pb);
            (c[(0, 0)] + c[(1, 1)]).sqrt()
        }
        _ => f64::INFINITY,
    };
    let with_yaw = params.registration.estimate_yaw;
    let alignment_sigma_rad = bundle.meta.noise.heading_deg.to_radians();
    // No link direction more certain than the sonar's own range noise: below it the rigid
    // submap model's errors (DR distortion inside a submap, beam-footprint effects) dominate
    // the registration's Hessian-based σ (Monte Carlo in docs/slam.md).
    let mut registration_params = params.registration.clone();
    let range_m = bundle.meta.noise.range_m;
    if range_m.is_finite() && range_m > registration_params.min_sigma_m {
        registration_params.min_sigma_m = range_m;
    }
    let mut est = dr_origins.clone();
    let mut cache: BTreeMap<(usize, usize), (Pose4, Link)> = BTreeMap::new();
    let mut accepted_prev: Option<BTreeSet<(usize, usize)>> = None;
    let mut solved: Option<Solved> = None;
    let mut rounds = 0;
    for round in 0..params.max_rounds.max(1) {
        rounds = round + 1;
        let w: Vec<Pose4> = est
            .iter()
            .zip(&dr_origins)
            .map(|(e, d)| world_from_level(e, d, with_yaw))
            .collect();
        let cands: Vec<Candidate> = pairs::candidates(&prints, &w, &rel_sigma, &params.pairs);
        let todo: Vec<(Candidate, Pose4)> = cands
            .iter()
            .filter_map(|c| {
                let init = w[c.a].inverse().compose(&w[c.b]);
                match cache.get(&(c.a, c.b)) {
                    None => Some((*c, init)),
                    Some((old, l)) => {
                        let moved = init.difference(old);
                        let retry = matches!(
                            l.registration.reason,
                            LinkReason::SearchBoundary
                                | LinkReason::LowOverlap
                                | LinkReason::NoOverlap
                        );
                        (retry && moved[0].hypot(moved[1]) > 0.5).then_some((*c, init))
                    }
                }
            })
            .collect();
        let new: Vec<((usize, usize), (Pose4, Link))> = todo
            .par_iter()
            .filter_map(|(c, init)| {
                let sa = maps[c.a].surface.as_ref()?;
                let sb = maps[c.b].surface.as_ref()?;
                let (pa, pb) = (cov_at(c.a)?, cov_at(c.b)?);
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
                let mut r = registration::register(sa, sb, &prior, &registration_params);
                // Submap internal distortion from an unmodelled yaw misalignment of the DVL
                // relative to the heading sensor, 1-σ taken as the heading sensor's σ.
                if r.accepted() && !with_yaw && params.alignment_uncertainty {
                    let t = [r.a_from_b.x_m, r.a_from_b.y_m];
                    if let Some(j) = misalignment::link_jacobian(&maps[c.a], &maps[c.b], t) {
                        misalignment::inflate(&mut r, j, alignment_sigma_rad);
                    }
                }
                // The submaps' internal DR drift: their clouds are rigid only up to the DR
                // growth from each origin to its last ping.
                if r.accepted() {
                    let g = |m: &Submap| internal_growth_m2(&dr, m);
                    let (ga, gb) = (g(&maps[c.a]), g(&maps[c.b]));
                    r.add_horizontal_covariance(&Matrix2::new(
                        (ga[0] + gb[0]) / 3.0,
                        0.0,
                        0.0,
                        (ga[1] + gb[1]) / 3.0,
                    ));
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
                        },
                    ),
                ))
            })
            .collect();
        cache.extend(new);
        let accepted: BTreeSet<(usize, usize)> = cache
            .iter()
            .filter(|(_, (_, l))| l.registration.accepted())
            .map(|(k, _)| *k)
            .collect();
        // Converged: the accepted link set did not change (new registrations that were all
        // rejected do not change the graph).
        if solved.is_some() && accepted_prev.as_ref() == Some(&accepted) {
            break;
        }
        let links: Vec<&Link> = cache
            .values()
            .filter(|(_, l)| l.registration.accepted())
            .map(|(_, l)| l)
            .collect();
        let s = prob.solve(&est, &links)?;
        est = s.states.clone();
        solved = Some(s);
        accepted_prev = Some(accepted);
    }
    let Some(s) = solved else {
        return Err(SlamError::Data {
            session,
            message: "the graph was never solved".into(),
        });
    };
    let mut links: Vec<Link> = cache
        .into_values()
        .map(|(_, mut l)| {
            if l.registration.accepted() {
                l.solver_weight = s.link_weights.get(&(l.a, l.b)).copied().unwrap_or(f64::NAN);
            }
            l
        })
        .collect();
    links.sort_by_key(|l| (l.a, l.b));

    // Corrected navigation at every ping.
    let mut nav = NavTable::default();
    for (k, m) in maps.iter().enumerate() {
        let o_dr = BodyPose::from_state(&m.origin);
        let o_new = BodyPose::from_state(s.states.get(k).unwrap_or(&m.origin));
        let nan = SMatrix::<f64, 12, 12>::from_element(f64::NAN);
        let pk = s.marg.get(k).unwrap_or(&nan);
        let p_o = &dr.covariance[m.first_ping];
        if let Some(next) = maps.get(k + 1).filter(|_| m.dropout) {
            let next_new = s.states.get(k + 1).unwrap_or(&next.origin);
            let bridge = Bridge {
                dr: &dr,
                from: (m, &m.origin, s.marg.get(k).unwrap_or(&nan)),
                to: (next, next_new, s.marg.get(k + 1).unwrap_or(&nan)),
            };
            bridge.push(&mut nav, m.first_ping..m.end_ping, o_new.position);
            continue;
        }
        for i in m.first_ping..m.end_ping {
            let xi = &dr.state[i];
            let pi = BodyPose::from_state(xi);
            let rel_r = o_dr.rotation.transpose() * pi.rotation;
            let rel_t = o_dr.rotation.transpose() * (pi.position - o_dr.position);
            // 4-DoF: the rigid submap moves with its origin; 3-DoF: it is translated.
            let (pos, d) = if with_yaw {
                let p = o_new.position + o_new.rotation * rel_t;
                (p, p - o_new.position)
            } else {
                (
                    o_new.position + (pi.position - o_dr.position),
                    Vector3::zeros(),
                )
            };
            // 3-DoF links do not inform attitude: keep the DR attitude at the ping (absolute
            // measurements), instead of adding the origin's smoothed-minus-filtered noise.
            let rpy = if with_yaw {
                rpy_from_rotation(&(o_new.rotation * rel_r))
            } else {
                [xi[state::ROLL], xi[state::PITCH], xi[state::HEADING]]
            };
            let pdr = &dr.covariance[i];
            let g = |j: usize| (pdr[(j, j)] - p_o[(j, j)]).max(0.0);
            let h = state::HEADING;
            let vn = pk[(0, 0)] - 2.0 * pk[(0, h)] * d.y + pk[(h, h)] * d.y * d.y + g(0);
            let ve = pk[(1, 1)] + 2.0 * pk[(1, h)] * d.x + pk[(h, h)] * d.x * d.x + g(1);
            let vd = pk[(2, 2)] + g(2);
            nav.push(
                dr.time_s[i],
                [pos.x, pos.y, pos.z],
                rpy,
                [vn.max(0.0).sqrt(), ve.max(0.0).sqrt(), vd.max(0.0).sqrt()],
            );
        }
    }
    let drt = dr_table(&dr);
    let dr_covariance_at_origin = maps.iter().map(|m| dr.covariance[m.first_ping]).collect();
    Ok(SlamResult {
        dr_covariance_at_origin,
        dvl_misalignment_deg: f64::NAN,
        dvl_misalignment_sigma_deg: f64::NAN,
        dropouts,
        origins_after: s.states.clone(),
        submaps: maps,
        links,
        beacons: s.beacons,
        navigation: nav,
        dead_reckoning: drt,
        rounds,
        usbl_used: s.usbl_used,
        usbl_rejected: s.usbl_rejected,
        lbl_used: s.lbl_used,
        solve: Some(s.report),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_graph::Pose3;

    #[test]
    fn info6_maps_level_translation_to_body_translation() {
        // Level yaw 0, body b rotated by heading 90°: a level x-offset error is a body
        // −y... check against a numeric perturbation of the measurement map.
        let rb = rotation_from_rpy(0.01, -0.02, 1.2);
        let ra = rotation_from_rpy(0.0, 0.01, 1.1);
        let m4 = Pose4 {
            x_m: 2.0,
            y_m: -1.0,
            z_m: 0.1,
            yaw_rad: 0.05,
        };
        let level = |xi: &nalgebra::Vector6<f64>| {
            // M4(ξ) = X_a · (X_a⁻¹ M4 X_b) · Exp(ξ) · X_b⁻¹
            let xa = Pose3::from_parts(ra, Vector3::zeros());
            let xb = Pose3::from_parts(rb, Vector3::zeros());
            let m = Pose3::from_parts(m4.rotation(), m4.t());
            let meas = xa.inverse().compose(&m).compose(&xb);
            let p = xa
                .compose(&meas.compose(&Pose3::exp(xi)))
                .compose(&xb.inverse());
            let yaw = rpy_from_rotation(p.matrix_r())[2];
            Vector4::new(p.translation.x, p.translation.y, p.translation.z, yaw)
        };
        let base = level(&nalgebra::Vector6::zeros());
        let mut g = SMatrix::<f64, 4, 6>::zeros();
        for k in 0..6 {
            let mut xi = nalgebra::Vector6::zeros();
            xi[k] = 1e-6;
            let d = (level(&xi) - base) / 1e-6;
            g.set_column(k, &d);
        }
        let info4 = Matrix4::from_diagonal(&Vector4::new(4.0, 9.0, 16.0, 25.0));
        let num = g.transpose() * info4 * g;
        let ana = info6_from_info4(&info4, &m4, &rb);
        assert!((num - ana).norm() < 1e-4 * ana.norm(), "{num}\n{ana}");
    }
}
