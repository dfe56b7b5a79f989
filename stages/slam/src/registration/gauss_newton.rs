//! Robust Gauss–Newton on the height-field residual (step 2 of
//! [`register`](super::register)): residuals and Jacobians of `b`'s cells against `a`,
//! Huber-weighted normal equations, the coarse-to-fine refinement with eigen-truncated steps,
//! and the re-convergence confined to the observed subspace once the information is known.

use super::information::Spectrum;
use super::{RegistrationParams, Surface};
use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use nalgebra::{Matrix4, Vector4};

/// Residuals with Jacobians, `None` off the target surface.
pub(super) type Residuals = Vec<Option<(f64, Vector4<f64>)>>;

/// Per-iteration normal equations of the height-field residuals.
pub(super) struct Normal {
    pub h: Matrix4<f64>,
    pub g: Vector4<f64>,
    pub wrr: f64,
    pub wsum: f64,
    pub n: usize,
}

/// The finest level after refinement: normal equations, robust σ, residuals and the cell
/// indices (into `b`'s finest field) they belong to.
pub(super) struct FinalLevel {
    pub normal: Normal,
    pub sigma: f64,
    pub residuals: Residuals,
    pub cells: Vec<usize>,
}

/// Residuals of b's cells against a under θ; `None` entries for cells off a.
pub(super) fn residuals(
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

pub(super) fn robust_sigma(res: &[Option<(f64, Vector4<f64>)>]) -> f64 {
    let mut a: Vec<f64> = res.iter().flatten().map(|(r, _)| r.abs()).collect();
    if a.is_empty() {
        return f64::NAN;
    }
    let mid = a.len() / 2;
    let (_, m, _) = a.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * *m).max(1e-6)
}

pub(super) fn normal(res: &[Option<(f64, Vector4<f64>)>], sigma: f64, k: f64) -> Normal {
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

/// Indices of `field`'s non-empty cells.
pub(super) fn occupied_cells(field: &HeightField) -> Vec<usize> {
    (0..field.count.len())
        .filter(|&i| field.count[i] > 0)
        .collect()
}

/// The mean points `[x, y, z]` of `field`'s cells `idx`.
pub(super) fn cell_points(field: &HeightField, idx: &[usize]) -> Vec<[f64; 3]> {
    idx.iter()
        .map(|&i| [field.mx_m[i], field.my_m[i], field.zmean_m[i]])
        .collect()
}

/// RMS horizontal radius of `b`'s cells (at least 1 m): the length that scales yaw into
/// metres so that every eigenvalue of the information is an inverse squared metre.
pub(super) fn rms_radius(b: &HeightField) -> f64 {
    let pts = b.cell_points();
    let s: f64 = pts.iter().map(|(q, _)| q[0] * q[0] + q[1] * q[1]).sum();
    (s / pts.len().max(1) as f64).sqrt().max(1.0)
}

/// True when a step no longer moves the estimate (10 µm, 0.1 µrad).
fn converged(step: &Vector4<f64>) -> bool {
    step[0].hypot(step[1]).hypot(step[2]) < 1e-5 && step[3].abs() < 1e-7
}

/// Robust Gauss–Newton of `pts` (b's cells) against `a` from `th`, at most `max_iterations`
/// steps from the eigen-truncated pseudo-inverse of `JᵀWJ` (yaw scaled by `rho`). Returns
/// the estimate, the iterations taken and the residuals at the estimate. The residuals
/// evaluated after a step (for the robust σ) are those the next step starts from, so each
/// pose is evaluated once.
pub(super) fn refine_level(
    a: &HeightField,
    pts: &[[f64; 3]],
    th: Pose4,
    rho: f64,
    p: &RegistrationParams,
) -> (Pose4, usize, Residuals) {
    let mut th = th;
    let mut iterations = 0;
    let mut sigma = f64::NAN;
    let mut res = residuals(a, pts, &th, p.estimate_yaw);
    for it in 0..p.max_iterations.max(1) {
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
        res = residuals(a, pts, &th, p.estimate_yaw);
        sigma = robust_sigma(&res);
        if converged(&step) {
            break;
        }
    }
    (th, iterations, res)
}

/// Coarse-to-fine refinement of `th` over the first `levels` levels of both pyramids, then
/// the finest level's normal equations at the result. Returns the estimate, the iterations
/// of all levels and the finest level (`None` without levels).
pub(super) fn refine(
    a: &Surface,
    b: &Surface,
    levels: usize,
    th: Pose4,
    rho: f64,
    p: &RegistrationParams,
) -> (Pose4, usize, Option<FinalLevel>) {
    let mut th = th;
    let mut iterations = 0;
    let mut last = None;
    for lvl in (0..levels).rev() {
        let (al, bl) = (&a.levels[lvl], &b.levels[lvl]);
        let idx = occupied_cells(bl);
        let pts = cell_points(bl, &idx);
        let (t, n, res) = refine_level(al, &pts, th, rho, p);
        th = t;
        iterations += n;
        if lvl == 0 {
            let sg = robust_sigma(&res);
            let nm = normal(&res, sg, p.huber_k);
            last = Some(FinalLevel {
                normal: nm,
                sigma: sg,
                residuals: res,
                cells: idx,
            });
        }
    }
    (th, iterations, last)
}

/// `th` with its component in the unobserved subspace reset to `prior`:
/// `prior + P (th − prior)`, `P` the projector onto the observed subspace.
pub(super) fn hold_unobserved_at_prior(th: &Pose4, prior: &Pose4, proj: &Matrix4<f64>) -> Pose4 {
    let d = th.difference(prior);
    Pose4::from_vector(&(prior.to_vector() + proj * d))
}

/// Gauss–Newton of `pts` (b's finest cells) against `a` (finest) with steps confined to the
/// observed subspace of `spec` (Huber threshold from the fixed `sigma`), when that subspace is
/// neither empty nor everything: the projection alone would leak the search's arbitrary
/// offset along unobserved directions into observed ones that mix with them. Returns the
/// estimate and the iterations taken.
pub(super) fn reconverge_in_subspace(
    a: &HeightField,
    pts: &[[f64; 3]],
    th: Pose4,
    spec: &Spectrum,
    rho: f64,
    sigma: f64,
    p: &RegistrationParams,
) -> (Pose4, usize) {
    let mut th = th;
    let mut iterations = 0;
    if !(spec.rank() < 4 && spec.rank() > 0) {
        return (th, iterations);
    }
    let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / rho));
    let cols = spec.informative_vectors();
    let r = cols.len();
    for _ in 0..p.max_iterations.max(1) {
        let res = residuals(a, pts, &th, p.estimate_yaw);
        let nm = normal(&res, sigma, p.huber_k);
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
        if converged(&step) {
            break;
        }
    }
    (th, iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::tests::shifted_pair;

    #[test]
    fn refine_recovers_the_shift_of_a_shifted_surface() {
        let (a, b, truth) = shifted_pair();
        let start = Pose4::translation(4.15, 2.9, 0.45);
        let p = RegistrationParams::default();
        let rho = rms_radius(&b.levels[0]);
        let (th, iterations, fin) = refine(&a, &b, 3, start, rho, &p);
        let e = th.difference(&truth);
        assert!(e[0].hypot(e[1]) < 0.01, "horizontal error {e}");
        assert!(e[2].abs() < 0.01, "vertical error {e}");
        assert_eq!(e[3], 0.0, "yaw is not estimated by default: {e}");
        assert!(iterations >= 3, "{iterations}");
        let fin = fin.expect("three levels give a finest level");
        assert_eq!(fin.cells.len(), fin.residuals.len());
        assert!(fin.normal.n > 5000, "{}", fin.normal.n);
        assert!(fin.sigma < 0.01, "{}", fin.sigma);
    }

    #[test]
    fn refine_without_levels_has_no_final_level() {
        let (a, b, truth) = shifted_pair();
        let p = RegistrationParams::default();
        let (th, iterations, fin) = refine(&a, &b, 0, truth, 1.0, &p);
        assert_eq!((th, iterations), (truth, 0));
        assert!(fin.is_none());
    }

    #[test]
    fn reconverge_moves_only_along_the_observed_subspace() {
        let (a, b, _) = shifted_pair();
        let start = Pose4::translation(4.05, 3.2, 0.5);
        let p = RegistrationParams::default();
        // Only x observed.
        let h = Matrix4::from_diagonal(&Vector4::new(1e4, 0.0, 0.0, 0.0));
        let spec = Spectrum::new(&h, 1.0, 0.25, 1e-6, f64::INFINITY, None);
        assert_eq!(spec.rank(), 1);
        let b0 = &b.levels[0];
        let pts = cell_points(b0, &occupied_cells(b0));
        let (th, iterations) =
            reconverge_in_subspace(&a.levels[0], &pts, start, &spec, 1.0, 0.01, &p);
        assert!(iterations >= 1);
        assert_eq!(
            (th.y_m, th.z_m, th.yaw_rad),
            (start.y_m, start.z_m, start.yaw_rad)
        );
        assert!((th.x_m - start.x_m).abs() > 1e-3, "x moved: {th:?}");
        // The full rank (and the empty) subspace are left alone.
        let full = Spectrum::new(
            &Matrix4::identity().scale(1e4),
            1.0,
            0.25,
            1e-6,
            f64::INFINITY,
            None,
        );
        assert_eq!(full.rank(), 4);
        assert_eq!(
            reconverge_in_subspace(&a.levels[0], &pts, start, &full, 1.0, 0.01, &p),
            (start, 0)
        );
    }

    #[test]
    fn hold_unobserved_at_prior_keeps_only_the_observed_component() {
        let prior = Pose4::translation(1.0, 2.0, 3.0);
        let th = Pose4 {
            x_m: 1.5,
            y_m: 2.5,
            z_m: 2.0,
            yaw_rad: 0.1,
        };
        let proj = Matrix4::from_diagonal(&Vector4::new(1.0, 0.0, 1.0, 0.0));
        let h = hold_unobserved_at_prior(&th, &prior, &proj);
        assert_eq!((h.x_m, h.y_m, h.z_m, h.yaw_rad), (1.5, 2.0, 2.0, 0.0));
    }

    #[test]
    fn robust_sigma_is_the_scaled_median_absolute_residual() {
        let j = Vector4::new(0.0, 0.0, 1.0, 0.0);
        let res = vec![Some((1.0, j)), None, Some((-2.0, j)), Some((3.0, j))];
        assert!((robust_sigma(&res) - 1.4826 * 2.0).abs() < 1e-12);
        assert!(robust_sigma(&[None]).is_nan());
        assert_eq!(robust_sigma(&[Some((0.0, j))]), 1e-6);
    }

    #[test]
    fn normal_downweights_residuals_beyond_the_huber_threshold() {
        let j = Vector4::new(1.0, 0.0, 1.0, 0.0);
        let res = vec![Some((0.5, j)), Some((10.0, j)), None];
        let nm = normal(&res, 1.0, 1.0);
        assert_eq!(nm.n, 2);
        assert!((nm.wsum - 1.1).abs() < 1e-12, "{}", nm.wsum);
        assert!((nm.wrr - (0.25 + 0.1 * 100.0)).abs() < 1e-12, "{}", nm.wrr);
        assert!((nm.g[0] - (0.5 + 0.1 * 10.0)).abs() < 1e-12);
        assert!((nm.h[(0, 0)] - 1.1).abs() < 1e-12);
        assert_eq!(nm.h[(1, 1)], 0.0);
    }
}
