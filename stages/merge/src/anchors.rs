//! The joint solve of one anchor per session.
//!
//! Each session `s` keeps its own frame; its anchor `θ_s = (x, y, z, ψ)` is the 4-DoF
//! transform `p_s = θ_s(p_c) = Rz(ψ)·p_c + t` from the common frame to the session's frame (both
//! relative to the site centre): its translation is the session's horizontal offset, its `z`
//! the session's depth bias (+ = the session reads deeper) and `ψ` its map's heading error.
//!
//! * A session-pair link measures `a_from_b = M` with information `Λ` (from the terrain
//!   registration): `θ_a = M ∘ θ_b`, residual `e = (M ∘ θ_b) ⊖ θ_a`.
//! * A prior per session, `θ_s ~ N(0, diag(σ_n², σ_e², σ_b², σ_ψ²))`, says what its absolute
//!   sensors know: horizontal σ from its USBL/LBL-georeferenced SLAM, the depth sensor's bias
//!   σ, the heading's. Because the sessions' absolute errors are independent, the common frame
//!   is their information-weighted mean (the USBL biases average), and no anchor has to be
//!   fixed: the priors make the problem full rank.
//!
//! Gauss–Newton on the stacked residuals (central-difference Jacobians of the 8 parameters of
//! each link: the problem has 4 unknowns per session, so a dense solve is exact and cheap);
//! the anchors' covariance is the inverse of the final information matrix. Links whose
//! squared Mahalanobis residual `eᵀΛe` exceeds the gate are rejected worst first, one at a
//! time, and the problem re-solved (possible only where links form loops).
//!
//! * An LBL beacon ranged by several sessions ([`crate::beacons`]) is one unknown `p`
//!   (common frame) with a factor `θₛ(p) − bₛ ~ N(0, Σₛ)` per session, gated like the links
//!   ([`BEACON_GATE_CHI2`]).

use crate::beacons::BeaconObs;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, SMatrix, Vector3, Vector4};
use seachange_slam::pose4::Pose4;

/// A session-pair measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorLink {
    /// Session `a`.
    pub a: usize,
    /// Session `b`.
    pub b: usize,
    /// Measured `a_from_b`.
    pub a_from_b: Pose4,
    /// Information of `[x, y, z, yaw]`.
    pub information: Matrix4<f64>,
}

/// The solution.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorSolution {
    /// `session_from_common` per session.
    pub anchors: Vec<Pose4>,
    /// Covariance of each anchor's `[x, y, z, yaw]`.
    pub covariance: Vec<Matrix4<f64>>,
    /// Covariance of every session pair's relative anchor ([`crate::relative`]).
    pub relative: Vec<crate::relative::RelativeCov>,
    /// Squared Mahalanobis residual of each link at the solution.
    pub link_chi2: Vec<f64>,
    /// Links kept (false: rejected by the gate).
    pub link_active: Vec<bool>,
    /// Each shared beacon's position in the common frame about the site centre, m.
    pub beacons_m: Vec<[f64; 3]>,
    /// Squared Mahalanobis residual of each beacon factor at the solution.
    pub beacon_chi2: Vec<f64>,
    /// Residual `θₛ(p) − bₛ` of each beacon factor (session frame, NED), m.
    pub beacon_residual_m: Vec<[f64; 3]>,
    /// Beacon factors kept.
    pub beacon_active: Vec<bool>,
    /// Gauss–Newton iterations of the last solve.
    pub iterations: usize,
}

fn pose_at(x: &DVector<f64>, s: usize) -> Pose4 {
    Pose4::from_vector(&Vector4::new(
        x[4 * s],
        x[4 * s + 1],
        x[4 * s + 2],
        x[4 * s + 3],
    ))
}

fn link_residual(l: &AnchorLink, ta: &Pose4, tb: &Pose4) -> Vector4<f64> {
    l.a_from_b.compose(tb).difference(ta)
}

fn link_jacobian(l: &AnchorLink, x: &DVector<f64>) -> (Vector4<f64>, [Matrix4<f64>; 2]) {
    let (ta, tb) = (pose_at(x, l.a), pose_at(x, l.b));
    let e0 = link_residual(l, &ta, &tb);
    let mut ja = Matrix4::zeros();
    let mut jb = Matrix4::zeros();
    for k in 0..4 {
        let h = if k == 3 { 1e-7 } else { 1e-6 };
        let mut d = Vector4::zeros();
        d[k] = h;
        let plus = |p: &Pose4| Pose4::from_vector(&(p.to_vector() + d));
        let minus = |p: &Pose4| Pose4::from_vector(&(p.to_vector() - d));
        let ca =
            (link_residual(l, &plus(&ta), &tb) - link_residual(l, &minus(&ta), &tb)) / (2.0 * h);
        let cb =
            (link_residual(l, &ta, &plus(&tb)) - link_residual(l, &ta, &minus(&tb))) / (2.0 * h);
        ja.set_column(k, &ca);
        jb.set_column(k, &cb);
    }
    (e0, [ja, jb])
}

/// χ² gate of a shared beacon's factor (3 dof, 99.9 %).
pub const BEACON_GATE_CHI2: f64 = 16.27;
/// Variance of the weak prior that keeps a beacon whose factors were all gated out
/// determined, m² (it then follows its initial position and carries no information).
const BEACON_FREE_VAR_M2: f64 = 1e6;

/// What the anchors are solved from: session-pair links and shared-beacon factors.
#[derive(Debug, Clone, Copy)]
pub struct AnchorInputs<'a> {
    /// `[north, east, down, yaw]` prior σ per session.
    pub prior_sigma: &'a [[f64; 4]],
    /// Session-pair links.
    pub links: &'a [AnchorLink],
    /// Shared-beacon factors.
    pub beacons: &'a [BeaconObs],
    /// Number of shared beacons (`BeaconObs::beacon` < this).
    pub beacon_count: usize,
}

fn beacon_at(x: &DVector<f64>, n: usize, k: usize) -> [f64; 3] {
    let i = 4 * n + 3 * k;
    [x[i], x[i + 1], x[i + 2]]
}

fn beacon_residual(o: &BeaconObs, anchor: &Pose4, p: &[f64; 3]) -> Vector3<f64> {
    Vector3::from(anchor.apply(p)) - Vector3::from(o.position_m)
}

/// Residual and Jacobians (anchor 3×4, beacon 3×3) of a beacon factor.
fn beacon_jacobian(
    o: &BeaconObs,
    x: &DVector<f64>,
    n: usize,
) -> (Vector3<f64>, SMatrix<f64, 3, 4>, Matrix3<f64>) {
    let (t, p) = (pose_at(x, o.session), beacon_at(x, n, o.beacon));
    let e0 = beacon_residual(o, &t, &p);
    let mut ja = SMatrix::<f64, 3, 4>::zeros();
    for k in 0..4 {
        let h = if k == 3 { 1e-7 } else { 1e-6 };
        let mut d = Vector4::zeros();
        d[k] = h;
        let plus = Pose4::from_vector(&(t.to_vector() + d));
        let minus = Pose4::from_vector(&(t.to_vector() - d));
        ja.set_column(
            k,
            &((beacon_residual(o, &plus, &p) - beacon_residual(o, &minus, &p)) / (2.0 * h)),
        );
    }
    // θ(p) = Rz(ψ)·p + t is linear in p.
    (e0, ja, t.rotation())
}

/// Add `Jᵀ Λ J` and `Jᵀ Λ e` of one factor with blocks `(first unknown, J)`.
fn accumulate(
    h: &mut DMatrix<f64>,
    g: &mut DVector<f64>,
    blocks: &[(usize, DMatrix<f64>)],
    info: &DMatrix<f64>,
    e: &DVector<f64>,
) {
    for (i, ji) in blocks {
        let jt_info = ji.transpose() * info;
        let gi = &jt_info * e;
        for r in 0..ji.ncols() {
            g[i + r] += gi[r];
        }
        for (j, jj) in blocks {
            let hij = &jt_info * jj;
            for r in 0..ji.ncols() {
                for c in 0..jj.ncols() {
                    h[(i + r, j + c)] += hij[(r, c)];
                }
            }
        }
    }
}

fn dyn_of<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// The initial unknowns: anchors at 0, each beacon at the mean of its sessions' positions.
fn initial(inp: &AnchorInputs<'_>) -> DVector<f64> {
    let n = inp.prior_sigma.len();
    let mut x = DVector::zeros(4 * n + 3 * inp.beacon_count);
    for k in 0..inp.beacon_count {
        let own: Vec<&BeaconObs> = inp.beacons.iter().filter(|o| o.beacon == k).collect();
        for a in 0..3 {
            x[4 * n + 3 * k + a] =
                own.iter().map(|o| o.position_m[a]).sum::<f64>() / own.len().max(1) as f64;
        }
    }
    x
}

/// One Gauss–Newton solve with the given active links and beacon factors.
fn solve_once(
    inp: &AnchorInputs<'_>,
    active: &[bool],
    beacon_active: &[bool],
) -> (DVector<f64>, DMatrix<f64>, usize) {
    let n = inp.prior_sigma.len();
    let dim = 4 * n + 3 * inp.beacon_count;
    let x0 = initial(inp);
    let mut x = x0.clone();
    let mut h = DMatrix::zeros(dim, dim);
    let mut iterations = 0;
    for it in 0..30 {
        iterations = it + 1;
        h = DMatrix::zeros(dim, dim);
        let mut g = DVector::zeros(dim);
        for (s, sig) in inp.prior_sigma.iter().enumerate() {
            for k in 0..4 {
                let w = 1.0 / (sig[k] * sig[k]);
                h[(4 * s + k, 4 * s + k)] += w;
                g[4 * s + k] += w * x[4 * s + k];
            }
        }
        for i in 4 * n..dim {
            h[(i, i)] += 1.0 / BEACON_FREE_VAR_M2;
            g[i] += (x[i] - x0[i]) / BEACON_FREE_VAR_M2;
        }
        for (l, _) in inp.links.iter().zip(active).filter(|(_, a)| **a) {
            let (e, [ja, jb]) = link_jacobian(l, &x);
            let blocks = [(4 * l.a, dyn_of(&ja)), (4 * l.b, dyn_of(&jb))];
            let e = DVector::from_column_slice(e.as_slice());
            accumulate(&mut h, &mut g, &blocks, &dyn_of(&l.information), &e);
        }
        for (o, _) in inp.beacons.iter().zip(beacon_active).filter(|(_, a)| **a) {
            let (e, ja, jp) = beacon_jacobian(o, &x, n);
            let blocks = [
                (4 * o.session, dyn_of(&ja)),
                (4 * n + 3 * o.beacon, dyn_of(&jp)),
            ];
            let e = DVector::from_column_slice(e.as_slice());
            accumulate(&mut h, &mut g, &blocks, &dyn_of(&o.information), &e);
        }
        let Some(chol) = h.clone().cholesky() else {
            break;
        };
        let step = chol.solve(&(-g));
        x += &step;
        if step.amax() < 1e-9 {
            break;
        }
    }
    (x, h, iterations)
}

/// Solve the anchors with the gate loop (links and beacon factors rejected worst first, by
/// their χ² over their gate).
pub fn solve_anchors(inp: &AnchorInputs<'_>, gate_chi2: f64) -> AnchorSolution {
    let (links, beacons) = (inp.links, inp.beacons);
    let mut active = vec![true; links.len()];
    let mut beacon_active = vec![true; beacons.len()];
    let n = inp.prior_sigma.len();
    loop {
        let (x, h, iterations) = solve_once(inp, &active, &beacon_active);
        let chi2: Vec<f64> = links
            .iter()
            .map(|l| {
                let e = link_residual(l, &pose_at(&x, l.a), &pose_at(&x, l.b));
                (e.transpose() * l.information * e)[0]
            })
            .collect();
        let beacon_residual_m: Vec<[f64; 3]> = beacons
            .iter()
            .map(|o| {
                let e = beacon_residual(o, &pose_at(&x, o.session), &beacon_at(&x, n, o.beacon));
                [e[0], e[1], e[2]]
            })
            .collect();
        let beacon_chi2: Vec<f64> = beacons
            .iter()
            .zip(&beacon_residual_m)
            .map(|(o, e)| {
                let e = Vector3::from(*e);
                (e.transpose() * o.information * e)[0]
            })
            .collect();
        let over_links = (0..links.len())
            .filter(|&i| active[i] && chi2[i] > gate_chi2)
            .map(|i| (chi2[i] / gate_chi2, i, false));
        let over_beacons = (0..beacons.len())
            .filter(|&i| beacon_active[i] && beacon_chi2[i] > BEACON_GATE_CHI2)
            .map(|i| (beacon_chi2[i] / BEACON_GATE_CHI2, i, true));
        let worst = over_links
            .chain(over_beacons)
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match worst {
            Some((_, i, false)) => {
                active[i] = false;
                continue;
            }
            Some((_, i, true)) => {
                beacon_active[i] = false;
                continue;
            }
            None => {}
        }
        let dim = 4 * n + 3 * inp.beacon_count;
        let cov = h
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| DMatrix::from_element(dim, dim, f64::NAN));
        return AnchorSolution {
            anchors: (0..n).map(|s| pose_at(&x, s)).collect(),
            covariance: (0..n)
                .map(|s| cov.fixed_view::<4, 4>(4 * s, 4 * s).into_owned())
                .collect(),
            relative: crate::relative::rigid(&cov, n),
            link_chi2: chi2,
            link_active: active,
            beacons_m: (0..inp.beacon_count).map(|k| beacon_at(&x, n, k)).collect(),
            beacon_chi2,
            beacon_residual_m,
            beacon_active,
            iterations,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs<'a>(
        prior_sigma: &'a [[f64; 4]],
        links: &'a [AnchorLink],
        beacons: &'a [BeaconObs],
        beacon_count: usize,
    ) -> AnchorInputs<'a> {
        AnchorInputs {
            prior_sigma,
            links,
            beacons,
            beacon_count,
        }
    }

    /// Session `s` sees beacon `k` (common position `p`) at `θₛ(p)`, σ 1 cm per axis.
    fn beacon(s: usize, k: usize, anchor: &Pose4, p: [f64; 3]) -> BeaconObs {
        BeaconObs {
            session: s,
            beacon: k,
            position_m: anchor.apply(&p),
            information: Matrix3::identity() * 1e4,
        }
    }

    #[test]
    fn shared_beacons_alone_tie_sessions_and_a_wrong_one_is_gated() {
        let truth = [
            Pose4 {
                x_m: 2.0,
                y_m: -1.0,
                z_m: 0.04,
                yaw_rad: 0.003,
            },
            Pose4 {
                x_m: -1.5,
                y_m: 3.0,
                z_m: -0.02,
                yaw_rad: -0.002,
            },
        ];
        let beacons = [[20.0, -15.0, 30.0], [-25.0, 10.0, 31.0], [5.0, 30.0, 29.0]];
        let mut obs: Vec<BeaconObs> = (0..2)
            .flat_map(|s| (0..3).map(move |k| (s, k)))
            .map(|(s, k)| beacon(s, k, &truth[s], beacons[k]))
            .collect();
        let sig = [[3.0, 3.0, 0.05, 0.01]; 2];
        let sol = solve_anchors(&inputs(&sig, &[], &obs, 3), 18.47);
        let rel = sol.anchors[0].compose(&sol.anchors[1].inverse());
        let d = rel.difference(&truth[0].compose(&truth[1].inverse()));
        assert!(
            d.fixed_rows::<3>(0).norm() < 1e-3 && d[3].abs() < 1e-5,
            "{d}"
        );
        assert!(sol.beacon_active.iter().all(|&a| a));
        // Relative σ from three beacons at 1 cm: well below the 3 m priors.
        let s0 = sol.covariance[0][(0, 0)].sqrt();
        assert!(s0 < 2.2, "{s0}");
        // Session 1's estimate of beacon 2 half a metre off: one of beacon 2's two factors is
        // gated out (with two sessions either explains the conflict), nothing else.
        obs[5].position_m[0] += 0.5;
        let sol = solve_anchors(&inputs(&sig, &[], &obs, 3), 18.47);
        let off: Vec<usize> = (0..6).filter(|&i| !sol.beacon_active[i]).collect();
        assert!(off == vec![2] || off == vec![5], "{off:?}");
        let rel = sol.anchors[0].compose(&sol.anchors[1].inverse());
        let d = rel.difference(&truth[0].compose(&truth[1].inverse()));
        // Two beacons left: the 5 cm depth-bias priors pull the vertical by about a millimetre.
        assert!(
            d.fixed_rows::<2>(0).norm() < 1e-3 && d[2].abs() < 3e-3,
            "{d}"
        );
    }

    fn link(a: usize, b: usize, ta: &Pose4, tb: &Pose4, sigma: f64) -> AnchorLink {
        // θ_a = M ∘ θ_b  ⇒  M = θ_a ∘ θ_b⁻¹.
        AnchorLink {
            a,
            b,
            a_from_b: ta.compose(&tb.inverse()),
            information: Matrix4::from_diagonal(&Vector4::new(
                1.0 / (sigma * sigma),
                1.0 / (sigma * sigma),
                1.0 / (sigma * sigma),
                1.0 / (1e-4 * 1e-4),
            )),
        }
    }

    #[test]
    fn relative_offsets_exact_and_frame_is_the_weighted_mean() {
        let truth = [
            Pose4 {
                x_m: 1.0,
                y_m: -2.0,
                z_m: 0.03,
                yaw_rad: 0.002,
            },
            Pose4 {
                x_m: -3.0,
                y_m: 0.5,
                z_m: -0.02,
                yaw_rad: -0.001,
            },
            Pose4 {
                x_m: 2.0,
                y_m: 1.5,
                z_m: 0.01,
                yaw_rad: 0.0,
            },
        ];
        let links = vec![
            link(0, 1, &truth[0], &truth[1], 0.01),
            link(0, 2, &truth[0], &truth[2], 0.01),
            link(1, 2, &truth[1], &truth[2], 0.01),
        ];
        let sig = [[1.0, 1.0, 0.05, 0.005]; 3];
        let sol = solve_anchors(&inputs(&sig, &links, &[], 0), 18.47);
        // Relative anchors are the truth's relative poses.
        for l in &links {
            let m = sol.anchors[l.a].compose(&sol.anchors[l.b].inverse());
            let d = m.difference(&l.a_from_b);
            // The priors (1 m) pull against 1 cm links by ~(0.01/1)² of the offsets.
            assert!(d.norm() < 1e-3, "{d}");
        }
        // Equal priors: the common frame is the mean of the sessions' offsets.
        let mean_x: f64 = sol.anchors.iter().map(|a| a.x_m).sum::<f64>() / 3.0;
        assert!(mean_x.abs() < 5e-3, "{mean_x}");
        // σ of the common frame ≈ 1/√3 of one session's.
        let s = sol.covariance[0][(0, 0)].sqrt();
        assert!((s - 1.0 / 3f64.sqrt()).abs() < 0.01, "{s}");
        assert!(sol.link_active.iter().all(|&a| a));
    }

    #[test]
    fn an_inconsistent_link_in_a_loop_is_rejected() {
        let truth = [
            Pose4::default(),
            Pose4::translation(1.0, 0.0, 0.0),
            Pose4::translation(0.0, 1.0, 0.0),
        ];
        let mut links = vec![
            link(0, 1, &truth[0], &truth[1], 0.01),
            link(0, 2, &truth[0], &truth[2], 0.01),
            link(1, 2, &truth[1], &truth[2], 0.01),
            link(0, 1, &truth[0], &truth[1], 0.01),
        ];
        links[2].a_from_b.x_m += 0.5;
        let sig = [[1.0, 1.0, 0.05, 0.005]; 3];
        let sol = solve_anchors(&inputs(&sig, &links, &[], 0), 18.47);
        assert_eq!(sol.link_active, vec![true, true, false, true]);
        let m = sol.anchors[0].compose(&sol.anchors[1].inverse());
        assert!(m.difference(&links[0].a_from_b).norm() < 1e-3);
    }
}
