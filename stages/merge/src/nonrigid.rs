//! Non-rigid alignment with anchor nodes (Kim et al. 2010): one joint least-squares problem
//! over every session's submaps and every session's anchor, solved after the rigid merge.
//!
//! ## Unknowns
//! Per submap `k` of session `s` a horizontal correction `δₛₖ` of its origin in the session's
//! own frame (relative to the single-session SLAM solution); per session an anchor correction
//! `(dtₛ, dψₛ)` of the rigid anchor `θₛ = (tₛ, ψₛ)` (`p_s − c = Rz(ψ)(p_c − c) + t`). A point
//! of submap `k` at `u` in the common frame (about the site centre `c`) moves by
//! `Δ = Rz(−ψₛ)(δₛₖ − dtₛ) + dψₛ·[u_y, −u_x]` (first order).
//!
//! ## Factors
//! * **Inside a session** — what SLAM already knew, as zero-mean factors about its solution:
//!   consecutive submaps `δₖ₊₁ − δₖ ~ N(0, Qₖ)` with `Qₖ` the dead-reckoning variance growth
//!   between the submaps' middle pings (per axis), and every accepted intra-session link
//!   `δ_b − δ_a ~ N(0, diag σ²)` (slam's links.csv). The session's mean correction is held at
//!   zero (`Σδₖ/n = 0`, 1 mm): the anchor carries the session's absolute placement.
//! * **Anchors** — the rigid merge's priors: `θₛ + dₛ ~ N(0, diag(σₙ², σₑ², σ_ψ²))`.
//! * **Shared LBL beacons** — each beacon the rigid merge kept is one unknown (its horizontal
//!   correction) tied to the anchor of every session that ranged it, with the horizontal block
//!   of the session's relative covariance ([`crate::beacons`]); the beacon moves with the
//!   anchor because the session's mean correction is zero.
//! * **Between sessions** — submap `j` of session `s` registered onto submap `i` of session `r`
//!   in the common frame (the slam crate's terrain registration, 3-DoF, search radius
//!   [`LINK_SEARCH_RADIUS_M`], changed ground of the merge's mask left out):
//!   `Δⱼ − Δᵢ = m ~ N(·, Λₘ⁻¹)` with `Λₘ` the registration's horizontal information (z
//!   marginalised).
//!
//! A link along a ridge or a straight wall constrains one direction: its `Λₘ` is kept exactly
//! rank 1 ([`horizontal_information`]) and gated at [`LINK_GATE_CHI2_RANK1`].
//!
//! Solved by Cholesky of the normal equations; inter-session links whose `eᵀΛe` exceeds
//! [`LINK_GATE_CHI2`] are rejected worst first (all beyond four times the gate at once) and the
//! problem re-solved, at most [`MAX_GATE_ROUNDS`] times: changed ground that slipped through
//! the mask cannot pull the solution. Vertical placement stays the rigid merge's (per-session
//! depth bias); the non-rigid part is horizontal.

use crate::beacons::BeaconObs;
use crate::link_information::inverse_block;
pub use crate::link_information::{LINK_GATE_CHI2, LINK_GATE_CHI2_RANK1};
pub use crate::nonrigid_links::inter_links;
use crate::session_map::SessionMap;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2};
use seachange_slam::pose4::Pose4;

/// Search radius of an inter-session submap registration about the rigid merge's placement, m.
pub const LINK_SEARCH_RADIUS_M: f64 = 0.3;
/// Largest distance between two submaps' centroids (common frame) for a candidate link, m.
pub const LINK_DISTANCE_M: f64 = 8.0;
/// Most overlapping partners a submap keeps per other session (a pair is a candidate when
/// either of its submaps keeps it; crate::nonrigid_links).
pub const LINKS_PER_SUBMAP: usize = 3;
/// Floor of an inter-session link's 1-σ per axis, m: the class of the multibeam's range
/// noise, as slam's own links (`noise.range_m`, 2 cm). With slam's 1 cm floor 11.7 % of the
/// demo's accepted links were beyond 3σ of truth (mean NEES 2.9).
pub const LINK_MIN_SIGMA_M: f64 = 0.02;
/// Most gate rounds.
pub const MAX_GATE_ROUNDS: usize = 30;

/// One submap of one session: its soundings in the session's frame (about the centre).
#[derive(Debug, Clone)]
pub struct SubmapCloud {
    /// Session index.
    pub session: usize,
    /// Time of the submap's middle ping, s.
    pub t_mid_s: f64,
    /// First ping and one past the last.
    pub pings: (usize, usize),
    /// Points in the session frame about the centre (NED), m.
    pub points: Vec<[f32; 3]>,
}

/// What one session brings: its submaps in time order, the chain variances between
/// consecutive submaps and its accepted intra-session links.
#[derive(Debug, Clone, Default)]
pub struct SessionSubmaps {
    /// Submaps in time order.
    pub submaps: Vec<SubmapCloud>,
    /// `Qₖ` per axis between submap `k` and `k + 1`, m².
    pub chain_var_m2: Vec<[f64; 2]>,
    /// Accepted intra-session links `(a, b, [σ_x, σ_y])` (indices into `submaps`).
    pub links: Vec<(usize, usize, [f64; 2])>,
}

/// An inter-session link.
#[derive(Debug, Clone, PartialEq)]
pub struct InterLink {
    /// Global submap index of `a` (registered against) and `b`.
    pub a: usize,
    /// Global submap index of `b`.
    pub b: usize,
    /// Measured shift of `b` onto `a` in the common frame (north, east), m.
    pub m: [f64; 2],
    /// Horizontal information.
    pub info: Matrix2<f64>,
    /// Residual `(Δ_b − Δ_a) − m` at the solution (north, east), m (NaN before).
    pub residual_m: [f64; 2],
    /// `eᵀΛe` at the solution (NaN before).
    pub chi2: f64,
    /// The χ² gate for its rank: [`LINK_GATE_CHI2`] or [`LINK_GATE_CHI2_RANK1`].
    pub gate_chi2: f64,
    /// Kept in the solve.
    pub active: bool,
    /// The cells both submaps cover and how many of them the mask left out.
    pub overlap: crate::link_overlap::LinkOverlap,
}

/// A session pair `(a, b)`, a < b, and the covariance of its relative `(t_north, t_east, ψ)`.
pub type PairCov3 = (usize, usize, Matrix3<f64>);

/// The joint solution.
#[derive(Debug, Clone)]
pub struct NonRigid {
    /// Per global submap: `δ` in its session's frame (north, east), m.
    pub delta_m: Vec<[f64; 2]>,
    /// Per session: anchor correction `(dt_north, dt_east, dψ)` (m, m, rad).
    pub anchor_delta: Vec<[f64; 3]>,
    /// Per session: covariance of `(t_north, t_east, ψ)` after the solve.
    pub anchor_cov: Vec<Matrix3<f64>>,
    /// Per session pair `(a, b)`, a < b: covariance of the relative `(t_north, t_east, ψ)`.
    pub relative: Vec<PairCov3>,
    /// The inter-session links considered.
    pub links: Vec<InterLink>,
    /// Gate rounds run.
    pub rounds: usize,
}

/// The normal equations `H x = g` of the linear problem `Σ Jᵢ xᵢ − r ~ N(0, Λ⁻¹)`.
struct Problem {
    h: DMatrix<f64>,
    g: DVector<f64>,
}

impl Problem {
    fn new(n: usize) -> Self {
        Problem {
            h: DMatrix::zeros(n, n),
            g: DVector::zeros(n),
        }
    }

    /// Add `Σ Jᵢ xᵢ = r` with information `info` (`terms`: (first unknown, 2×w block)).
    fn add(&mut self, terms: &[(usize, DMatrix<f64>)], r: Vector2<f64>, info: &Matrix2<f64>) {
        for (i, ji) in terms {
            let jt_info = ji.transpose() * info;
            let gi = &jt_info * r;
            for a in 0..ji.ncols() {
                self.g[i + a] += gi[a];
            }
            for (k, jk) in terms {
                let block = &jt_info * jk;
                for a in 0..ji.ncols() {
                    for b in 0..jk.ncols() {
                        self.h[(i + a, k + b)] += block[(a, b)];
                    }
                }
            }
        }
    }

    /// A scalar prior `x_i = v` with variance `var`.
    fn prior(&mut self, i: usize, v: f64, var: f64) {
        self.h[(i, i)] += 1.0 / var;
        self.g[i] += v / var;
    }
}

/// Unknown layout: every submap's `δ` (2 each), then every session's `(dtₙ, dtₑ, dψ)`, then
/// every shared beacon's horizontal correction (2 each).
struct Layout {
    submap_base: Vec<usize>,
    anchor_base: usize,
    beacon_base: usize,
    n: usize,
}

impl Layout {
    fn new(sessions: &[SessionSubmaps], beacon_count: usize) -> Self {
        let mut submap_base = Vec::new();
        let mut k = 0;
        for s in sessions {
            submap_base.push(k);
            k += 2 * s.submaps.len();
        }
        let beacon_base = k + 3 * sessions.len();
        Layout {
            submap_base,
            anchor_base: k,
            beacon_base,
            n: beacon_base + 2 * beacon_count,
        }
    }
    fn beacon(&self, k: usize) -> usize {
        self.beacon_base + 2 * k
    }
    fn delta(&self, s: usize, k: usize) -> usize {
        self.submap_base[s] + 2 * k
    }
    fn anchor(&self, s: usize) -> usize {
        self.anchor_base + 3 * s
    }
}

fn rot(psi: f64) -> Matrix2<f64> {
    let (s, c) = psi.sin_cos();
    Matrix2::new(c, -s, s, c)
}

fn dm(m: &Matrix2<f64>) -> DMatrix<f64> {
    DMatrix::from_iterator(2, 2, m.iter().copied())
}

/// The session-internal and anchor factors.
fn add_session_factors(
    pb: &mut Problem,
    lay: &Layout,
    sessions: &[SessionSubmaps],
    anchors: &[Pose4],
    prior_sigma: &[[f64; 4]],
) {
    let eye = dm(&Matrix2::identity());
    let neg = dm(&(-Matrix2::identity()));
    for (s, ss) in sessions.iter().enumerate() {
        let floor = 1e-6;
        for (k, q) in ss.chain_var_m2.iter().enumerate() {
            if k + 1 >= ss.submaps.len() {
                break;
            }
            let info = Matrix2::new(1.0 / q[0].max(floor), 0.0, 0.0, 1.0 / q[1].max(floor));
            let terms = [
                (lay.delta(s, k + 1), eye.clone()),
                (lay.delta(s, k), neg.clone()),
            ];
            pb.add(&terms, Vector2::zeros(), &info);
        }
        for &(a, b, sig) in &ss.links {
            let iv = |v: f64| {
                if v.is_finite() && v > 0.0 {
                    1.0 / (v * v)
                } else {
                    0.0
                }
            };
            let info = Matrix2::new(iv(sig[0]), 0.0, 0.0, iv(sig[1]));
            let terms = [
                (lay.delta(s, b), eye.clone()),
                (lay.delta(s, a), neg.clone()),
            ];
            pb.add(&terms, Vector2::zeros(), &info);
        }
        let n = ss.submaps.len().max(1) as f64;
        let mean: Vec<(usize, DMatrix<f64>)> = (0..ss.submaps.len())
            .map(|k| (lay.delta(s, k), dm(&(Matrix2::identity() / n))))
            .collect();
        pb.add(&mean, Vector2::zeros(), &(Matrix2::identity() * 1e6));
        let a = &anchors[s];
        let p = prior_sigma[s];
        let base = lay.anchor(s);
        pb.prior(base, -a.x_m, p[0] * p[0]);
        pb.prior(base + 1, -a.y_m, p[1] * p[1]);
        pb.prior(base + 2, -a.yaw_rad, p[3] * p[3]);
    }
}

/// `∂Δ/∂(δ, anchor)` of a point at common `u` of session `s`: (δ block, anchor block 2×3).
fn move_jacobian(anchor: &Pose4, u: [f64; 2]) -> (DMatrix<f64>, DMatrix<f64>) {
    let r = rot(-anchor.yaw_rad);
    let mut ja = DMatrix::zeros(2, 3);
    for i in 0..2 {
        for j in 0..2 {
            ja[(i, j)] = -r[(i, j)];
        }
    }
    ja[(0, 2)] = u[1];
    ja[(1, 2)] = -u[0];
    (dm(&r), ja)
}

/// The shared LBL beacons the rigid merge kept: their factors and common-frame positions.
#[derive(Debug, Clone, Copy, Default)]
pub struct Beacons<'a> {
    /// Active factors.
    pub obs: &'a [BeaconObs],
    /// The rigid solution's position of each shared beacon (common frame about the centre), m.
    pub positions_m: &'a [[f64; 3]],
}

/// A beacon factor as a horizontal constraint on its session's anchor correction: the
/// beacon at `u` (common frame under the rigid anchor) moves with the anchor (the session's
/// mean `δ` is zero) and must meet the beacon's corrected position `p₀ + dp`:
/// `J_a·da − dp = p₀ − u`, with the horizontal block of `Σₛ` (z marginalised).
fn add_beacon_factors(pb: &mut Problem, lay: &Layout, anchors: &[Pose4], beacons: &Beacons<'_>) {
    for o in beacons.obs {
        let (Some(anchor), Some(p0)) = (anchors.get(o.session), beacons.positions_m.get(o.beacon))
        else {
            continue;
        };
        let Some(cov) = o.information.try_inverse() else {
            continue;
        };
        let Some(info) = cov.fixed_view::<2, 2>(0, 0).into_owned().try_inverse() else {
            continue;
        };
        let u = anchor.inverse().apply(&o.position_m);
        let (_, ja) = move_jacobian(anchor, [u[0], u[1]]);
        let terms = [
            (lay.anchor(o.session), ja),
            (lay.beacon(o.beacon), dm(&(-Matrix2::identity()))),
        ];
        pb.add(&terms, Vector2::new(p0[0] - u[0], p0[1] - u[1]), &info);
    }
}

/// Solve the joint problem with the gate loop: solve ([`prior_problem`] plus the active
/// links), score every link at the solution ([`score_links`]), reject the worst or all far
/// beyond the gate ([`reject_links`]) and solve again, until every active link is within its
/// gate or [`MAX_GATE_ROUNDS`] rounds ran; `None` when the normal equations are singular.
pub fn solve(
    sessions: &[SessionSubmaps],
    anchors: &[Pose4],
    prior_sigma: &[[f64; 4]],
    mut links: Vec<InterLink>,
    centroids_common: &[[f64; 2]],
    beacons: &Beacons<'_>,
) -> Option<NonRigid> {
    let lay = Layout::new(sessions, beacons.positions_m.len());
    let owner = submap_owners(sessions);
    let rows = link_rows(&links, &owner, &lay, anchors, centroids_common);
    let mut rounds = 0;
    loop {
        rounds += 1;
        let mut pb = prior_problem(&lay, sessions, anchors, prior_sigma, beacons);
        add_link_factors(&mut pb, &links, &rows);
        let chol = crate::dense_llt::DenseLlt::new(&pb.h)?;
        let x = chol.solve_vector(&pb.g);
        let gate = score_links(&mut links, &rows, &x);
        if gate.beyond.is_empty() || rounds >= MAX_GATE_ROUNDS {
            let (anchor_cov, relative) = anchor_covariances(&chol, &lay, sessions.len());
            return Some(NonRigid {
                delta_m: submap_deltas(&x, &lay, &owner),
                anchor_delta: anchor_deltas(&x, &lay, sessions.len()),
                anchor_cov,
                relative,
                links,
                rounds,
            });
        }
        reject_links(&mut links, &gate);
    }
}

/// `(session, submap)` of every global submap index, sessions in order.
fn submap_owners(sessions: &[SessionSubmaps]) -> Vec<(usize, usize)> {
    let mut owner = Vec::new();
    for (s, ss) in sessions.iter().enumerate() {
        for k in 0..ss.submaps.len() {
            owner.push((s, k));
        }
    }
    owner
}

/// One link's `Δ_b − Δ_a` as terms `(first unknown, 2×w block)`: the `δ` and anchor blocks of
/// [`move_jacobian`] at each submap's common-frame centroid, `b`'s positive, `a`'s negative.
type LinkRow = Vec<(usize, DMatrix<f64>)>;

/// The [`LinkRow`] of every link.
fn link_rows(
    links: &[InterLink],
    owner: &[(usize, usize)],
    lay: &Layout,
    anchors: &[Pose4],
    centroids_common: &[[f64; 2]],
) -> Vec<LinkRow> {
    links
        .iter()
        .map(|l| {
            let mut terms = Vec::new();
            for (idx, sign) in [(l.b, 1.0), (l.a, -1.0)] {
                let (s, k) = owner[idx];
                let (jd, ja) = move_jacobian(&anchors[s], centroids_common[idx]);
                terms.push((lay.delta(s, k), jd * sign));
                terms.push((lay.anchor(s), ja * sign));
            }
            terms
        })
        .collect()
}

/// Every factor but the inter-session links: the session-internal and anchor factors, the
/// shared beacons' factors, and a weak prior (1000 m) holding a beacon without an active factor
/// where the rigid merge put it.
fn prior_problem(
    lay: &Layout,
    sessions: &[SessionSubmaps],
    anchors: &[Pose4],
    prior_sigma: &[[f64; 4]],
    beacons: &Beacons<'_>,
) -> Problem {
    let mut pb = Problem::new(lay.n);
    add_session_factors(&mut pb, lay, sessions, anchors, prior_sigma);
    add_beacon_factors(&mut pb, lay, anchors, beacons);
    for k in 0..beacons.positions_m.len() {
        pb.prior(lay.beacon(k), 0.0, 1e6);
        pb.prior(lay.beacon(k) + 1, 0.0, 1e6);
    }
    pb
}

/// The active links' factors `Δ_b − Δ_a = m` with their information.
fn add_link_factors(pb: &mut Problem, links: &[InterLink], rows: &[LinkRow]) {
    for (l, t) in links.iter().zip(rows) {
        if l.active {
            pb.add(t, Vector2::new(l.m[0], l.m[1]), &l.info);
        }
    }
}

/// The active links beyond their gate after a solve.
#[derive(Debug, Clone, PartialEq)]
struct GateCheck {
    /// Every active link with `χ² > gate`, in order.
    beyond: Vec<usize>,
}

/// Every link's residual and `χ²` at the solution `x` (inactive ones too, for the report), and
/// the active links beyond their gate.
fn score_links(links: &mut [InterLink], rows: &[LinkRow], x: &DVector<f64>) -> GateCheck {
    let mut beyond = Vec::new();
    for (i, (l, t)) in links.iter_mut().zip(rows).enumerate() {
        let mut pred = Vector2::zeros();
        for (start, j) in t {
            let xi = x.rows(*start, j.ncols());
            pred += j * xi;
        }
        let e = pred - Vector2::new(l.m[0], l.m[1]);
        l.residual_m = [e[0], e[1]];
        l.chi2 = (e.transpose() * l.info * e)[(0, 0)];
        if l.active && l.chi2 > l.gate_chi2 {
            beyond.push(i);
        }
    }
    GateCheck { beyond }
}

/// Deactivate the links one round of the worst-first gate takes out
/// ([`seachange_core::chi2::gate_rejections`]): every link beyond four times its gate, or,
/// when there is none, the worst.
fn reject_links(links: &mut [InterLink], gate: &GateCheck) {
    let beyond: Vec<(usize, f64)> = gate
        .beyond
        .iter()
        .map(|&i| (i, links[i].chi2 / links[i].gate_chi2))
        .collect();
    for i in seachange_core::chi2::gate_rejections(&beyond) {
        links[i].active = false;
    }
}

/// Every submap's `δ` (north, east) of the solution `x`, in global submap order.
fn submap_deltas(x: &DVector<f64>, lay: &Layout, owner: &[(usize, usize)]) -> Vec<[f64; 2]> {
    owner
        .iter()
        .map(|&(s, k)| {
            let i = lay.delta(s, k);
            [x[i], x[i + 1]]
        })
        .collect()
}

/// Every session's anchor correction `(dtₙ, dtₑ, dψ)` of the solution `x`.
fn anchor_deltas(x: &DVector<f64>, lay: &Layout, sessions: usize) -> Vec<[f64; 3]> {
    (0..sessions)
        .map(|s| {
            let i = lay.anchor(s);
            [x[i], x[i + 1], x[i + 2]]
        })
        .collect()
}

/// Per-session 3×3 covariance blocks of the anchors, and per pair `a < b` the relative
/// covariance, from the anchors' rows and columns of `H⁻¹` only (the ones published).
fn anchor_covariances(
    chol: &crate::dense_llt::DenseLlt,
    lay: &Layout,
    sessions: usize,
) -> (Vec<Matrix3<f64>>, Vec<PairCov3>) {
    let idx: Vec<usize> = (0..sessions)
        .flat_map(|s| {
            let i = lay.anchor(s);
            (0..3).map(move |k| i + k)
        })
        .collect();
    let cov = inverse_block(chol, &idx);
    let anchor_cov = (0..sessions)
        .map(|s| cov.fixed_view::<3, 3>(3 * s, 3 * s).into_owned())
        .collect();
    let starts: Vec<usize> = (0..sessions).map(|s| 3 * s).collect();
    let relative = crate::relative::pair_blocks(&cov, &starts, 3)
        .into_iter()
        .map(|(a, b, m)| (a, b, m.fixed_view::<3, 3>(0, 0).into_owned()))
        .collect();
    (anchor_cov, relative)
}

/// A session's submap clouds from its map's points and their ping indices, given each
/// submap's ping range and middle time.
pub fn submap_clouds(
    map: &SessionMap,
    ping_of_point: &[u32],
    ranges: &[(usize, usize, f64)],
    session: usize,
) -> Vec<SubmapCloud> {
    let mut out: Vec<SubmapCloud> = ranges
        .iter()
        .map(|&(a, b, t)| SubmapCloud {
            session,
            t_mid_s: t,
            pings: (a, b),
            points: Vec::new(),
        })
        .collect();
    for (p, &ping) in map.points.iter().zip(ping_of_point) {
        let ping = ping as usize;
        let k = ranges.partition_point(|r| r.1 <= ping);
        if let Some(c) = out.get_mut(k)
            && c.pings.0 <= ping
            && ping < c.pings.1
        {
            c.points.push(*p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two sessions over one terrain: session 1's second half is bent 5 cm east of where its
    /// rigid placement puts it. The joint solve moves those submaps, not the first half.
    #[test]
    fn a_bent_session_is_straightened_by_inter_session_links() {
        let terrain = |x: f64, y: f64| {
            0.3 * (0.9 * x).sin() * (0.7 * y).cos() + 0.1 * (2.3 * x + 1.1 * y).sin()
        };
        let cloud = |s: usize, x0: f64, bend: f64| {
            let mut pts = Vec::new();
            for i in 0..40 {
                for j in 0..40 {
                    let (x, y) = (x0 + i as f64 * 0.05, -1.0 + j as f64 * 0.05);
                    pts.push([x as f32, (y + bend) as f32, terrain(x, y) as f32]);
                }
            }
            SubmapCloud {
                session: s,
                t_mid_s: x0,
                pings: (0, 1),
                points: pts,
            }
        };
        let n = 6;
        // Session 0 is stiff; session 1 is stiff too except between submaps 2 and 3, where
        // the bend is.
        let s0 = SessionSubmaps {
            submaps: (0..n).map(|k| cloud(0, k as f64 * 1.5, 0.0)).collect(),
            chain_var_m2: vec![[1e-8, 1e-8]; n - 1],
            links: Vec::new(),
        };
        let mut chain = vec![[1e-8, 1e-8]; n - 1];
        chain[n / 2 - 1] = [1.0, 1.0];
        let s1 = SessionSubmaps {
            submaps: (0..n)
                .map(|k| cloud(1, k as f64 * 1.5, if k >= n / 2 { 0.05 } else { 0.0 }))
                .collect(),
            chain_var_m2: chain,
            links: Vec::new(),
        };
        let sessions = vec![s0, s1];
        let anchors = vec![Pose4::default(); 2];
        let (links, centroids) = inter_links(&sessions, &anchors, &|_, _| false);
        assert!(links.len() >= n, "{} links", links.len());
        let prior = vec![[1.0, 1.0, 0.05, 0.01]; 2];
        let r = solve(
            &sessions,
            &anchors,
            &prior,
            links,
            &centroids,
            &Beacons::default(),
        )
        .unwrap();
        // Session 1's bent submaps move back (−5 cm east) relative to its straight ones.
        let d = |g: usize| r.delta_m[g][1] - r.anchor_delta[1][1];
        let (first, last) = (d(n), d(2 * n - 1));
        assert!(
            ((last - first) + 0.05).abs() < 0.015,
            "bend removed: {first} {last}"
        );
    }

    /// Two sessions of 2 and 1 submaps (10 m apart), stiff chains, no intra-session links.
    fn two_sessions() -> Vec<SessionSubmaps> {
        let sub = |s: usize, x: f32| SubmapCloud {
            session: s,
            t_mid_s: 0.0,
            pings: (0, 1),
            points: vec![[x, 0.0, 1.0]],
        };
        vec![
            SessionSubmaps {
                submaps: vec![sub(0, 0.0), sub(0, 10.0)],
                chain_var_m2: vec![[1e-4, 1e-4]],
                links: Vec::new(),
            },
            SessionSubmaps {
                submaps: vec![sub(1, 0.0)],
                chain_var_m2: Vec::new(),
                links: Vec::new(),
            },
        ]
    }

    fn link(a: usize, b: usize, m: [f64; 2]) -> InterLink {
        InterLink {
            a,
            b,
            m,
            info: Matrix2::identity() * 1e4,
            residual_m: [f64::NAN; 2],
            chi2: f64::NAN,
            gate_chi2: LINK_GATE_CHI2,
            active: true,
            overlap: crate::link_overlap::LinkOverlap::default(),
        }
    }

    #[test]
    fn submap_owners_enumerates_sessions_in_order() {
        assert_eq!(submap_owners(&two_sessions()), vec![(0, 0), (0, 1), (1, 0)]);
        assert!(submap_owners(&[]).is_empty());
    }

    #[test]
    fn link_rows_are_b_minus_a_move_jacobians() {
        let sessions = two_sessions();
        let lay = Layout::new(&sessions, 0);
        let anchors = [
            Pose4::default(),
            Pose4 {
                yaw_rad: 0.3,
                ..Pose4::default()
            },
        ];
        let centroids = [[0.0, 0.0], [10.0, 0.0], [1.0, 2.0]];
        let owner = submap_owners(&sessions);
        let rows = link_rows(&[link(1, 2, [0.0; 2])], &owner, &lay, &anchors, &centroids);
        let (jd_b, ja_b) = move_jacobian(&anchors[1], centroids[2]);
        let (jd_a, ja_a) = move_jacobian(&anchors[0], centroids[1]);
        let want = vec![
            (lay.delta(1, 0), jd_b),
            (lay.anchor(1), ja_b),
            (lay.delta(0, 1), -jd_a),
            (lay.anchor(0), -ja_a),
        ];
        assert_eq!(rows, vec![want]);
    }

    #[test]
    fn prior_problem_alone_keeps_the_rigid_solution() {
        // Without inter-session links nothing moves a submap, the anchors' corrections undo
        // their priors' means (θ + d ~ N(0, σ²)) and an unobserved beacon stays put.
        let sessions = two_sessions();
        let positions = [[1.0, 2.0, 3.0]];
        let beacons = Beacons {
            obs: &[],
            positions_m: &positions,
        };
        let lay = Layout::new(&sessions, 1);
        let anchors = [
            Pose4 {
                x_m: 0.5,
                y_m: -0.2,
                z_m: 0.0,
                yaw_rad: 0.01,
            },
            Pose4::default(),
        ];
        let prior = [[1.0, 1.0, 1.0, 0.1]; 2];
        let pb = prior_problem(&lay, &sessions, &anchors, &prior, &beacons);
        assert_eq!(pb.h.nrows(), lay.n);
        assert_eq!(pb.h[(lay.beacon(0), lay.beacon(0))], 1e-6);
        let x = crate::dense_llt::DenseLlt::new(&pb.h)
            .unwrap()
            .solve_vector(&pb.g);
        let a = anchor_deltas(&x, &lay, 2);
        assert!((a[0][0] + 0.5).abs() < 1e-9 && (a[0][1] - 0.2).abs() < 1e-9);
        assert!((a[0][2] + 0.01).abs() < 1e-9 && a[1].iter().all(|v| v.abs() < 1e-9));
        let d = submap_deltas(&x, &lay, &submap_owners(&sessions));
        assert!(d.iter().flatten().all(|v| v.abs() < 1e-9), "{d:?}");
        assert!(x[lay.beacon(0)].abs() < 1e-9 && x[lay.beacon(0) + 1].abs() < 1e-9);
    }

    #[test]
    fn add_link_factors_adds_active_links_only() {
        let sessions = two_sessions();
        let lay = Layout::new(&sessions, 0);
        let anchors = [Pose4::default(); 2];
        let centroids = [[0.0, 0.0], [10.0, 0.0], [1.0, 2.0]];
        let owner = submap_owners(&sessions);
        let mut links = vec![link(0, 2, [0.1, 0.0])];
        let rows = link_rows(&links, &owner, &lay, &anchors, &centroids);
        links[0].active = false;
        let mut off = Problem::new(lay.n);
        add_link_factors(&mut off, &links, &rows);
        assert!(off.h.iter().chain(off.g.iter()).all(|&v| v == 0.0));
        links[0].active = true;
        let mut on = Problem::new(lay.n);
        add_link_factors(&mut on, &links, &rows);
        let mut want = Problem::new(lay.n);
        want.add(&rows[0], Vector2::new(0.1, 0.0), &links[0].info);
        assert_eq!((on.h, on.g), (want.h, want.g));
    }

    #[test]
    fn score_links_and_reject_links_gate_worst_first() {
        let sessions = two_sessions();
        let lay = Layout::new(&sessions, 0);
        let anchors = [Pose4::default(); 2];
        let centroids = [[0.0, 0.0], [10.0, 0.0], [1.0, 2.0]];
        let owner = submap_owners(&sessions);
        // At x = 0 every residual is −m: χ² = 1e4·|m|² against a gate of LINK_GATE_CHI2.
        let g = LINK_GATE_CHI2;
        let m = |chi2: f64| [(chi2 / 1e4).sqrt(), 0.0];
        let mut links = vec![
            link(0, 2, m(0.5 * g)),
            link(1, 2, m(2.0 * g)),
            link(0, 2, m(3.0 * g)),
        ];
        links[2].active = false;
        let rows = link_rows(&links, &owner, &lay, &anchors, &centroids);
        let x = DVector::zeros(lay.n);
        let gate = score_links(&mut links, &rows, &x);
        assert!((links[1].chi2 - 2.0 * g).abs() < 1e-9 * g);
        assert_eq!(links[1].residual_m, [-links[1].m[0], 0.0]);
        assert!(links[2].chi2 > 0.0, "inactive links are scored too");
        assert_eq!(gate.beyond, vec![1]);
        assert!((links[1].chi2 / links[1].gate_chi2 - 2.0).abs() < 1e-9);
        reject_links(&mut links, &gate);
        assert_eq!(
            links.iter().map(|l| l.active).collect::<Vec<_>>(),
            [true, false, false]
        );
        // Beyond four times the gate, all such links go at once, not only the worst.
        let mut links = vec![
            link(0, 2, m(5.0 * g)),
            link(1, 2, m(6.0 * g)),
            link(0, 2, m(2.0 * g)),
        ];
        let rows = rows_for(&links, &lay, &anchors, &centroids);
        let gate = score_links(&mut links, &rows, &x);
        assert_eq!(gate.beyond, vec![0, 1, 2]);
        reject_links(&mut links, &gate);
        assert_eq!(
            links.iter().map(|l| l.active).collect::<Vec<_>>(),
            [false, false, true]
        );
        let mut quiet = vec![link(0, 2, m(0.5 * g))];
        let rows = rows_for(&quiet, &lay, &anchors, &centroids);
        let gate = score_links(&mut quiet, &rows, &x);
        assert_eq!(gate, GateCheck { beyond: Vec::new() });
    }

    fn rows_for(
        links: &[InterLink],
        lay: &Layout,
        anchors: &[Pose4],
        centroids: &[[f64; 2]],
    ) -> Vec<LinkRow> {
        link_rows(
            links,
            &submap_owners(&two_sessions()),
            lay,
            anchors,
            centroids,
        )
    }

    #[test]
    fn solution_parts_read_their_unknowns() {
        let sessions = two_sessions();
        let lay = Layout::new(&sessions, 0);
        let x = DVector::from_iterator(lay.n, (0..lay.n).map(|i| i as f64));
        let d = submap_deltas(&x, &lay, &submap_owners(&sessions));
        assert_eq!(d, vec![[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]);
        assert_eq!(
            anchor_deltas(&x, &lay, 2),
            vec![[6.0, 7.0, 8.0], [9.0, 10.0, 11.0]]
        );
    }

    #[test]
    fn anchor_covariances_are_blocks_of_the_inverse() {
        // A random SPD H over two sessions' unknowns.
        let lay = Layout::new(&two_sessions(), 0);
        let n = lay.n;
        let a = DMatrix::from_fn(n, n, |r, c| ((r * 7 + c * 3) as f64 * 0.37).sin());
        let h = &a * a.transpose() + DMatrix::identity(n, n);
        let chol = crate::dense_llt::DenseLlt::new(&h).unwrap();
        let (cov, relative) = anchor_covariances(&chol, &lay, 2);
        let inv = h.try_inverse().unwrap();
        let block = |i: usize, j: usize| inv.fixed_view::<3, 3>(i, j).into_owned();
        let (a0, a1) = (lay.anchor(0), lay.anchor(1));
        assert!((cov[0] - block(a0, a0)).abs().max() < 1e-10);
        assert!((cov[1] - block(a1, a1)).abs().max() < 1e-10);
        assert_eq!(relative.len(), 1);
        let (ra, rb, rel) = &relative[0];
        assert_eq!((*ra, *rb), (0, 1));
        let want = block(a0, a0) + block(a1, a1) - block(a0, a1) - block(a1, a0);
        assert!((rel - want).abs().max() < 1e-10);
    }
}
