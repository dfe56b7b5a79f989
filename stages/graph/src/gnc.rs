//! Graduated non-convexity with the truncated-least-squares surrogate (Yang, Antonante,
//! Tzoumas, Carlone, "Graduated Non-Convexity for Robust Spatial Perception", RA-L 2020).
//!
//! Factors with [`crate::Kernel::Gnc`]`(c̄)` get a weight `wᵢ`; with the normalised residual
//! `ŝᵢ = |rᵢ|² / c̄ᵢ²` and control parameter μ (grown by `gnc_mu_factor` each step from
//! `μ₀ = 1 / (2 max ŝ − 1)`), the TLS weight update is
//!
//! ```text
//! wᵢ = 0                         if ŝᵢ > (μ+1)/μ
//! wᵢ = 1                         if ŝᵢ < μ/(μ+1)
//! wᵢ = √(μ(μ+1)/ŝᵢ) − μ          otherwise
//! ```
//!
//! followed by a weighted least-squares solve warm-started at the previous solution. The loop
//! stops when all weights are binary (within 10⁻⁶) or after `gnc_max_steps`.

use crate::error::GraphError;
use crate::graph::Graph;
use crate::kernel::Kernel;
use crate::linear::{System, Work};
use crate::solve::{Inner, SolverOptions, Timing, run};

/// Run the GNC outer loop after an initial unweighted solve. Returns (iterations, steps, last).
pub(crate) fn run_gnc(
    graph: &mut Graph,
    sys: &mut System,
    work: &mut [Work],
    options: &SolverOptions,
    timing: &mut Timing,
) -> Result<(usize, usize, Option<Inner>), GraphError> {
    let gnc: Vec<(usize, f64)> = graph
        .factors
        .iter()
        .enumerate()
        .filter_map(|(i, f)| match f.kernel() {
            Kernel::Gnc(c) if c > 0.0 => Some((i, c * c)),
            _ => None,
        })
        .collect();
    if gnc.is_empty() {
        return Ok((0, 0, None));
    }
    let normalized =
        |work: &[Work]| -> Vec<f64> { gnc.iter().map(|&(i, c2)| work[i].s / c2).collect() };
    let s = normalized(work);
    let smax = s.iter().cloned().fold(0.0_f64, f64::max);
    if smax <= 1.0 {
        return Ok((0, 0, None));
    }
    let mut mu = 1.0 / (2.0 * smax - 1.0);
    let mut iterations = 0;
    let mut last = None;
    let mut steps = 0;
    while steps < options.gnc_max_steps {
        steps += 1;
        let s = normalized(work);
        let mut binary = true;
        for (&(i, _), &si) in gnc.iter().zip(&s) {
            let w = if si > (mu + 1.0) / mu {
                0.0
            } else if si < mu / (mu + 1.0) {
                1.0
            } else {
                ((mu * (mu + 1.0) / si).sqrt() - mu).clamp(0.0, 1.0)
            };
            if w > 1e-6 && w < 1.0 - 1e-6 {
                binary = false;
            }
            graph.gnc_weights[i] = w;
        }
        let r = run(graph, sys, work, options, timing)?;
        iterations += r.iterations;
        last = Some(r);
        if binary {
            break;
        }
        mu *= options.gnc_mu_factor;
    }
    Ok((iterations, steps, last))
}
