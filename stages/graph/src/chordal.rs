//! Chordal initialisation of 3-D pose graphs (Martinec & Pajdla 2007; Carlone et al. 2015).
//!
//! 1. Rotations: relax `R_j = R_i R_ij` to linear least squares over unconstrained 3 × 3
//!    matrices. Row `k` of each rotation decouples: with `x_i = (row k of R_i)ᵀ`,
//!    `x_j − R_ijᵀ x_i = 0`, one sparse SPD system (3n unknowns) with three right-hand sides.
//!    The anchor keeps its rotation; each result is projected onto SO(3) by SVD.
//! 2. Translations with those rotations fixed: `t_j − t_i = R_i t_ij`, weighted by the
//!    translation block of the edge information rotated into the world,
//!    `A = R_i Ω_tt R_iᵀ` — again one sparse SPD solve.

use crate::error::{GraphError, LinearError};
use crate::se3::{Pose3, project_to_so3};
use faer::linalg::solvers::SolveCore;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Side};
use nalgebra::{Matrix3, SMatrix, Vector3};
use std::collections::BTreeMap;

/// One relative-pose edge for initialisation.
#[derive(Debug, Clone)]
pub struct ChordalEdge {
    /// Index of the first pose.
    pub from: usize,
    /// Index of the second pose.
    pub to: usize,
    /// Measured `from_from_to`.
    pub measured: Pose3,
    /// Information, `[ω; v]` order.
    pub information: SMatrix<f64, 6, 6>,
}

/// Accumulates a symmetric block system, eliminating anchored nodes.
struct BlockSystem {
    index: Vec<Option<usize>>,
    m: usize,
    entries: BTreeMap<(usize, usize), f64>,
    rhs: Vec<[f64; 3]>,
}

impl BlockSystem {
    fn new(n: usize, anchors: &[bool]) -> Self {
        let mut index = vec![None; n];
        let mut m = 0;
        for i in 0..n {
            if !anchors[i] {
                index[i] = Some(m);
                m += 1;
            }
        }
        Self {
            index,
            m,
            entries: BTreeMap::new(),
            rhs: vec![[0.0; 3]; 3 * m],
        }
    }

    fn add_block(&mut self, bi: usize, bj: usize, b: &Matrix3<f64>) {
        for r in 0..3 {
            for c in 0..3 {
                let (gr, gc) = (3 * bi + r, 3 * bj + c);
                if gr >= gc {
                    *self.entries.entry((gc, gr)).or_insert(0.0) += b[(r, c)];
                }
            }
        }
    }

    fn add_rhs(&mut self, bi: usize, v: &[Vector3<f64>; 3]) {
        for (k, vk) in v.iter().enumerate() {
            for r in 0..3 {
                self.rhs[3 * bi + r][k] += vk[r];
            }
        }
    }

    /// Residual `x_j − M x_i − c` with weight `A`, for the three right-hand sides
    /// (`c` and fixed values per right-hand side).
    fn add_edge(
        &mut self,
        i: usize,
        j: usize,
        m: &Matrix3<f64>,
        a: &Matrix3<f64>,
        c: &[Vector3<f64>; 3],
        fixed: &dyn Fn(usize) -> [Vector3<f64>; 3],
    ) {
        // r = x_j − M x_i − c ;  ∂r/∂x_j = I, ∂r/∂x_i = −M
        let mt = m.transpose();
        match (self.index[i], self.index[j]) {
            (Some(bi), Some(bj)) => {
                self.add_block(bi, bi, &(mt * a * m));
                self.add_block(bj, bj, a);
                let hji = -(a * m);
                if bj > bi {
                    self.add_block(bj, bi, &hji);
                } else {
                    self.add_block(bi, bj, &hji.transpose());
                }
                // −Jᵀ A (−c) terms: g_j = A c, g_i = −Mᵀ A c
                self.add_rhs(bj, &[a * c[0], a * c[1], a * c[2]]);
                self.add_rhs(bi, &[-(mt * a * c[0]), -(mt * a * c[1]), -(mt * a * c[2])]);
            }
            (Some(bi), None) => {
                let xj = fixed(j);
                self.add_block(bi, bi, &(mt * a * m));
                // r = −M x_i + (x_j − c)
                let d: Vec<Vector3<f64>> = (0..3).map(|k| mt * a * (xj[k] - c[k])).collect();
                self.add_rhs(bi, &[d[0], d[1], d[2]]);
            }
            (None, Some(bj)) => {
                let xi = fixed(i);
                self.add_block(bj, bj, a);
                let d: Vec<Vector3<f64>> = (0..3).map(|k| a * (m * xi[k] + c[k])).collect();
                self.add_rhs(bj, &[d[0], d[1], d[2]]);
            }
            (None, None) => {}
        }
    }

    fn solve(&self) -> Result<Vec<[Vector3<f64>; 3]>, GraphError> {
        let n = 3 * self.m;
        let trip: Vec<Triplet<usize, usize, f64>> = self
            .entries
            .iter()
            .map(|(&(c, r), &v)| Triplet::new(r, c, v))
            .collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &trip)
            .map_err(|source| LinearError::ChordalSystem { dim: n, source })?;
        let llt = a
            .sp_cholesky(Side::Lower)
            .map_err(|e| GraphError::Singular {
                detail: format!(
                    "chordal initialisation: {e:?}; is the pose graph connected to the anchor?"
                ),
            })?;
        let mut b = Mat::<f64>::zeros(n, 3);
        for r in 0..n {
            for k in 0..3 {
                b[(r, k)] = self.rhs[r][k];
            }
        }
        llt.solve_in_place_with_conj(Conj::No, b.as_mut());
        let mut out = vec![[Vector3::zeros(); 3]; self.m];
        for (bi, o) in out.iter_mut().enumerate() {
            for (k, ok) in o.iter_mut().enumerate() {
                *ok = Vector3::new(b[(3 * bi, k)], b[(3 * bi + 1, k)], b[(3 * bi + 2, k)]);
            }
        }
        Ok(out)
    }
}

/// One anchor flag per pose (`poses`) and at least one set.
fn check_anchors(poses: usize, anchored: &[bool]) -> Result<(), LinearError> {
    if anchored.len() != poses || !anchored.iter().any(|&a| a) {
        return Err(LinearError::NoAnchor {
            poses,
            flags: anchored.len(),
            anchored: anchored.iter().filter(|&&a| a).count(),
        });
    }
    Ok(())
}

/// Chordal initial poses. `poses` gives the current values (anchors keep theirs); `anchored`
/// marks the fixed poses (at least one per connected component).
///
/// # Errors
///
/// [`GraphError::Linear`] ([`LinearError::NoAnchor`]) when `anchored` does not match `poses`
/// or anchors nothing, ([`LinearError::ChordalSystem`]) when a chordal least-squares system
/// cannot be assembled; [`GraphError::Singular`] when one cannot be factorised (a component
/// without an anchor); [`GraphError::UnknownVariable`] for an edge on a pose index out of range.
pub fn chordal_initialize(
    poses: &[Pose3],
    anchored: &[bool],
    edges: &[ChordalEdge],
) -> Result<Vec<Pose3>, GraphError> {
    let n = poses.len();
    check_anchors(n, anchored)?;
    for e in edges {
        if e.from >= n || e.to >= n {
            return Err(GraphError::UnknownVariable {
                factor: "ChordalEdge",
                var: e.from.max(e.to),
                count: n,
            });
        }
    }
    // rotations: x_j = R_ijᵀ x_i, unknown x = rows of R
    let mut rot = BlockSystem::new(n, anchored);
    let rows_of = |i: usize| -> [Vector3<f64>; 3] {
        let r = poses[i].matrix_r();
        [
            r.row(0).transpose(),
            r.row(1).transpose(),
            r.row(2).transpose(),
        ]
    };
    let zero = [Vector3::zeros(); 3];
    for e in edges {
        let m = e.measured.matrix_r().transpose();
        rot.add_edge(e.from, e.to, &m, &Matrix3::identity(), &zero, &rows_of);
    }
    let sol = rot.solve()?;
    let mut rotations: Vec<Matrix3<f64>> = (0..n).map(|i| *poses[i].matrix_r()).collect();
    for (r, idx) in rotations.iter_mut().zip(&rot.index) {
        if let Some(bi) = idx {
            let x = &sol[*bi];
            let m = Matrix3::from_rows(&[x[0].transpose(), x[1].transpose(), x[2].transpose()]);
            *r = project_to_so3(&m);
        }
    }
    // translations: t_j = t_i + R_i t_ij
    let mut tr = BlockSystem::new(n, anchored);
    let fixed_t = |i: usize| -> [Vector3<f64>; 3] {
        [poses[i].translation, Vector3::zeros(), Vector3::zeros()]
    };
    for e in edges {
        let ri = rotations[e.from];
        let omega = e.information.fixed_view::<3, 3>(3, 3).into_owned();
        let a = ri * omega * ri.transpose();
        let a = if a.trace() > 0.0 {
            a
        } else {
            Matrix3::identity()
        };
        let c = ri * e.measured.translation;
        tr.add_edge(
            e.from,
            e.to,
            &Matrix3::identity(),
            &a,
            &[c, Vector3::zeros(), Vector3::zeros()],
            &fixed_t,
        );
    }
    let tsol = tr.solve()?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = match tr.index[i] {
            Some(bi) => tsol[bi][0],
            None => poses[i].translation,
        };
        out.push(Pose3::from_parts(rotations[i], t));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;

    #[test]
    fn exact_measurements_recover_truth() {
        let truth: Vec<Pose3> = (0..6)
            .map(|i| {
                let a = i as f64;
                Pose3::exp(&Vector6::new(
                    0.3 * a,
                    -0.2 * a,
                    0.5 + 0.1 * a,
                    a,
                    2.0 - a,
                    0.3 * a * a,
                ))
            })
            .collect();
        let mut edges = Vec::new();
        for (i, j) in [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0), (1, 4)] {
            edges.push(ChordalEdge {
                from: i,
                to: j,
                measured: truth[i].between(&truth[j]),
                information: SMatrix::identity(),
            });
        }
        let mut init = vec![Pose3::identity(); 6];
        init[0] = truth[0];
        let mut anchored = vec![false; 6];
        anchored[0] = true;
        let out = chordal_initialize(&init, &anchored, &edges).unwrap();
        for (o, t) in out.iter().zip(&truth) {
            assert!(o.between(t).log().norm() < 1e-9, "{:?}", o.between(t).log());
        }
    }

    #[test]
    fn check_anchors_needs_one_flag_per_pose_and_one_set() {
        assert!(check_anchors(2, &[false, true]).is_ok());
        let e = check_anchors(2, &[false, false]).unwrap_err();
        assert!(matches!(
            e,
            LinearError::NoAnchor {
                poses: 2,
                flags: 2,
                anchored: 0
            }
        ));
        let e = check_anchors(3, &[true]).unwrap_err().to_string();
        assert!(e.contains("got 1 anchor flags (1 set) for 3 poses"), "{e}");
        let e = GraphError::from(check_anchors(0, &[]).unwrap_err()).to_string();
        assert!(
            e.starts_with("chordal initialisation needs at least one anchored pose"),
            "{e}"
        );
    }
}
