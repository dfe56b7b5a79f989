//! The horizontal graph of a session's submaps (dissertation §4.2): a dead-reckoning chain of
//! the submap origins plus the information of the links, solved for the marginal covariance
//! of every submap — absolute (under a prior on the first submap) and offset-removed (of
//! `δₖ − mean δ`, what a rigid shift of the whole session cannot explain).
//!
//! Factors, per horizontal axis pair (north, east):
//! * prior `δ₀ ~ N(0, diag P₀)` (the DR variance at the first submap);
//! * chain `δₖ₊₁ − δₖ ~ N(0, diag Qₖ)`, `Qₖ` the DR variance growth between the submaps;
//! * link `δ_b − δ_a ~ N(0, Λ⁻¹)` with a 2 × 2 information `Λ`.
//!
//! Every factor but the prior is relative, so the offset-removed covariance
//! `C Σ Cᵀ` (`C = I − 11ᵀ/n` over the submaps compared, per axis) does not depend on `P₀`.
//! A pure chain gives the DR variance `P₀ + Σ Q`; a perfect link between submaps 0 and 2 of
//! a chain anchored at 0 halves the variance of submap 1.

use crate::MatchabilityError;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};
use nalgebra::Matrix2;
use std::collections::BTreeMap;

/// Smallest chain variance, m² (as the merge's non-rigid solve).
pub const MIN_CHAIN_VAR_M2: f64 = 1e-6;

/// A session's horizontal submap graph.
#[derive(Debug, Clone, Default)]
pub struct ChainGraph {
    /// Prior variance of the first submap (north, east), m².
    pub first_var_m2: [f64; 2],
    /// `Qₖ` between submap `k` and `k + 1` (north, east), m²; one fewer than submaps.
    pub chain_var_m2: Vec<[f64; 2]>,
    /// Links `(a, b, Λ)` with `Λ` the horizontal information (north, east), m⁻².
    pub links: Vec<(usize, usize, Matrix2<f64>)>,
}

/// Marginal covariances of every submap.
#[derive(Debug, Clone, PartialEq)]
pub struct Marginals {
    /// Absolute (under the prior), m².
    pub absolute: Vec<Matrix2<f64>>,
    /// Offset-removed (`δₖ − mean δ` over the compared submaps; NaN for the others), m².
    pub relative: Vec<Matrix2<f64>>,
}

impl ChainGraph {
    /// Submaps in the graph (at least one).
    pub fn submaps(&self) -> usize {
        self.chain_var_m2.len() + 1
    }

    /// The lower triangle of the normal-equation (information) matrix over
    /// `[δ₀ₙ, δ₀ₑ, δ₁ₙ, …]`, as (row, column) → value.
    fn information(&self, n: usize) -> BTreeMap<(usize, usize), f64> {
        let mut h = BTreeMap::new();
        let mut put = |r: usize, c: usize, v: f64| {
            if r >= c {
                *h.entry((r, c)).or_insert(0.0) += v;
            }
        };
        for a in 0..2 {
            put(a, a, 1.0 / self.first_var_m2[a].max(MIN_CHAIN_VAR_M2));
        }
        let mut add = |i: usize, j: usize, l: &Matrix2<f64>| {
            for r in 0..2 {
                for c in 0..2 {
                    let v = l[(r, c)];
                    put(2 * i + r, 2 * i + c, v);
                    put(2 * j + r, 2 * j + c, v);
                    put(2 * i + r, 2 * j + c, -v);
                    put(2 * j + r, 2 * i + c, -v);
                }
            }
        };
        for (k, q) in self.chain_var_m2.iter().enumerate() {
            let l = Matrix2::new(
                1.0 / q[0].max(MIN_CHAIN_VAR_M2),
                0.0,
                0.0,
                1.0 / q[1].max(MIN_CHAIN_VAR_M2),
            );
            add(k, k + 1, &l);
        }
        for &(a, b, ref l) in &self.links {
            if a < n && b < n && a != b && l.iter().all(|v| v.is_finite()) {
                add(a, b, l);
            }
        }
        h
    }

    /// The marginals; `compared[k]` says which submaps the offset is removed over (all when
    /// empty).
    ///
    /// `H` (chain, prior and links) is factored once by a sparse Cholesky; the diagonal 2 × 2
    /// blocks of `Σ = H⁻¹` come from solves against unit columns, and the offset-removed
    /// blocks from `Σ`'s products with the two member indicators `sₐ` (1 on axis `a` of the
    /// compared submaps): with `uₐ = Σ sₐ` and `m` compared submaps,
    /// `(C Σ Cᵀ)ᵢ[r, c] = Σᵢ[r, c] − (u_c[2i + r] + u_r[2i + c]) / m + s_rᵀ u_c / m²`.
    /// The cost grows with the factor's fill, not with the cube of the submap count.
    pub fn marginals(&self, compared: &[bool]) -> Result<Marginals, MatchabilityError> {
        let n = self.submaps();
        let bad = |v: f64| !(v.is_finite() && v >= 0.0);
        if self.first_var_m2.iter().any(|v| bad(*v))
            || self.chain_var_m2.iter().flatten().any(|v| bad(*v))
        {
            return Err(MatchabilityError::Input(
                "graph: a prior or chain variance is not a finite non-negative number".into(),
            ));
        }
        let not_positive =
            || MatchabilityError::Input("graph: the information matrix is not positive".into());
        let triplets: Vec<Triplet<usize, usize, f64>> = self
            .information(n)
            .into_iter()
            .map(|((row, col), val)| Triplet::new(row, col, val))
            .collect();
        let llt = SparseColMat::<usize, f64>::try_new_from_triplets(2 * n, 2 * n, &triplets)
            .map_err(|_| not_positive())?
            .sp_cholesky(Side::Lower)
            .map_err(|_| not_positive())?;
        let member: Vec<bool> = (0..n)
            .map(|k| compared.is_empty() || compared.get(k).copied().unwrap_or(false))
            .collect();
        let absolute = diagonal_blocks(&llt, n);
        let m = member.iter().filter(|v| **v).count();
        if m == 0 {
            let relative = vec![Matrix2::from_element(f64::NAN); n];
            return Ok(Marginals { absolute, relative });
        }
        // u = Σ [s₀ s₁].
        let mut u = Mat::<f64>::zeros(2 * n, 2);
        for (i, _) in member.iter().enumerate().filter(|(_, v)| **v) {
            u[(2 * i, 0)] = 1.0;
            u[(2 * i + 1, 1)] = 1.0;
        }
        llt.solve_in_place(u.as_mut());
        let mf = m as f64;
        let mut s_u = [[0.0; 2]; 2];
        for (i, _) in member.iter().enumerate().filter(|(_, v)| **v) {
            for (r, row) in s_u.iter_mut().enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    *v += u[(2 * i + r, c)];
                }
            }
        }
        let relative = (0..n)
            .map(|i| {
                if !member[i] {
                    return Matrix2::from_element(f64::NAN);
                }
                Matrix2::from_fn(|r, c| {
                    absolute[i][(r, c)] - (u[(2 * i + r, c)] + u[(2 * i + c, r)]) / mf
                        + s_u[r][c] / (mf * mf)
                })
            })
            .collect();
        Ok(Marginals { absolute, relative })
    }
}

/// Unit columns solved per batch.
const BATCH_COLUMNS: usize = 64;

/// The diagonal 2 × 2 blocks of `H⁻¹` for the `n` submaps, from solves of `H X = E` with
/// batches of unit columns `E` (symmetrised).
fn diagonal_blocks(llt: &Llt<usize, f64>, n: usize) -> Vec<Matrix2<f64>> {
    let dim = 2 * n;
    let mut out = Vec::with_capacity(n);
    let mut rhs = Mat::<f64>::zeros(dim, BATCH_COLUMNS);
    for first in (0..dim).step_by(BATCH_COLUMNS) {
        let cols = BATCH_COLUMNS.min(dim - first);
        let mut x = rhs.as_mut().subcols_mut(0, cols);
        x.fill(0.0);
        for k in 0..cols {
            x[(first + k, k)] = 1.0;
        }
        llt.solve_in_place(x.as_mut());
        // Batches hold whole submaps (an even number of columns from an even start).
        for k in (0..cols).step_by(2) {
            let g = first + k;
            let off = 0.5 * (x[(g, k + 1)] + x[(g + 1, k)]);
            out.push(Matrix2::new(x[(g, k)], off, off, x[(g + 1, k + 1)]));
        }
    }
    out
}

/// The RMS 1-σ per axis of a 2 × 2 covariance, `√(tr/2)`, m.
pub fn rms_sigma_m(cov: &Matrix2<f64>) -> f64 {
    (0.5 * cov.trace()).max(0.0).sqrt()
}

/// `eᵀ C⁻¹ e` (NaN when `C` is singular or `e` not finite).
pub fn nees(e: [f64; 2], cov: &Matrix2<f64>) -> f64 {
    let Some(inv) = cov.try_inverse() else {
        return f64::NAN;
    };
    let v = nalgebra::Vector2::new(e[0], e[1]);
    (v.transpose() * inv * v)[(0, 0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The oracle: the dense information matrix inverted, and `C Σ Cᵀ` formed explicitly.
    fn dense_marginals(g: &ChainGraph, compared: &[bool]) -> Marginals {
        let n = g.submaps();
        let mut h = nalgebra::DMatrix::<f64>::zeros(2 * n, 2 * n);
        for ((r, c), v) in g.information(n) {
            h[(r, c)] += v;
            if r != c {
                h[(c, r)] += v;
            }
        }
        let cov = h.try_inverse().unwrap();
        let member: Vec<bool> = (0..n).map(|k| compared.is_empty() || compared[k]).collect();
        let m = member.iter().filter(|v| **v).count() as f64;
        let mut c = nalgebra::DMatrix::<f64>::identity(2 * n, 2 * n);
        for i in (0..n).filter(|&i| member[i]) {
            for j in (0..n).filter(|&j| member[j]) {
                for a in 0..2 {
                    c[(2 * i + a, 2 * j + a)] -= 1.0 / m;
                }
            }
        }
        let rel = &c * &cov * c.transpose();
        let block = |x: &nalgebra::DMatrix<f64>, i: usize| {
            Matrix2::new(
                x[(2 * i, 2 * i)],
                x[(2 * i, 2 * i + 1)],
                x[(2 * i + 1, 2 * i)],
                x[(2 * i + 1, 2 * i + 1)],
            )
        };
        Marginals {
            absolute: (0..n).map(|i| block(&cov, i)).collect(),
            relative: (0..n)
                .map(|i| {
                    if member[i] {
                        block(&rel, i)
                    } else {
                        Matrix2::from_element(f64::NAN)
                    }
                })
                .collect(),
        }
    }

    #[test]
    fn sparse_marginals_match_the_dense_inverse() {
        // 150 submaps (more than two batches of unit columns), correlated links of all
        // spans, variances over six decades, a third of the submaps left out of the offset.
        let mut x = 0.37_f64;
        let mut next = || {
            x = 3.97 * x * (1.0 - x);
            x
        };
        let n = 150;
        let mut g = ChainGraph {
            first_var_m2: [4.0, 0.5],
            chain_var_m2: (0..n - 1)
                .map(|_| [1e-4 * 10f64.powf(4.0 * next()), 1e-3 * (0.1 + next())])
                .collect(),
            links: Vec::new(),
        };
        for _ in 0..40 {
            let a = (next() * n as f64) as usize % n;
            let b = (next() * n as f64) as usize % n;
            let (l1, l2, rho) = (
                1e2 * 10f64.powf(3.0 * next()),
                10.0 + 1e3 * next(),
                0.9 * (2.0 * next() - 1.0),
            );
            let off = rho * (l1 * l2).sqrt();
            g.links.push((a, b, Matrix2::new(l1, off, off, l2)));
        }
        let compared: Vec<bool> = (0..n).map(|k| k % 3 != 1).collect();
        for cmp in [&compared[..], &[][..]] {
            let (got, want) = (g.marginals(cmp).unwrap(), dense_marginals(&g, cmp));
            for k in 0..n {
                let scale = want.absolute[k].abs().max();
                assert!(
                    (got.absolute[k] - want.absolute[k]).abs().max() <= 1e-9 * scale,
                    "{k}"
                );
                if cmp.is_empty() || cmp[k] {
                    let scale = want.relative[k].abs().max();
                    assert!(
                        (got.relative[k] - want.relative[k]).abs().max() <= 1e-8 * scale,
                        "{k}: {} vs {}",
                        got.relative[k],
                        want.relative[k]
                    );
                } else {
                    assert!(got.relative[k][(0, 0)].is_nan());
                }
            }
        }
        // Nothing compared: every offset-removed block is NaN.
        let none = g.marginals(&vec![false; n]).unwrap();
        assert!(none.relative.iter().all(|r| r[(0, 0)].is_nan()));
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-12)
    }

    #[test]
    fn a_pure_chain_gives_the_dead_reckoning_variance() {
        let g = ChainGraph {
            first_var_m2: [4.0, 9.0],
            chain_var_m2: vec![[0.01, 0.02], [0.03, 0.04], [0.05, 0.06]],
            links: Vec::new(),
        };
        let m = g.marginals(&[]).unwrap();
        let (mut vn, mut ve) = (4.0, 9.0);
        for k in 0..4 {
            assert!(
                close(m.absolute[k][(0, 0)], vn, 1e-9),
                "{k}: {}",
                m.absolute[k]
            );
            assert!(close(m.absolute[k][(1, 1)], ve, 1e-9));
            assert!(m.absolute[k][(0, 1)].abs() < 1e-9);
            if k < 3 {
                vn += g.chain_var_m2[k][0];
                ve += g.chain_var_m2[k][1];
            }
        }
        // Offset removed: a random walk of equal steps q over 3 nodes, centred:
        // x = (0, w₁, w₁ + w₂) − mean; var(x₀) = (5/9) q, var(x₁) = (2/9) q, var(x₂) = (5/9) q.
        let g = ChainGraph {
            first_var_m2: [1e4, 1e4],
            chain_var_m2: vec![[0.09, 0.09]; 2],
            links: Vec::new(),
        };
        let r = g.marginals(&[]).unwrap().relative;
        for (k, f) in [5.0 / 9.0, 2.0 / 9.0, 5.0 / 9.0].iter().enumerate() {
            assert!(close(r[k][(0, 0)], f * 0.09, 1e-6), "{k}: {}", r[k]);
        }
    }

    #[test]
    fn one_perfect_link_halves_the_variance_between_its_ends() {
        let q = 0.01;
        let chain = ChainGraph {
            first_var_m2: [MIN_CHAIN_VAR_M2; 2],
            chain_var_m2: vec![[q, q]; 2],
            links: Vec::new(),
        };
        let mut linked = chain.clone();
        linked.links.push((0, 2, Matrix2::identity() * 1e12));
        let (a, b) = (
            chain.marginals(&[]).unwrap(),
            linked.marginals(&[]).unwrap(),
        );
        // Submap 2 is tied to 0; submap 1 sits between two walks of variance q: q/2.
        assert!(close(a.absolute[1][(0, 0)], q + MIN_CHAIN_VAR_M2, 1e-6));
        assert!(close(
            b.absolute[1][(0, 0)],
            0.5 * q + MIN_CHAIN_VAR_M2,
            1e-3
        ));
        assert!(b.absolute[2][(1, 1)] < 2.0 * MIN_CHAIN_VAR_M2);
        // A link constraining north only leaves east as it was.
        let mut north = chain.clone();
        north.links.push((0, 2, Matrix2::new(1e12, 0.0, 0.0, 0.0)));
        let c = north.marginals(&[]).unwrap();
        assert!(close(c.absolute[1][(1, 1)], a.absolute[1][(1, 1)], 1e-9));
        assert!(close(c.absolute[1][(0, 0)], b.absolute[1][(0, 0)], 1e-3));
    }

    #[test]
    fn offset_removed_covariance_ignores_the_prior_and_the_left_out() {
        let mk = |p: f64| ChainGraph {
            first_var_m2: [p, p],
            chain_var_m2: vec![[0.01, 0.02]; 4],
            links: vec![(0, 3, Matrix2::new(400.0, 100.0, 100.0, 900.0))],
        };
        let (a, b) = (
            mk(1.0).marginals(&[]).unwrap(),
            mk(100.0).marginals(&[]).unwrap(),
        );
        for k in 0..5 {
            assert!((a.relative[k] - b.relative[k]).abs().max() < 1e-9);
        }
        let part = mk(1.0).marginals(&[true, true, false, true, true]).unwrap();
        assert!(part.relative[2][(0, 0)].is_nan());
        assert!(part.relative[1][(0, 0)].is_finite());
        let e = mk(1.0).marginals(&[]).unwrap();
        let bad = ChainGraph {
            chain_var_m2: vec![[f64::NAN, 0.0]],
            ..mk(1.0)
        };
        assert!(bad.marginals(&[]).is_err());
        assert!(close(
            nees([0.1, 0.0], &(Matrix2::identity() * 0.01)),
            1.0,
            1e-12
        ));
        assert!(close(
            rms_sigma_m(&e.absolute[0]),
            e.absolute[0].trace().sqrt() / 2f64.sqrt(),
            1e-12
        ));
    }
}
