//! Linearisation of one factor into its whitened, kernel-weighted local normal equations.
//!
//! For factor `i` with error `e(x ⊕ δ) ≈ e + J δ`, square-root information `W` (`WᵀW = Ω`,
//! possibly fewer rows than `e`), kernel `ρ` and GNC weight `μ`:
//!
//! * whitened residual `r = W e`, squared norm `s = |r|²`, cost `½ ρ(s; μ)`;
//! * kernel weight `w = ρ'(s; μ)` (iteratively reweighted least squares), applied as
//!   `r ← √w r`, `J_w ← √w W J` (restricted to the columns of free variables);
//! * the needed entries of `J_wᵀ J_w` (those the factor map lists) and `J_wᵀ r`.
//!
//! Three paths compute the same quantities: the pair path (two free poses, stores only the
//! three 6 × 6 blocks), the fixed-size path (two poses with a 6 × 6 `W`, one of them fixed)
//! and the generic path (any factor, dynamic sizes).

use crate::error::GraphError;
use crate::graph::{Factor, PosePairJac, Values};
use crate::kernel::Kernel;
use nalgebra::DMatrix;

use super::Work;
use super::maps::{FactorMap, PairMap};

/// Linearise factor `i` into `w` (its local `JᵀJ` entries and `Jᵀr`) by the path its map
/// selects; returns its robust cost `½ ρ(s)`.
///
/// # Errors
///
/// The factor's evaluation error, or [`GraphError::NonFinite`] for a non-finite cost or
/// Jacobian.
pub(super) fn linearize_one(
    i: usize,
    f: &dyn Factor,
    m: &FactorMap,
    values: &Values,
    w: &mut Work,
    gnc_weight: f64,
) -> Result<f64, GraphError> {
    let sw = f.sqrt_information();
    let kernel = f.kernel();
    if let Some(p) = &m.pair {
        let (e, ja, jb) = pose_pair_jacobians(f, values)?;
        let wf = nalgebra::Matrix6::<f64>::from_column_slice(sw.as_slice());
        return linearize_pair(i, f, p, w, &wf, &e, &ja, &jb, kernel, gnc_weight);
    }
    // Fixed-size path: two plain poses, full-rank 6 × 6 square-root information.
    if m.raw_cols == 12
        && m.slots.len() == 2
        && sw.nrows() == 6
        && sw.ncols() == 6
        && let Some(r) = f.evaluate_pose_pair(values)
    {
        let (e, ja, jb) = r?;
        let cost = whiten_pose_pair(m, w, sw, &e, [ja, jb], kernel, gnc_weight);
        return finish(i, f, m, w, cost);
    }
    w.jac.fill(0.0);
    f.evaluate(values, &mut w.err, Some(&mut w.jac))?;
    let cost = whiten_generic(m, w, sw, kernel, gnc_weight);
    finish(i, f, m, w, cost)
}

/// Raw error and the two 6 × 6 Jacobians of a factor on two poses: its fixed-size evaluation,
/// or (a factor without one, e.g. a user-defined factor) columns 0..6 and 6..12 of its
/// generic 6 × 12 Jacobian.
///
/// # Errors
///
/// The factor's evaluation error.
fn pose_pair_jacobians(f: &dyn Factor, values: &Values) -> Result<PosePairJac, GraphError> {
    match f.evaluate_pose_pair(values) {
        Some(r) => r,
        None => {
            let mut err = [0.0; 6];
            let mut jac = DMatrix::zeros(6, 12);
            f.evaluate(values, &mut err, Some(&mut jac))?;
            Ok((
                nalgebra::Vector6::from(err),
                jac.fixed_view::<6, 6>(0, 0).into_owned(),
                jac.fixed_view::<6, 6>(0, 6).into_owned(),
            ))
        }
    }
}

/// Fixed-size whitening of a two-pose factor with one pose not free (or both the same):
/// `r = W e` into `w.rw`, `s = |r|²`, the kernel weight, and `J_w[:, lo..lo+6] += W J_k` for
/// each free slot `k` (raw Jacobians `jac`). Returns the cost `½ ρ(s)`.
#[allow(clippy::too_many_arguments)]
fn whiten_pose_pair(
    m: &FactorMap,
    w: &mut Work,
    sw: &DMatrix<f64>,
    e: &nalgebra::Vector6<f64>,
    jac: [nalgebra::Matrix6<f64>; 2],
    kernel: Kernel,
    gnc_weight: f64,
) -> f64 {
    let wf = nalgebra::Matrix6::<f64>::from_column_slice(sw.as_slice());
    let rw = wf * e;
    w.rw.copy_from_slice(rw.as_slice());
    w.s = rw.norm_squared();
    w.weight = kernel.weight(w.s, gnc_weight);
    let cost = 0.5 * kernel.rho(w.s, gnc_weight);
    w.jw.fill(0.0);
    for (&(_, _, lo), j) in m.slots.iter().zip(jac) {
        if let Some(lo) = lo {
            let wj = wf * j;
            let dst = &mut w.jw.as_mut_slice()[lo * 6..(lo + 6) * 6];
            for (o, x) in dst.iter_mut().zip(wj.as_slice()) {
                *o += x;
            }
        }
    }
    cost
}

/// Generic whitening from the raw error `w.err` and Jacobian `w.jac`: `r = W e`, `s = |r|²`,
/// the kernel weight, and the whitened Jacobian of the free slots
/// ([`add_whitened_columns`]). Returns the cost `½ ρ(s)`.
fn whiten_generic(
    m: &FactorMap,
    w: &mut Work,
    sw: &DMatrix<f64>,
    kernel: Kernel,
    gnc_weight: f64,
) -> f64 {
    let e = nalgebra::DVectorView::from_slice(&w.err, w.err.len());
    w.rw.gemv(1.0, sw, &e, 0.0);
    w.s = w.rw.norm_squared();
    w.weight = kernel.weight(w.s, gnc_weight);
    let cost = 0.5 * kernel.rho(w.s, gnc_weight);
    w.jw.fill(0.0);
    add_whitened_columns(sw, &w.jac, &m.slots, &mut w.jw);
    cost
}

/// `jw[:, lo + j] += W · jac[:, c0 + j]` for every slot `(c0, d, Some(lo))`, `j < d` (plain
/// loops over column-major storage, skipping zero Jacobian entries: much cheaper than
/// generic dynamic-size gemm calls for these tiny blocks). Slots of fixed variables
/// (`lo = None`) are skipped.
fn add_whitened_columns(
    sw: &DMatrix<f64>,
    jac: &DMatrix<f64>,
    slots: &[(usize, usize, Option<usize>)],
    jw: &mut DMatrix<f64>,
) {
    let (wr, wc) = (sw.nrows(), sw.ncols());
    let ws = sw.as_slice();
    let jr = jac.nrows();
    let js = jac.as_slice();
    let jws = jw.as_mut_slice();
    for &(c0, d, lo) in slots {
        if let Some(lo) = lo {
            for j in 0..d {
                let src = &js[(c0 + j) * jr..(c0 + j + 1) * jr];
                let dst = &mut jws[(lo + j) * wr..(lo + j + 1) * wr];
                for (k, &x) in src.iter().enumerate().take(wc) {
                    if x != 0.0 {
                        let wcol = &ws[k * wr..(k + 1) * wr];
                        for (o, &a) in dst.iter_mut().zip(wcol) {
                            *o += a * x;
                        }
                    }
                }
            }
        }
    }
}

/// Kernel weighting, finiteness check and the factor's `JᵀJ` entries and `Jᵀr`.
fn finish(
    i: usize,
    f: &dyn Factor,
    m: &FactorMap,
    w: &mut Work,
    cost: f64,
) -> Result<f64, GraphError> {
    let sq = w.weight.sqrt();
    if sq != 1.0 {
        w.rw *= sq;
        w.jw *= sq;
    }
    if !(cost.is_finite() && w.jw.iter().all(|x| x.is_finite())) {
        return Err(GraphError::NonFinite {
            factor_id: i,
            factor: f.name(),
        });
    }
    let rows = w.jw.nrows();
    let js = w.jw.as_slice();
    for (h, &(r, c)) in w.h.iter_mut().zip(&m.hloc) {
        let a = &js[r as usize * rows..(r as usize + 1) * rows];
        let b = &js[c as usize * rows..(c as usize + 1) * rows];
        *h = a.iter().zip(b).map(|(x, y)| x * y).sum();
    }
    let rws = w.rw.as_slice();
    for (j, g) in w.g.iter_mut().enumerate() {
        *g = js_col(w.jw.as_slice(), rows, j)
            .iter()
            .zip(rws)
            .map(|(a, b)| a * b)
            .sum();
    }
    Ok(cost)
}

#[allow(clippy::too_many_arguments)]
fn linearize_pair(
    i: usize,
    f: &dyn Factor,
    p: &PairMap,
    w: &mut Work,
    wf: &nalgebra::Matrix6<f64>,
    e: &nalgebra::Vector6<f64>,
    ja: &nalgebra::Matrix6<f64>,
    jb: &nalgebra::Matrix6<f64>,
    kernel: Kernel,
    gnc_weight: f64,
) -> Result<f64, GraphError> {
    let mut rw = wf * e;
    w.s = rw.norm_squared();
    w.weight = kernel.weight(w.s, gnc_weight);
    let cost = 0.5 * kernel.rho(w.s, gnc_weight);
    let mut wa = wf * ja;
    let mut wb = wf * jb;
    let sq = w.weight.sqrt();
    if sq != 1.0 {
        rw *= sq;
        wa *= sq;
        wb *= sq;
    }
    if !(cost.is_finite() && wa.iter().chain(wb.iter()).all(|x| x.is_finite())) {
        return Err(GraphError::NonFinite {
            factor_id: i,
            factor: f.name(),
        });
    }
    let haa = wa.tr_mul(&wa);
    let hbb = wb.tr_mul(&wb);
    let off = if p.off_is_ba {
        wb.tr_mul(&wa)
    } else {
        wa.tr_mul(&wb)
    };
    let mut k = 0;
    for blk in [&haa, &hbb] {
        for c in 0..6 {
            for r in c..6 {
                w.h[k] = blk[(r, c)];
                k += 1;
            }
        }
    }
    w.h[k..k + 36].copy_from_slice(off.as_slice());
    let g = w.g.as_mut_slice();
    g[..6].copy_from_slice(wa.tr_mul(&rw).as_slice());
    g[6..12].copy_from_slice(wb.tr_mul(&rw).as_slice());
    Ok(cost)
}

fn js_col(s: &[f64], rows: usize, j: usize) -> &[f64] {
    &s[j * rows..(j + 1) * rows]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{BetweenPose, IntoFactor, RelativePose};
    use crate::graph::Graph;
    use crate::kernel::Kernel;
    use crate::linear::System;
    use crate::linear::tests::{Generic, info};
    use crate::se3::Pose3;
    use nalgebra::{DVector, Vector6};

    fn pose(k: f64) -> Pose3 {
        Pose3::exp(&Vector6::new(
            0.1 * k,
            -0.05,
            0.2 * k,
            1.0 + k,
            0.3,
            -0.2 * k,
        ))
    }

    /// Three poses (the first fixed): a free–free factor (pair path), a fixed–free one
    /// (fixed-size path) and a robust fixed–free one seen only through the generic interface.
    fn graph() -> Graph {
        let mut g = Graph::new();
        let ids: Vec<_> = (0..3).map(|k| g.add_pose(pose(k as f64))).collect();
        g.set_fixed(ids[0], true);
        let between = |a, b, k: f64| BetweenPose {
            a,
            b,
            measured: pose(k).between(&pose(k + 1.1)),
            information: info(),
        };
        g.add_factor(between(ids[1], ids[2], 1.0))
            .unwrap_or_else(|e| panic!("{e}"));
        g.add_factor(between(ids[0], ids[1], 0.0))
            .unwrap_or_else(|e| panic!("{e}"));
        let robust = RelativePose {
            a: ids[0],
            b: ids[2],
            measured_a_from_b: pose(0.3),
            information: info(),
            kernel: Kernel::Huber(0.5),
        }
        .into_factor()
        .unwrap_or_else(|e| panic!("{e}"));
        g.add_factor(Box::new(Generic(robust)) as Box<dyn Factor>)
            .unwrap_or_else(|e| panic!("{e}"));
        g
    }

    /// `√w W J` (free columns only) and `√w W e` from the generic evaluation, densely.
    fn dense_whitened(
        f: &dyn Factor,
        values: &Values,
        free: &[bool],
    ) -> (DMatrix<f64>, DVector<f64>) {
        let cols = 6 * f.keys().len();
        let mut e = vec![0.0; f.error_dim()];
        let mut j = DMatrix::zeros(f.error_dim(), cols);
        f.evaluate(values, &mut e, Some(&mut j))
            .unwrap_or_else(|e| panic!("{e}"));
        let w = f.sqrt_information();
        let r = w * DVector::from_vec(e);
        let sq = f.kernel().weight(r.norm_squared(), 1.0).sqrt();
        let wj = w * j;
        let keep: Vec<usize> = (0..cols).filter(|c| free[c / 6]).collect();
        (wj.select_columns(&keep) * sq, r * sq)
    }

    #[test]
    fn every_path_gives_the_whitened_weighted_system() {
        let g = graph();
        let sys = System::new(&g, false).unwrap_or_else(|e| panic!("{e}"));
        let mut work = sys.work(&g);
        let paths: Vec<bool> = sys.maps.iter().map(|m| m.pair.is_some()).collect();
        assert_eq!(paths, vec![true, false, false]);
        let free = [[true, true], [false, true], [false, true]];
        for (i, ((f, m), w)) in g.factors.iter().zip(&sys.maps).zip(&mut work).enumerate() {
            let cost = linearize_one(i, f.as_ref(), m, &g.values, w, 1.0)
                .unwrap_or_else(|e| panic!("{e}"));
            let (jw, rw) = dense_whitened(f.as_ref(), &g.values, &free[i]);
            let s = f.sqrt_information()
                * DVector::from_vec({
                    let mut e = vec![0.0; 6];
                    f.evaluate(&g.values, &mut e, None)
                        .unwrap_or_else(|e| panic!("{e}"));
                    e
                });
            let s = s.norm_squared();
            assert!((cost - 0.5 * f.kernel().rho(s, 1.0)).abs() < 1e-12 * (1.0 + cost));
            assert!((w.s - s).abs() < 1e-12 * (1.0 + s));
            let g_ref = jw.transpose() * &rw;
            let h_ref = jw.transpose() * &jw;
            let tol = 1e-10 * (1.0 + h_ref.amax());
            if m.pair.is_some() {
                // [g_a; g_b], the lower triangles of H_aa and H_bb in column order, then H_ab
                // or H_ba
                assert!((&w.g - &g_ref).amax() < tol);
                let mut k = 0;
                for blk in [0, 6] {
                    for c in 0..6 {
                        for r in c..6 {
                            assert!((w.h[k] - h_ref[(blk + r, blk + c)]).abs() < tol);
                            k += 1;
                        }
                    }
                }
                assert_eq!(k, super::super::maps::PAIR_H - 36);
            } else {
                assert!((&w.jw - &jw).amax() < tol);
                assert!((&w.rw - &rw).amax() < tol);
                assert!((&w.g - &g_ref).amax() < tol);
                for (h, &(r, c)) in w.h.iter().zip(&m.hloc) {
                    assert!((h - h_ref[(r as usize, c as usize)]).abs() < tol);
                }
            }
        }
    }

    #[test]
    fn generic_fallback_matches_the_fixed_size_evaluation() {
        let g = graph();
        let f = g.factors[0].as_ref();
        let fixed = f
            .evaluate_pose_pair(&g.values)
            .unwrap_or_else(|| panic!("BetweenPose has a fixed-size evaluation"))
            .unwrap_or_else(|e| panic!("{e}"));
        let inner = BetweenPose {
            a: f.keys()[0],
            b: f.keys()[1],
            measured: pose(1.0).between(&pose(2.1)),
            information: info(),
        }
        .into_factor()
        .unwrap_or_else(|e| panic!("{e}"));
        let generic = Generic(inner);
        assert!(generic.evaluate_pose_pair(&g.values).is_none());
        let (e, ja, jb) =
            pose_pair_jacobians(&generic, &g.values).unwrap_or_else(|e| panic!("{e}"));
        assert!((e - fixed.0).amax() < 1e-12);
        assert!((ja - fixed.1).amax() < 1e-9);
        assert!((jb - fixed.2).amax() < 1e-9);
    }

    #[test]
    fn whitened_columns_skip_fixed_slots_and_sum_repeated_ones() {
        let sw = DMatrix::from_fn(2, 3, |r, c| (1 + r + 2 * c) as f64);
        let jac = DMatrix::from_fn(3, 4, |r, c| {
            if (r + c) % 3 == 0 {
                0.0
            } else {
                (r * 4 + c) as f64
            }
        });
        // slot 0: raw columns 0..2 → local 0..2; slot 1: fixed; slot 2: raw column 3 → local 0
        let slots = [(0, 2, Some(0)), (2, 1, None), (3, 1, Some(0))];
        let mut jw = DMatrix::zeros(2, 2);
        add_whitened_columns(&sw, &jac, &slots, &mut jw);
        let wj = &sw * &jac;
        let expect =
            DMatrix::from_columns(&[wj.column(0) + wj.column(3), wj.column(1).into_owned()]);
        assert!((jw - expect).amax() < 1e-12);
    }

    #[test]
    fn non_finite_jacobians_are_reported_with_the_factor() {
        let g = graph();
        let sys = System::new(&g, false).unwrap_or_else(|e| panic!("{e}"));
        let mut work = sys.work(&g);
        let (f, m, w) = (g.factors[2].as_ref(), &sys.maps[2], &mut work[2]);
        w.jw.fill(f64::NAN);
        match finish(2, f, m, w, 1.0) {
            Err(GraphError::NonFinite { factor_id, factor }) => {
                assert_eq!((factor_id, factor), (2, "Generic"));
            }
            other => panic!("expected NonFinite, got {other:?}"),
        }
    }
}
