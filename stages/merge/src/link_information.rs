//! What an inter-session submap link tells the non-rigid solve, and what the solve tells
//! back: the link's horizontal information (kept exactly rank 1 along a ridge or a straight
//! wall), its χ² gate by rank, and the anchors' block of the solve's covariance.

use nalgebra::{DMatrix, Matrix2, Vector2};

/// χ² gate of an inter-session link after the solve (2 dof, 99 %).
pub const LINK_GATE_CHI2: f64 = 9.21;
/// The gate of a link that constrains one direction only (1 dof, 99 %).
pub const LINK_GATE_CHI2_RANK1: f64 = 6.635;
/// Eigenvalues below this fraction of the largest count as zero information.
const RANK_TOLERANCE: f64 = 1e-9;

/// The horizontal information of a registration with z marginalised (yaw not estimated),
/// symmetrised and projected onto the positive semidefinite matrices: eigenvalues below
/// [`RANK_TOLERANCE`] of the largest become 0. A direction the terrain does not constrain (a
/// rank-1 link, along a ridge or a straight wall) thus carries exactly no information, instead
/// of a tiny positive or negative one left by rounding, and the link keeps the direction it
/// does constrain. `None` when nothing is constrained or a value is not finite.
pub fn horizontal_information(info: &nalgebra::Matrix4<f64>) -> Option<Matrix2<f64>> {
    let a = Matrix2::new(info[(0, 0)], info[(0, 1)], info[(1, 0)], info[(1, 1)]);
    let b = Vector2::new(info[(0, 2)], info[(1, 2)]);
    let z = info[(2, 2)];
    let h = if z > 0.0 {
        a - b * b.transpose() / z
    } else {
        a
    };
    if !h.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e = nalgebra::SymmetricEigen::new((h + h.transpose()) * 0.5);
    let top = e.eigenvalues.max();
    if top.is_nan() || top <= 0.0 {
        return None;
    }
    let lam = e
        .eigenvalues
        .map(|l| if l > RANK_TOLERANCE * top { l } else { 0.0 });
    Some(e.eigenvectors * Matrix2::from_diagonal(&lam) * e.eigenvectors.transpose())
}

/// Directions a horizontal information `[[nn, ne], [ne, ee]]` constrains: its eigenvalues
/// above [`RANK_TOLERANCE`] of the largest (0, 1 or 2). Also what `seachange evaluate` scores
/// `merge/submap_links.csv` by.
pub fn information_rank(nn: f64, ne: f64, ee: f64) -> usize {
    let (mean, half) = (
        0.5 * (nn + ee),
        (0.25 * (nn - ee) * (nn - ee) + ne * ne).sqrt(),
    );
    let (hi, lo) = (mean + half, mean - half);
    if hi.is_nan() || hi <= 0.0 {
        0
    } else if lo > RANK_TOLERANCE * hi {
        2
    } else {
        1
    }
}

/// The χ² gate of a link with (projected) horizontal information `info`, by its rank.
pub fn gate_for(info: &Matrix2<f64>) -> f64 {
    if information_rank(info[(0, 0)], info[(0, 1)], info[(1, 1)]) == 2 {
        LINK_GATE_CHI2
    } else {
        LINK_GATE_CHI2_RANK1
    }
}

/// Rows and columns `idx` of `H⁻¹` from the Cholesky factor of `H`: solved for those unit
/// columns only, O(n²·|idx|) instead of the O(n³) full inverse.
pub fn inverse_block(chol: &crate::dense_llt::DenseLlt, idx: &[usize]) -> DMatrix<f64> {
    let n = chol.dim();
    let mut e = DMatrix::<f64>::zeros(n, idx.len());
    for (c, &i) in idx.iter().enumerate() {
        if i < n {
            e[(i, c)] = 1.0;
        }
    }
    let cols = chol.solve(&e);
    DMatrix::from_fn(idx.len(), idx.len(), |r, c| {
        idx.get(r)
            .and_then(|&i| cols.get((i, c)))
            .copied()
            .unwrap_or(f64::NAN)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_counts_the_constrained_directions() {
        assert_eq!(information_rank(4.0, 1.0, 9.0), 2);
        // (cos θ, sin θ)(cos θ, sin θ)ᵀ · 10⁴: one direction.
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        assert_eq!(information_rank(1e4 * c * c, 1e4 * c * s, 1e4 * s * s), 1);
        assert_eq!(information_rank(0.0, 0.0, 0.0), 0);
        assert_eq!(information_rank(-1.0, 0.0, -1.0), 0);
    }

    #[test]
    fn rank_one_information_is_kept_along_its_direction_whatever_the_rounding() {
        // Information only along u = (cos 30°, sin 30°), plus ± rounding noise across it.
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        for noise in [1e-12, -1e-12, 0.0] {
            let mut info = nalgebra::Matrix4::<f64>::zeros();
            info[(0, 0)] = 1e4 * c * c + noise;
            info[(0, 1)] = 1e4 * c * s;
            info[(1, 0)] = 1e4 * c * s;
            info[(1, 1)] = 1e4 * s * s;
            info[(2, 2)] = 1e3;
            let h = horizontal_information(&info).unwrap();
            // Exactly singular, positive along u.
            let e = nalgebra::SymmetricEigen::new(h);
            assert!(
                e.eigenvalues.min().abs() <= 1e-9 * e.eigenvalues.max(),
                "{noise}: {h}"
            );
            let u = Vector2::new(c, s);
            assert!(((u.transpose() * h * u)[0] - 1e4).abs() < 1e-6);
            assert_eq!(gate_for(&h), LINK_GATE_CHI2_RANK1);
        }
        // A full-rank block is unchanged; nothing or NaN gives no link.
        let mut full = nalgebra::Matrix4::<f64>::zeros();
        full[(0, 0)] = 4.0;
        full[(1, 1)] = 9.0;
        full[(0, 1)] = 1.0;
        full[(1, 0)] = 1.0;
        let h = horizontal_information(&full).unwrap();
        assert!((h - Matrix2::new(4.0, 1.0, 1.0, 9.0)).norm() < 1e-12);
        assert_eq!(gate_for(&h), LINK_GATE_CHI2);
        assert!(horizontal_information(&nalgebra::Matrix4::zeros()).is_none());
        full[(0, 0)] = f64::NAN;
        assert!(horizontal_information(&full).is_none());
    }

    #[test]
    fn inverse_block_matches_the_full_inverse() {
        let n = 9;
        let a = DMatrix::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let h = &a * a.transpose() + DMatrix::<f64>::identity(n, n);
        let full = h.clone().try_inverse().unwrap();
        let idx = [1usize, 4, 5, 8];
        let b = inverse_block(&crate::dense_llt::DenseLlt::new(&h).unwrap(), &idx);
        for (r, &i) in idx.iter().enumerate() {
            for (c, &j) in idx.iter().enumerate() {
                assert!((b[(r, c)] - full[(i, j)]).abs() < 1e-10 * full[(i, i)].abs());
            }
        }
    }
}
