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

use nalgebra::{DMatrix, DVector, Matrix4, Vector4};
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
    /// Squared Mahalanobis residual of each link at the solution.
    pub link_chi2: Vec<f64>,
    /// Links kept (false: rejected by the gate).
    pub link_active: Vec<bool>,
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

/// One Gauss–Newton solve with the given active links.
fn solve_once(
    prior_sigma: &[[f64; 4]],
    links: &[AnchorLink],
    active: &[bool],
) -> (DVector<f64>, DMatrix<f64>, usize) {
    let n = prior_sigma.len();
    let mut x = DVector::zeros(4 * n);
    let mut h = DMatrix::zeros(4 * n, 4 * n);
    let mut iterations = 0;
    for it in 0..30 {
        iterations = it + 1;
        h = DMatrix::zeros(4 * n, 4 * n);
        let mut g = DVector::zeros(4 * n);
        for (s, sig) in prior_sigma.iter().enumerate() {
            for k in 0..4 {
                let w = 1.0 / (sig[k] * sig[k]);
                h[(4 * s + k, 4 * s + k)] += w;
                g[4 * s + k] += w * x[4 * s + k];
            }
        }
        for (l, _) in links.iter().zip(active).filter(|(_, a)| **a) {
            let (e, [ja, jb]) = link_jacobian(l, &x);
            let blocks = [(l.a, ja), (l.b, jb)];
            for (i, ji) in &blocks {
                let gi = ji.transpose() * l.information * e;
                for k in 0..4 {
                    g[4 * i + k] += gi[k];
                }
                for (j, jj) in &blocks {
                    let hij = ji.transpose() * l.information * jj;
                    for r in 0..4 {
                        for c in 0..4 {
                            h[(4 * i + r, 4 * j + c)] += hij[(r, c)];
                        }
                    }
                }
            }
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

/// Solve the anchors with the gate loop.
pub fn solve_anchors(
    prior_sigma: &[[f64; 4]],
    links: &[AnchorLink],
    gate_chi2: f64,
) -> AnchorSolution {
    let mut active = vec![true; links.len()];
    loop {
        let (x, h, iterations) = solve_once(prior_sigma, links, &active);
        let chi2: Vec<f64> = links
            .iter()
            .map(|l| {
                let e = link_residual(l, &pose_at(&x, l.a), &pose_at(&x, l.b));
                (e.transpose() * l.information * e)[0]
            })
            .collect();
        let worst = (0..links.len())
            .filter(|&i| active[i] && chi2[i] > gate_chi2)
            .max_by(|&i, &j| chi2[i].total_cmp(&chi2[j]));
        if let Some(w) = worst {
            active[w] = false;
            continue;
        }
        let n = prior_sigma.len();
        let cov = h
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| DMatrix::from_element(4 * n, 4 * n, f64::NAN));
        return AnchorSolution {
            anchors: (0..n).map(|s| pose_at(&x, s)).collect(),
            covariance: (0..n)
                .map(|s| cov.fixed_view::<4, 4>(4 * s, 4 * s).into_owned())
                .collect(),
            link_chi2: chi2,
            link_active: active,
            iterations,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let sol = solve_anchors(&sig, &links, 18.47);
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
        let sol = solve_anchors(&[[1.0, 1.0, 0.05, 0.005]; 3], &links, 18.47);
        assert_eq!(sol.link_active, vec![true, true, false, true]);
        let m = sol.anchors[0].compose(&sol.anchors[1].inverse());
        assert!(m.difference(&links[0].a_from_b).norm() < 1e-3);
    }
}
