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

use crate::misalignment;
use crate::pairs::PairParams;
use crate::pose4::Pose4;
use crate::registration::{self, Registration, RegistrationParams};
use crate::submaps::{self, Submap, SubmapParams};
use nalgebra::{Matrix3, Matrix4, Matrix6, SMatrix, Vector3, Vector4};
use seachange_core::frames::{rotation_from_rpy, slerp_rpy, wrap_pi};
use seachange_core::geodesy::LocalFrame;
use seachange_core::navtable::NavTable;
use seachange_core::series::bracket;
use seachange_core::state;
use seachange_nav::{Mode, NavParams, NavSolution};
use seachange_survey::Bundle;
use seachange_survey::georef::BodyPose;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// A link's vertical offset must agree with the dead-reckoned (pressure) depth difference
    /// of its origins within this chi-square value (1 dof, the two origins' DR depth variances;
    /// 9 = 3σ); 0 = off.
    pub depth_gate_chi2: f64,
    /// After each solve, reject the links the solution contradicts (rᵀΩr beyond the χ²
    /// 99.73 % point of their rank) and solve again (`rounds::gate_on_solution`).
    pub solution_gate: bool,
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
            depth_gate_chi2: 9.0,
            solution_gate: true,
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
    /// Bias of the registered offset per radian of DVL yaw misalignment
    /// ([`misalignment::link_jacobian`], m/rad, level-frame x/y) of an accepted 3-DoF link;
    /// `None` otherwise or without swath vectors in the overlap.
    pub misalignment_jacobian_m: Option<[f64; 2]>,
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
    /// Dead reckoning (the forward filter) at every ping, for comparison.
    pub dead_reckoning: NavTable,
    /// The dead reckoning the submaps were built from (the smoothed states,
    /// `with_smoothed_states`): a submap's true pose is judged against it
    /// (crate::link_truth).
    pub submap_navigation: NavTable,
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

/// The horizontal covariance the internal DR growth `ga`, `gb` (north, east, m², as
/// [`internal_growth_m2`]) of a link's two submaps adds to the link: one third of each growth
/// per axis (the variance of a Wiener process's mean). Matchability's predicted links add the
/// same.
pub fn internal_growth_covariance(ga: [f64; 2], gb: [f64; 2]) -> nalgebra::Matrix2<f64> {
    nalgebra::Matrix2::new((ga[0] + gb[0]) / 3.0, 0.0, 0.0, (ga[1] + gb[1]) / 3.0)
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

mod navigation;
mod problem;
mod rounds;
use navigation::corrected_navigation;
use problem::Problem;
use rounds::Registrar;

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
            let jacobian = l.misalignment_jacobian_m?;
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

/// One SLAM pass: dead reckoning, submaps, rounds of registration and solve until the
/// accepted link set settles, then the corrected navigation.
fn run_slam_pass(
    bundle: &Bundle,
    frame: &LocalFrame,
    nav_params: &NavParams,
    params: &SlamParams,
) -> Result<SlamResult, SlamError> {
    let session = bundle.meta.name.clone();
    let (drt, dr) = dead_reckoning(bundle, frame, nav_params, params)?;
    let (maps, dropouts) = build_submaps(bundle, &dr, params);
    let times: Vec<f64> = maps.iter().map(|m| m.first_time_s).collect();
    let chain =
        seachange_nav::conditional_chain(bundle, frame, nav_params, &times).map_err(|source| {
            SlamError::Nav {
                session: session.clone(),
                source,
            }
        })?;
    let prob = Problem {
        bundle,
        frame,
        dr: &dr,
        maps: &maps,
        chain: &chain,
        params,
    };
    let with_yaw = params.registration.estimate_yaw;
    let registrar = Registrar {
        params,
        dr: &dr,
        maps: &maps,
        dr_origins: maps.iter().map(|m| m.origin).collect(),
        registration: link_registration_params(params, bundle),
        alignment_sigma_rad: link_misalignment_sigma_rad(params, bundle.meta.noise.heading_deg),
        with_yaw,
    };
    let (cache, solved, rounds) = registrar.rounds(&prob)?;
    let Some(s) = solved else {
        return Err(SlamError::Data {
            session,
            message: "the graph was never solved".into(),
        });
    };
    let links = final_links(cache, &s.link_weights);
    let nav = corrected_navigation(&maps, &dr, &s, with_yaw);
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
        submap_navigation: dr_table(&dr),
        rounds,
        usbl_used: s.usbl_used,
        usbl_rejected: s.usbl_rejected,
        lbl_used: s.lbl_used,
        solve: Some(s.report),
    })
}

/// Check the parameters and the search memory, then dead-reckon the session: the forward
/// filter's table (the `dead_reckoning` reported beside SLAM) and the forward solution with
/// the smoothed states that SLAM builds on ([`with_smoothed_states`]); the solution must
/// cover every ping.
fn dead_reckoning(
    bundle: &Bundle,
    frame: &LocalFrame,
    nav_params: &NavParams,
    params: &SlamParams,
) -> Result<(NavTable, NavSolution), SlamError> {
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
    let smoothed = seachange_nav::filter::run_filter(bundle, frame, nav_params, Mode::Dr, true)
        .map_err(nav_err)?;
    let forward = dr_table(&dr);
    let mut shaped = dr;
    with_smoothed_states(&mut shaped, smoothed);
    Ok((forward, shaped))
}

/// The states of `smoothed` (dead reckoning with the RTS smoother) in `dr` (the forward
/// filter), where both cover the same pings; the covariances stay the forward filter's.
///
/// The geometry of a submap — each ping's pose relative to the submap origin — and the
/// graph's initial origins come from the smoothed states: the forward filter's depth lags and
/// follows the pressure noise (≈ 0.4 cm RMS about its submap's mean on the demo), the
/// smoother's half of that, and a submap is rigid, so what its shape gets wrong stays in the
/// map. The forward covariance is kept because the submap rules (split at DR growth, link σ
/// from internal DR growth) need the growth of the dead-reckoning uncertainty since the
/// origin, which only the forward pass has (a smoothed σ bulges between absolute fixes).
fn with_smoothed_states(dr: &mut NavSolution, smoothed: NavSolution) {
    if smoothed.state.len() == dr.state.len() && smoothed.time_s == dr.time_s {
        dr.state = smoothed.state;
    }
}

/// The session's submaps along the DR track (split at DVL dropouts when asked), and the
/// dropouts.
fn build_submaps(
    bundle: &Bundle,
    dr: &NavSolution,
    params: &SlamParams,
) -> (Vec<Submap>, Vec<crate::dropouts::Dropout>) {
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
    (maps, dropouts)
}

/// The registration parameters of the session's links. No link direction more certain than
/// the sonar's own range noise: below it the rigid submap model's errors (DR distortion
/// inside a submap, beam-footprint effects) dominate the registration's Hessian-based σ
/// (Monte Carlo in docs/slam.md).
fn link_registration_params(params: &SlamParams, bundle: &Bundle) -> RegistrationParams {
    let mut registration_params = params.registration.clone();
    registration_params.min_sigma_m = link_sigma_floor_m(params, bundle.meta.noise.range_m);
    registration_params
}

/// The smallest 1-σ a link of the session reports in any direction, m: the registration's
/// `min_sigma_m`, or the sonar's range noise `range_m` when that is larger (see
/// [`link_registration_params`]; matchability's predicted links use the same floor).
pub fn link_sigma_floor_m(params: &SlamParams, range_m: f64) -> f64 {
    let floor = params.registration.min_sigma_m;
    if range_m.is_finite() && range_m > floor {
        range_m
    } else {
        floor
    }
}

/// 1-σ of the DVL yaw misalignment a 3-DoF link's covariance allows for
/// ([`misalignment::inflate`]), rad: the heading sensor's σ (session.toml
/// `noise.heading_deg`), 0 with `alignment_uncertainty = false` (matchability's predicted links
/// use the same).
pub fn link_misalignment_sigma_rad(params: &SlamParams, heading_deg: f64) -> f64 {
    if params.alignment_uncertainty {
        heading_deg.to_radians()
    } else {
        0.0
    }
}

/// The links in submap-pair order, accepted ones with their weight from the last solve.
fn final_links(
    cache: BTreeMap<(usize, usize), (Pose4, Link)>,
    link_weights: &BTreeMap<(usize, usize), f64>,
) -> Vec<Link> {
    let mut links: Vec<Link> = cache
        .into_values()
        .map(|(_, mut l)| {
            if l.registration.accepted() {
                l.solver_weight = link_weights.get(&(l.a, l.b)).copied().unwrap_or(f64::NAN);
            }
            l
        })
        .collect();
    links.sort_by_key(|l| (l.a, l.b));
    links
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::LinkReason;
    use seachange_core::frames::rpy_from_rotation;
    use seachange_graph::Pose3;

    #[test]
    fn final_links_are_sorted_with_the_accepted_ones_weighted() {
        use rounds::tests::link;
        let p = Pose4::translation(0.0, 0.0, 0.0);
        let mut cache = BTreeMap::new();
        cache.insert((2, 5), (p, link(2, 5, LinkReason::Accepted)));
        cache.insert((0, 3), (p, link(0, 3, LinkReason::Ambiguous)));
        cache.insert((0, 2), (p, link(0, 2, LinkReason::Accepted)));
        let weights = BTreeMap::from([((0, 2), 0.25), ((0, 3), 0.5)]);
        let links = final_links(cache, &weights);
        let order: Vec<(usize, usize)> = links.iter().map(|l| (l.a, l.b)).collect();
        assert_eq!(order, vec![(0, 2), (0, 3), (2, 5)]);
        assert_eq!(links[0].solver_weight, 0.25);
        // Rejected links are not in the graph; accepted ones missing a weight are NaN.
        assert!(links[1].solver_weight.is_nan());
        assert!(links[2].solver_weight.is_nan());
    }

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
