//! How well the merge places each pair of sessions *relative to each other*: what a change
//! map between them depends on, and far smaller than either session's absolute σ (which is
//! dominated by the common frame's own georeferencing error, shared by both).
//!
//! For anchors `a`, `b` with joint covariance blocks `Σ_aa`, `Σ_bb`, `Σ_ab`:
//!
//! ```text
//! Σ_rel = Σ_aa + Σ_bb − Σ_ab − Σ_ba        (north, east, down, yaw)
//! ```
//!
//! The horizontal and yaw part comes from the non-rigid joint solve when it ran, the vertical
//! (depth bias) from the rigid anchor solve, as for the anchors themselves
//! (`nonrigid_inputs::corrected`). Written to `merge/relative.csv`.

use nalgebra::{DMatrix, Matrix3, Matrix4};
use seachange_core::CoreError;
use seachange_core::atomic::write_atomic_with;
use std::io::Write;
use std::path::Path;

/// The relative covariance of one session pair.
#[derive(Debug, Clone, PartialEq)]
pub struct RelativeCov {
    /// First session (index; a < b).
    pub a: usize,
    /// Second session.
    pub b: usize,
    /// Covariance of `anchor_b − anchor_a` in (north, east, down, yaw): m², rad².
    pub cov: Matrix4<f64>,
}

/// `Σ_aa + Σ_bb − Σ_ab − Σ_ba` of the `dim`-sized blocks starting at `starts[a]` and
/// `starts[b]` of the joint covariance `cov`, for every pair a < b (NaN when a block lies
/// outside `cov`).
pub fn pair_blocks(
    cov: &DMatrix<f64>,
    starts: &[usize],
    dim: usize,
) -> Vec<(usize, usize, DMatrix<f64>)> {
    let mut out = Vec::new();
    let n = cov.nrows().min(cov.ncols());
    for a in 0..starts.len() {
        for b in a + 1..starts.len() {
            let (ia, ib) = (starts[a], starts[b]);
            if ia + dim > n || ib + dim > n {
                out.push((a, b, DMatrix::from_element(dim, dim, f64::NAN)));
                continue;
            }
            let blk = |i: usize, j: usize| cov.view((i, j), (dim, dim)).into_owned();
            out.push((a, b, blk(ia, ia) + blk(ib, ib) - blk(ia, ib) - blk(ib, ia)));
        }
    }
    out
}

/// The rigid solve's relative covariances (4 × 4 blocks of `(x, y, z, yaw)` per session).
pub fn rigid(cov: &DMatrix<f64>, sessions: usize) -> Vec<RelativeCov> {
    let starts: Vec<usize> = (0..sessions).map(|s| 4 * s).collect();
    pair_blocks(cov, &starts, 4)
        .into_iter()
        .map(|(a, b, m)| RelativeCov {
            a,
            b,
            cov: m.fixed_view::<4, 4>(0, 0).into_owned(),
        })
        .collect()
}

/// Replace the horizontal and yaw part of `rel` by the non-rigid solve's `(t_north, t_east,
/// ψ)` relative covariance of the same pair; the cross terms with the vertical become 0.
pub fn with_nonrigid(rel: &mut [RelativeCov], horizontal: &[(usize, usize, Matrix3<f64>)]) {
    const IDX: [usize; 3] = [0, 1, 3];
    for r in rel.iter_mut() {
        let Some((_, _, h)) = horizontal.iter().find(|(a, b, _)| *a == r.a && *b == r.b) else {
            continue;
        };
        for (i, ii) in IDX.iter().enumerate() {
            for (j, jj) in IDX.iter().enumerate() {
                r.cov[(*ii, *jj)] = h[(i, j)];
            }
            r.cov[(*ii, 2)] = 0.0;
            r.cov[(2, *ii)] = 0.0;
        }
    }
}

/// Write relative.csv: one row per session pair, in session order.
pub fn write_relative(path: &Path, names: &[String], rel: &[RelativeCov]) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", seachange_core::layout::merge_relative::HEADER)?;
        for r in rel {
            let (Some(a), Some(b)) = (names.get(r.a), names.get(r.b)) else {
                continue;
            };
            let c = &r.cov;
            writeln!(
                w,
                "{a},{b},{},{},{},{},{}",
                c[(0, 0)].sqrt(),
                c[(1, 1)].sqrt(),
                c[(0, 1)],
                c[(2, 2)].sqrt(),
                c[(3, 3)].sqrt().to_degrees()
            )?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two anchors sharing a common error `c` and each with its own `u`: the relative
    /// covariance is the sum of the own parts, the common part cancels.
    #[test]
    fn common_error_cancels_in_the_relative_covariance() {
        // x = [a, b] (1-D blocks) with a = c + u₁, b = c + u₂: Σ = [[C+U₁, C], [C, C+U₂]].
        let (c, u1, u2) = (100.0, 0.04, 0.09);
        let cov = DMatrix::from_row_slice(2, 2, &[c + u1, c, c, c + u2]);
        let p = pair_blocks(&cov, &[0, 1], 1);
        assert_eq!(p.len(), 1);
        assert!((p[0].2[(0, 0)] - (u1 + u2)).abs() < 1e-12);
    }

    #[test]
    fn rigid_blocks_and_nonrigid_replacement() {
        // Three sessions, independent anchors with diagonal covariances 1, 2, 3 (× identity).
        let mut cov = DMatrix::<f64>::zeros(12, 12);
        for s in 0..3 {
            for k in 0..4 {
                cov[(4 * s + k, 4 * s + k)] = (s + 1) as f64;
            }
        }
        let mut rel = rigid(&cov, 3);
        let pairs: Vec<(usize, usize)> = rel.iter().map(|r| (r.a, r.b)).collect();
        assert_eq!(pairs, vec![(0, 1), (0, 2), (1, 2)]);
        assert!((rel[2].cov[(2, 2)] - 5.0).abs() < 1e-12);
        let h = Matrix3::new(0.5, 0.1, 0.0, 0.1, 0.7, 0.0, 0.0, 0.0, 0.2);
        with_nonrigid(&mut rel, &[(0, 2, h)]);
        assert_eq!(rel[1].cov[(0, 1)], 0.1);
        assert_eq!(rel[1].cov[(3, 3)], 0.2);
        assert_eq!(rel[1].cov[(2, 2)], 4.0);
        assert_eq!(rel[0].cov[(0, 0)], 3.0);
        // Outside the matrix: NaN, not a panic.
        assert!(pair_blocks(&cov, &[0, 10], 4)[0].2[(0, 0)].is_nan());
    }
}
