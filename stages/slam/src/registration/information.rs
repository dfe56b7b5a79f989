//! The information of a link (step 3 of [`register`](super::register)): the noise-free
//! cross-gradient normal matrix, the effective-sample-size factor of correlated residuals, the
//! eigen-truncation into observed and unobserved directions ([`Spectrum`]), per-axis σ, and
//! the horizontal information with z and yaw marginalised.

use super::RegistrationParams;
use super::gauss_newton::FinalLevel;
use crate::heightfield::HeightField;
use crate::pose4::Pose4;
use nalgebra::{Matrix2, Matrix4, SymmetricEigen, Vector4};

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

    pub(super) fn scale(&self) -> Matrix4<f64> {
        Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, self.rho))
    }

    /// The clamped matrix in unscaled units.
    pub fn information(&self) -> Matrix4<f64> {
        let s = self.scale();
        let hs = self.vectors * Matrix4::from_diagonal(&self.values) * self.vectors.transpose();
        s * hs * s
    }

    /// Pseudo-inverse in unscaled units.
    pub(super) fn pinv(&self) -> Matrix4<f64> {
        let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / self.rho));
        let inv = self.values.map(|l| if l > 0.0 { 1.0 / l } else { 0.0 });
        let ps = self.vectors * Matrix4::from_diagonal(&inv) * self.vectors.transpose();
        sinv * ps * sinv
    }

    /// Projector onto the informative subspace, unscaled units (S⁻¹ P S).
    pub(super) fn projector(&self) -> Matrix4<f64> {
        let mask = self.values.map(|l| if l > 0.0 { 1.0 } else { 0.0 });
        let p = self.vectors * Matrix4::from_diagonal(&mask) * self.vectors.transpose();
        let sinv = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 1.0 / self.rho));
        sinv * p * self.scale()
    }

    /// Number of observed directions.
    pub fn rank(&self) -> usize {
        self.values.iter().filter(|&&l| l > 0.0).count()
    }

    /// The informative eigenvectors (scaled units), in eigen order.
    pub(super) fn informative_vectors(&self) -> Vec<Vector4<f64>> {
        (0..4)
            .filter(|&k| self.values[k] > 0.0)
            .map(|k| self.vectors.column(k).into_owned())
            .collect()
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

/// The link's information at the finest level (`a0`, `b0`, refined `th`, the final level
/// `fin` and its cell points `b_pts`): `Λ = η · Σ w ½(J_a J_bᵀ + J_b J_aᵀ) / σ̂²`,
/// `σ̂² = Σ w r² / (Σ w − 4)`, truncated by [`Spectrum::new`] with the parameters' σ limits and
/// the featureless-floor noise test (yaw scaled by `rho`).
pub(super) fn link_information(
    a0: &HeightField,
    b0: &HeightField,
    fin: &FinalLevel,
    b_pts: &[[f64; 3]],
    th: &Pose4,
    rho: f64,
    p: &RegistrationParams,
) -> Spectrum {
    let nm = &fin.normal;
    let dof = (nm.wsum - 4.0).max(1.0);
    let var = nm.wrr / dof;
    let (rx, ry) = lag_one(b0, &fin.cells, &fin.residuals);
    let inflation = effective_sample_factor(rx, ry);
    // Signal information from independent gradient estimates of a and b (noise-free in
    // expectation), and the spread of that estimate on a featureless floor.
    let cross = cross_normal(a0, b0, b_pts, th, fin.sigma, p.huber_k, p.estimate_yaw);
    let scale = if var > 0.0 { inflation / var } else { 0.0 };
    let info_raw = cross.h * scale;
    let fl = cross.spread * scale;
    let noise_floor = Matrix4::from_diagonal(&Vector4::new(fl, fl, 0.0, fl));
    Spectrum::new(
        &info_raw,
        rho,
        p.max_sigma_m,
        p.relative_eigen_floor,
        1.0 / (p.min_sigma_m * p.min_sigma_m).max(1e-12),
        Some((&noise_floor, p.min_signal_to_noise)),
    )
}

/// 1-σ per axis from `covariance`; infinite for an axis whose unit vector leaks out of the
/// observed subspace (projector `proj`) by 0.1 or more.
pub(super) fn sigma_per_axis(covariance: &Matrix4<f64>, proj: &Matrix4<f64>) -> [f64; 4] {
    let mut sigma = [f64::INFINITY; 4];
    for (k, s) in sigma.iter_mut().enumerate() {
        let mut e = Vector4::zeros();
        e[k] = 1.0;
        let leak = (e - proj * e).norm();
        if leak < 0.1 && covariance[(k, k)] > 0.0 {
            *s = covariance[(k, k)].sqrt();
        }
    }
    sigma
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::gauss_newton::{cell_points, refine, rms_radius};
    use crate::registration::tests::shifted_pair;

    #[test]
    fn textured_terrain_observes_every_estimated_direction() {
        let (a, b, truth) = shifted_pair();
        for (estimate_yaw, rank) in [(false, 3), (true, 4)] {
            let p = RegistrationParams {
                estimate_yaw,
                ..RegistrationParams::default()
            };
            let rho = rms_radius(&b.levels[0]);
            let (th, _, fin) = refine(&a, &b, 3, truth, rho, &p);
            let fin = fin.expect("finest level");
            let b_pts = cell_points(&b.levels[0], &fin.cells);
            let spec = link_information(&a.levels[0], &b.levels[0], &fin, &b_pts, &th, rho, &p);
            assert_eq!(spec.rank(), rank, "yaw {estimate_yaw}");
            assert_eq!(spec.informative_vectors().len(), rank);
            let sigma = sigma_per_axis(&spec.pinv(), &spec.projector());
            assert!(
                sigma[..3].iter().all(|s| s.is_finite() && *s < 0.05),
                "{sigma:?}"
            );
            assert_eq!(sigma[3].is_finite(), estimate_yaw, "{sigma:?}");
        }
    }

    #[test]
    fn sigma_per_axis_is_infinite_off_the_observed_subspace() {
        let proj = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 1.0, 0.0));
        let cov = Matrix4::from_diagonal(&Vector4::new(4.0, 9.0, 0.0, 1.0));
        assert_eq!(
            sigma_per_axis(&cov, &proj),
            [2.0, 3.0, f64::INFINITY, f64::INFINITY]
        );
        // An axis mixed into the unobserved subspace is not reported.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let u = Vector4::new(s, s, 0.0, 0.0);
        let half = u * u.transpose();
        assert_eq!(sigma_per_axis(&cov, &half)[0], f64::INFINITY);
    }

    #[test]
    fn effective_sample_factor_of_correlated_residuals() {
        assert_eq!(effective_sample_factor(0.0, 0.0), 1.0);
        assert_eq!(effective_sample_factor(-0.5, 0.0), 1.0);
        assert!((effective_sample_factor(0.5, 0.5) - 1.0 / 9.0).abs() < 1e-12);
        assert_eq!(effective_sample_factor(1.0, 1.0), 1e-3);
    }
}
