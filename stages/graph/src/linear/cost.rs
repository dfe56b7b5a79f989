//! Cost evaluation without linearisation (trial points of the LM step, GNC weights).
//!
//! Factor `i` with error `eᵢ`, square-root information `Wᵢ`, kernel `ρᵢ` and GNC weight `μᵢ`
//! costs `½ ρᵢ(sᵢ; μᵢ)` with `sᵢ = |Wᵢ eᵢ|²`; the total `F = Σᵢ ½ ρᵢ(sᵢ)` is evaluated in
//! parallel and summed in factor order (deterministic). `sᵢ` is accumulated row by row of
//! `Wᵢ eᵢ` in the order of `eᵢ`'s entries.

use crate::error::GraphError;
use crate::graph::{Factor, Graph, Values};
use rayon::prelude::*;

use super::Work;

/// Cost `½ Σ ρ(|W e|²)` at `values` (parallel, summed in factor order).
pub(crate) fn total_cost(graph: &Graph, values: &Values) -> Result<f64, GraphError> {
    let costs: Vec<Result<f64, GraphError>> = graph
        .factors
        .par_iter()
        .zip(graph.gnc_weights.par_iter())
        .enumerate()
        .with_min_len(256)
        .map(|(i, (f, &gw))| factor_cost(i, f.as_ref(), values, gw).map(|(c, _)| c))
        .collect();
    let mut s = 0.0;
    for c in costs {
        s += c?;
    }
    Ok(s)
}

/// Cost and the per-factor squared whitened norms at `values`.
pub(crate) fn total_cost_with_norms(
    graph: &Graph,
    values: &Values,
) -> Result<(f64, Vec<f64>), GraphError> {
    // (cost, norm) per factor, NaN on error (the first failing factor is re-run for its error)
    let mut cn = Vec::with_capacity(graph.factors.len());
    graph
        .factors
        .par_iter()
        .zip(graph.gnc_weights.par_iter())
        .enumerate()
        .with_min_len(256)
        .map(|(i, (f, &gw))| factor_cost(i, f.as_ref(), values, gw).unwrap_or((f64::NAN, f64::NAN)))
        .collect_into_vec(&mut cn);
    let mut total = 0.0;
    let mut norms = Vec::with_capacity(cn.len());
    for (i, &(c, s)) in cn.iter().enumerate() {
        if c.is_nan() {
            let (f, gw) = (&graph.factors[i], graph.gnc_weights[i]);
            factor_cost(i, f.as_ref(), values, gw)?;
            return Err(GraphError::NonFinite {
                factor_id: i,
                factor: f.name(),
            });
        }
        total += c;
        norms.push(s);
    }
    Ok((total, norms))
}

/// Record squared norms computed elsewhere (keeps kernel weights current without relinearising).
pub(crate) fn set_norms(work: &mut [Work], norms: &[f64]) {
    for (w, s) in work.iter_mut().zip(norms) {
        w.s = *s;
    }
}

/// Cost and squared whitened norm of one factor.
pub(crate) fn factor_cost(
    i: usize,
    f: &dyn Factor,
    values: &Values,
    gnc_weight: f64,
) -> Result<(f64, f64), GraphError> {
    let dim = f.error_dim();
    let mut stack = [0.0; 16];
    let mut heap = Vec::new();
    let e: &mut [f64] = if dim <= 16 {
        &mut stack[..dim]
    } else {
        heap.resize(dim, 0.0);
        &mut heap
    };
    f.evaluate(values, e, None)?;
    let w = f.sqrt_information();
    let mut s = 0.0;
    for r in 0..w.nrows() {
        let mut acc = 0.0;
        for (c, ec) in e.iter().enumerate() {
            acc += w[(r, c)] * ec;
        }
        s += acc * acc;
    }
    let c = 0.5 * f.kernel().rho(s, gnc_weight);
    if !c.is_finite() {
        return Err(GraphError::NonFinite {
            factor_id: i,
            factor: f.name(),
        });
    }
    Ok((c, s))
}
