//! Marginal covariances of selected variables by block solves with the sparse Cholesky
//! factor: for a variable with reduced-system columns `C` (d of them), `Σ = (H⁻¹)_{CC}` is
//! obtained from `H X = E_C` (E_C the d unit columns) — d triangular solve pairs against the
//! factor, never a dense inverse. `H` is the Gauss–Newton Hessian `JᵀWJ` at the current
//! values (robust and GNC weights included). Fixed variables have zero covariance.

use crate::error::{GraphError, LinearError};
use crate::graph::{Graph, VarId};
use crate::linear::System;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// Tangent-space covariance of each requested variable, in request order.
///
/// # Errors
///
/// [`GraphError::MarginalVariable`] for a variable not in the graph (a fixed one gets a zero
/// covariance); otherwise the errors of the linearisation and factorisation ([`GraphError::NonFinite`], [`GraphError::Singular`],
/// [`GraphError::Empty`], [`GraphError::Linear`]).
pub fn marginals(graph: &Graph, vars: &[VarId]) -> Result<Vec<DMatrix<f64>>, GraphError> {
    for v in vars {
        if v.0 >= graph.num_variables() {
            return Err(GraphError::MarginalVariable {
                var: v.0,
                count: graph.num_variables(),
            });
        }
    }
    let mut sys = System::new(graph, false)?;
    let mut work = sys.work(graph);
    sys.linearize(graph, &graph.values, &mut work)?;
    sys.factorize(&[])?;
    let n = sys.n;
    let mut out = Vec::with_capacity(vars.len());
    // batch the right-hand sides, at most ~64 columns at a time
    let mut pending: Vec<(usize, usize, usize)> = Vec::new(); // (request idx, offset, dim)
    let mut results: Vec<Option<DMatrix<f64>>> = vec![None; vars.len()];
    for (idx, v) in vars.iter().enumerate() {
        let d = graph.values.vals[v.0].kind().dim();
        match sys.offsets[v.0] {
            None => results[idx] = Some(DMatrix::zeros(d, d)),
            Some(o) => pending.push((idx, o, d)),
        }
    }
    // Batches of at most ~64 columns, solved in parallel (each on its own scratch, the bits of
    // a sequential solve), at most one batch per worker in memory at a time.
    let mut batches: Vec<&[(usize, usize, usize)]> = Vec::new();
    let mut start = 0;
    while start < pending.len() {
        let mut end = start;
        let mut cols = 0;
        while end < pending.len() && (cols == 0 || cols + pending[end].2 <= 64) {
            cols += pending[end].2;
            end += 1;
        }
        batches.push(&pending[start..end]);
        start = end;
    }
    let solved: Vec<Result<Blocks, GraphError>> = batches
        .par_iter()
        .map(|batch| batch_marginals(&sys, n, batch))
        .collect();
    for blocks in solved {
        for (idx, m) in blocks? {
            results[idx] = Some(m);
        }
    }
    for (r, v) in results.into_iter().zip(vars) {
        out.push(r.ok_or(LinearError::MarginalMissing { var: v.0 })?);
    }
    Ok(out)
}

/// Covariance blocks by request index.
type Blocks = Vec<(usize, DMatrix<f64>)>;

/// The covariance blocks of one batch of requested variables `(request idx, offset, dim)`:
/// `H X = E` for their unit columns, each block symmetrised.
fn batch_marginals(
    sys: &System,
    n: usize,
    batch: &[(usize, usize, usize)],
) -> Result<Blocks, GraphError> {
    let cols: usize = batch.iter().map(|b| b.2).sum();
    let mut rhs = vec![0.0; n * cols];
    let mut c = 0;
    for &(_, o, d) in batch {
        for k in 0..d {
            rhs[(c + k) * n + o + k] = 1.0;
        }
        c += d;
    }
    sys.solve_detached(&mut rhs, cols)?;
    let mut out = Vec::with_capacity(batch.len());
    let mut c = 0;
    for &(idx, o, d) in batch {
        let mut m = DMatrix::zeros(d, d);
        for j in 0..d {
            for i in 0..d {
                m[(i, j)] = rhs[(c + j) * n + o + i];
            }
        }
        out.push((idx, (&m + m.transpose()) * 0.5));
        c += d;
    }
    Ok(out)
}
