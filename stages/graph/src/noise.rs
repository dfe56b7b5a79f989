//! Square-root information matrices `W` with `WᵀW = Ω`.
//!
//! * From a covariance `Σ = L Lᵀ` (Cholesky): `W = L⁻¹`.
//! * From a positive *semi*-definite information `Ω = V Λ Vᵀ` (eigen-decomposition): keep the
//!   eigenpairs with `λ > 10⁻¹² λ_max` and set `W = Λ^{½} Vᵀ` (fewer rows than columns when
//!   rank-deficient). The dropped directions carry no information, so the factor exerts no
//!   force along them and other factors decide those directions.

use crate::error::GraphError;
use nalgebra::{DMatrix, DVector, SymmetricEigen};

fn check_symmetric(m: &DMatrix<f64>, factor: &'static str, what: &str) -> Result<(), GraphError> {
    if !m.is_square() || m.iter().any(|x| !x.is_finite()) {
        return Err(GraphError::BadNoise {
            factor,
            what: format!("{what} is not square or has non-finite entries"),
        });
    }
    let scale = m.amax().max(1e-300);
    let n = m.nrows();
    for i in 0..n {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                return Err(GraphError::BadNoise {
                    factor,
                    what: format!("{what} is not symmetric at ({i},{j})"),
                });
            }
        }
    }
    Ok(())
}

/// `W` from a symmetric positive-definite covariance.
///
/// # Errors
///
/// [`GraphError::BadNoise`] (naming `factor`) when `cov` is not square, finite, symmetric and
/// positive definite.
pub fn sqrt_info_from_covariance(
    cov: &DMatrix<f64>,
    factor: &'static str,
) -> Result<DMatrix<f64>, GraphError> {
    check_symmetric(cov, factor, "covariance")?;
    let sym = (cov + cov.transpose()) * 0.5;
    let chol = sym.cholesky().ok_or_else(|| GraphError::BadNoise {
        factor,
        what: "covariance is not positive definite".into(),
    })?;
    let l = chol.l();
    let n = l.nrows();
    let w = l
        .solve_lower_triangular(&DMatrix::identity(n, n))
        .ok_or_else(|| GraphError::BadNoise {
            factor,
            what: "covariance Cholesky factor is singular".into(),
        })?;
    Ok(w)
}

/// The eigenpairs `(λ, v)` of a symmetric positive semi-definite information matrix that carry
/// information (`λ > 10⁻¹² λ_max`), largest first; empty when no eigenvalue is positive.
/// Errors on non-finite or asymmetric input and on a clearly negative eigenvalue.
///
/// # Errors
///
/// [`GraphError::BadNoise`] (naming `factor`) for non-square, non-finite or asymmetric input,
/// or a clearly negative eigenvalue.
pub fn information_eigenpairs(
    info: &DMatrix<f64>,
    factor: &'static str,
) -> Result<Vec<(f64, DVector<f64>)>, GraphError> {
    check_symmetric(info, factor, "information")?;
    let sym = (info + info.transpose()) * 0.5;
    let n = sym.nrows();
    let eig = SymmetricEigen::new(sym);
    let lmax = eig.eigenvalues.iter().cloned().fold(0.0_f64, f64::max);
    if lmax <= 0.0 {
        return Ok(Vec::new());
    }
    let lmin = eig
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    if lmin < -1e-9 * lmax {
        return Err(GraphError::BadNoise {
            factor,
            what: format!("information has a negative eigenvalue {lmin:e} (largest {lmax:e})"),
        });
    }
    let mut order: Vec<usize> = (0..n)
        .filter(|&i| eig.eigenvalues[i] > 1e-12 * lmax)
        .collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    Ok(order
        .iter()
        .map(|&i| (eig.eigenvalues[i], eig.eigenvectors.column(i).clone_owned()))
        .collect())
}

/// `W = Λ^{½} Vᵀ` from kept eigenpairs of an `n × n` information matrix (one row per pair).
pub fn sqrt_info_from_eigenpairs(pairs: &[(f64, DVector<f64>)], n: usize) -> DMatrix<f64> {
    let mut w = DMatrix::zeros(pairs.len(), n);
    for (row, (l, v)) in pairs.iter().enumerate() {
        let s = l.sqrt();
        for c in 0..n.min(v.len()) {
            w[(row, c)] = s * v[c];
        }
    }
    w
}

/// `W` from a symmetric positive semi-definite information matrix (null directions dropped).
///
/// # Errors
///
/// As [`information_eigenpairs`].
pub fn sqrt_info_from_information(
    info: &DMatrix<f64>,
    factor: &'static str,
) -> Result<DMatrix<f64>, GraphError> {
    let pairs = information_eigenpairs(info, factor)?;
    Ok(sqrt_info_from_eigenpairs(&pairs, info.nrows()))
}

/// `W = diag(1/σ)`.
///
/// # Errors
///
/// [`GraphError::BadNoise`] (naming `factor`) for a sigma that is not finite and positive.
pub fn sqrt_info_from_sigmas(
    sigmas: &[f64],
    factor: &'static str,
) -> Result<DMatrix<f64>, GraphError> {
    if sigmas.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(GraphError::BadNoise {
            factor,
            what: format!("standard deviations must be positive and finite, got {sigmas:?}"),
        });
    }
    Ok(DMatrix::from_diagonal(&DVector::from_iterator(
        sigmas.len(),
        sigmas.iter().map(|s| 1.0 / s),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_whitening_inverts() {
        let c = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let w = sqrt_info_from_covariance(&c, "t").unwrap();
        let omega = w.transpose() * &w;
        let inv = c.clone().try_inverse().unwrap();
        assert!((omega - inv).norm() < 1e-12);
    }

    #[test]
    fn rank_deficient_information_drops_null_space() {
        let v = DMatrix::from_row_slice(3, 1, &[1.0, 2.0, 2.0]) / 3.0;
        let info = &v * v.transpose() * 9.0;
        let w = sqrt_info_from_information(&info, "t").unwrap();
        assert_eq!(w.nrows(), 1);
        assert!((w.transpose() * &w - info).norm() < 1e-12);
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        assert!(sqrt_info_from_information(&bad, "t").is_err());
    }
}
