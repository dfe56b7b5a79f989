//! Levenberg–Marquardt and Gauss–Newton over the sparse normal equations, with a graduated
//! non-convexity (GNC) outer loop when any factor carries [`Kernel::Gnc`].
//!
//! LM solves `(H + λ D) δ = −g` with `D = diag(H)` clamped to `[10⁻⁶, 10³²]` (Marquardt's
//! scaling) and updates λ by Nielsen's rule (with the decrease floor lowered from ⅓ to
//! `lambda_min_factor`, default 0.01): with gain ratio
//! `ρ = (F(x) − F(x ⊕ δ)) / (L(0) − L(δ))`, `L(0) − L(δ) = −½ gᵀδ + ½ λ δᵀDδ`,
//! a step with `ρ > 0` is accepted and `λ ← λ·max(f, 1 − (2ρ − 1)³)`, `ν ← 2`; otherwise
//! `λ ← λ·ν`, `ν ← 2ν`.
//!
//! Chord steps (the simplified-Newton / Shamanskii idea: keep the last factor for one more
//! step, Kelley, *Iterative Methods for Linear and Nonlinear Equations*, §5.4): after a step
//! with `ρ > chord_min_gain` that lowered the cost by less than 10 %, the next point first
//! tries `δ = −M⁻¹g` with the factor `M = H₀ + λD₀` of the previous point. With `M = H` the
//! model decrease `−gᵀδ − ½ δᵀHδ` equals the Newton decrement `½ gᵀH⁻¹g = −½ gᵀδ`; the step
//! is used only when the model decrease reaches 90 % of that estimate (checked before any
//! cost evaluation) and the actual gain ratio exceeds ¼, and it may end the solve by the
//! relative-decrease test only when the actual decrease also reaches 90 % of the estimate —
//! otherwise a fresh factorisation follows. Near the optimum this saves the last numeric
//! factorisation; far from it the test rejects the stale factor after one back-substitution.

mod step;

use crate::error::GraphError;
use crate::graph::{FactorId, Graph};
use crate::kernel::Kernel;
use crate::linear::{System, Work, set_norms};
use std::time::Instant;
use step::{CHORD_MAX_REL_DECREASE, Damping, Step, StepState, chord_step, damped_step, timed};

/// Optimisation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub enum Method {
    /// Levenberg–Marquardt.
    #[default]
    Lm,
    /// Gauss–Newton (no damping; fails on singular systems).
    Gn,
}

/// Solver settings.
#[derive(Debug, Clone)]
pub struct SolverOptions {
    /// Method.
    pub method: Method,
    /// Maximum number of linearisations (outer iterations).
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of an accepted step is below this.
    pub relative_cost_tol: f64,
    /// Stop when the cost is below this.
    pub absolute_cost_tol: f64,
    /// Stop when `|δ|∞ < step_tol`.
    pub step_tol: f64,
    /// Stop when `|g|∞ < gradient_tol`.
    pub gradient_tol: f64,
    /// Initial λ (relative to diag(H)).
    pub initial_lambda: f64,
    /// Smallest factor λ is multiplied by after a good step (Nielsen uses ⅓; pose graphs
    /// have very small Laplacian eigenvalues, so a faster decrease pays off).
    pub lambda_min_factor: f64,
    /// Give up when λ exceeds this.
    pub max_lambda: f64,
    /// Maximum GNC outer steps.
    pub gnc_max_steps: usize,
    /// GNC control-parameter growth factor (TLS: μ ← factor·μ).
    pub gnc_mu_factor: f64,
    /// Use rayon inside the sparse Cholesky.
    pub parallel_factorization: bool,
    /// LM only: after a step whose gain ratio exceeded [`Self::chord_min_gain`] and that
    /// lowered the cost by less than 10 %, first try the chord (simplified-Newton) step
    /// `−(H₀ + λD₀)⁻¹ g` with the previous point's factor at the new linearisation point; used
    /// when its model decrease reaches 90 % of the Newton-decrement estimate and its gain ratio
    /// exceeds ¼ (module docs). Saves one numeric factorisation per accepted chord step.
    pub chord_steps: bool,
    /// Gain ratio of the last factorised step above which a chord step is tried.
    pub chord_min_gain: f64,
    /// Log the per-iteration lines (through `tracing`) at `info` instead of `debug` level;
    /// the step details (factorisation time, gain ratios, chord tests) are at `trace` level.
    pub verbose: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            method: Method::Lm,
            max_iterations: 100,
            relative_cost_tol: 1e-8,
            absolute_cost_tol: 0.0,
            step_tol: 1e-10,
            gradient_tol: 1e-10,
            initial_lambda: 1e-7,
            lambda_min_factor: 0.01,
            max_lambda: 1e16,
            gnc_max_steps: 100,
            gnc_mu_factor: 1.4,
            parallel_factorization: false,
            chord_steps: true,
            chord_min_gain: 0.9,
            verbose: false,
        }
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Termination {
    /// Relative cost decrease below tolerance.
    RelativeCostDecrease,
    /// Cost below the absolute tolerance.
    AbsoluteCost,
    /// Step below tolerance.
    SmallStep,
    /// Gradient below tolerance.
    SmallGradient,
    /// Iteration limit reached (not converged).
    MaxIterations,
    /// λ grew beyond its limit without an acceptable step (stuck; not converged).
    LambdaTooLarge,
    /// Gauss–Newton step increased the cost (not converged).
    CostIncreased,
}

impl Termination {
    /// True for the converged outcomes.
    pub fn converged(self) -> bool {
        matches!(
            self,
            Termination::RelativeCostDecrease
                | Termination::AbsoluteCost
                | Termination::SmallStep
                | Termination::SmallGradient
        )
    }
}

/// Result of [`solve`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct SolveReport {
    /// Linearisations performed (over all GNC steps).
    pub iterations: usize,
    /// Cost at the initial values (`½ Σ rᵀΩr`, robust kernels applied, GNC weights 1).
    pub initial_cost: f64,
    /// Cost at the solution (robust kernels and final GNC weights applied).
    pub final_cost: f64,
    /// Why the (last) inner solve stopped.
    pub termination: Termination,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// Factors whose final weight is below 0.5, with the weight, sorted by id.
    pub downweighted: Vec<(FactorId, f64)>,
    /// GNC outer steps (0 when no GNC factors).
    pub gnc_steps: usize,
    /// Non-zeros of the Cholesky factor.
    pub factor_nnz: usize,
    /// Numeric factorisations performed (≤ iterations + rejected steps; chord steps need none).
    pub factorizations: usize,
    /// Time breakdown, seconds.
    pub timing: Timing,
    /// Whether faer chose the supernodal (vs simplicial) Cholesky.
    pub supernodal: bool,
    /// True when the ordering and symbolic factorisation of a previous solve were reused.
    pub reused_structure: bool,
}

/// Where the solver's time went (seconds).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Timing {
    /// Structure analysis (ordering, symbolic factorisation); 0 when reused.
    pub symbolic_s: f64,
    /// Linearisation and assembly.
    pub linearize_s: f64,
    /// Numeric factorisations.
    pub factorize_s: f64,
    /// Triangular solves.
    pub backsolve_s: f64,
    /// Cost evaluations of trial steps.
    pub cost_s: f64,
}

/// Outcome of one LM / GN run at fixed GNC weights.
pub(crate) struct Inner {
    pub(crate) iterations: usize,
    pub(crate) cost: f64,
    pub(crate) termination: Termination,
}

impl Inner {
    /// The run ended after `iterations` linearisations at cost `cost`.
    fn at(iterations: usize, cost: f64, termination: Termination) -> Inner {
        Inner {
            iterations,
            cost,
            termination,
        }
    }
}

/// Optimise the graph in place.
///
/// # Errors
///
/// [`GraphError::Empty`] for a graph with no free variables or no factors; a factor's
/// evaluation error or [`GraphError::NonFinite`]; [`GraphError::Singular`] when Gauss–Newton
/// meets a singular system (LM raises λ instead); [`GraphError::Linear`] when the ordering
/// ([`crate::LinearError::Ordering`]) or symbolic factorisation
/// ([`crate::LinearError::Symbolic`]) fails.
///
/// # Examples
///
/// ```
/// use nalgebra::{SMatrix, Vector3, Vector6};
/// use seachange_graph::{BetweenPose, Graph, Pose3, SolverOptions, solve};
/// let mut g = Graph::new();
/// let a = g.add_pose(Pose3::identity());
/// let b = g.add_pose(Pose3::identity()); // a poor initial guess
/// g.set_fixed(a, true); // the gauge
/// let measured = Pose3::exp(&Vector6::new(0.0, 0.0, 0.3, 1.0, 0.5, 0.0)); // a_from_b
/// let information = SMatrix::<f64, 6, 6>::identity() * 100.0;
/// g.add_factor(BetweenPose { a, b, measured, information })?;
/// let report = solve(&mut g, &SolverOptions::default())?;
/// assert!(report.final_cost < 1e-12);
/// let b_solved = g.pose(b).ok_or("b is a pose")?;
/// assert!((b_solved.transform_point(&Vector3::zeros()) - measured.transform_point(&Vector3::zeros())).norm() < 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn solve(graph: &mut Graph, options: &SolverOptions) -> Result<SolveReport, GraphError> {
    let t0 = Instant::now();
    let mut timing = Timing::default();
    let ts = Instant::now();
    let mut reused_structure = false;
    let mut sys = match graph.cache.take() {
        Some(s)
            if s.version == graph.structure_version
                && s.parallel == options.parallel_factorization =>
        {
            reused_structure = true;
            s
        }
        _ => Box::new(System::new(graph, options.parallel_factorization)?),
    };
    timing.symbolic_s = ts.elapsed().as_secs_f64();
    let mut work = sys.work(graph);
    sys.factorizations = 0;
    let has_gnc = graph
        .factors
        .iter()
        .any(|f| matches!(f.kernel(), Kernel::Gnc(_)));
    graph.gnc_weights.iter_mut().for_each(|w| *w = 1.0);
    // The first linearisation (GNC weights all 1) evaluates exactly the initial cost.
    let mut initial_cost = f64::NAN;
    let mut inner = run_from(
        graph,
        &mut sys,
        &mut work,
        options,
        &mut timing,
        &mut initial_cost,
    )?;
    let mut iterations = inner.iterations;
    let mut gnc_steps = 0;
    if has_gnc {
        let (it, steps, last) =
            crate::gnc::run_gnc(graph, &mut sys, &mut work, options, &mut timing)?;
        iterations += it;
        gnc_steps = steps;
        inner = last.unwrap_or(inner);
    }
    let downweighted = downweighted(graph, &work);
    let factor_nnz = sys.factor_nnz();
    let factorizations = sys.factorizations;
    let supernodal = sys.supernodal();
    graph.cache = Some(sys);
    Ok(SolveReport {
        iterations,
        initial_cost,
        final_cost: inner.cost,
        termination: inner.termination,
        wall_s: t0.elapsed().as_secs_f64(),
        downweighted,
        gnc_steps,
        factor_nnz,
        factorizations,
        timing,
        supernodal,
        reused_structure,
    })
}

fn downweighted(graph: &Graph, work: &[Work]) -> Vec<(FactorId, f64)> {
    let mut out = Vec::new();
    for (i, (f, w)) in graph.factors.iter().zip(work).enumerate() {
        let weight = match f.kernel() {
            Kernel::None => 1.0,
            Kernel::Gnc(_) => graph.gnc_weights[i],
            k => k.weight(w.s, 1.0),
        };
        if weight < 0.5 {
            out.push((FactorId(i), weight));
        }
    }
    out
}

/// One LM / GN run at fixed GNC weights, warm-started from the graph values.
pub(crate) fn run(
    graph: &mut Graph,
    sys: &mut System,
    work: &mut [Work],
    options: &SolverOptions,
    timing: &mut Timing,
) -> Result<Inner, GraphError> {
    let mut start = 0.0;
    run_from(graph, sys, work, options, timing, &mut start)
}

/// [`run`], also returning the cost at the starting values in `start_cost`.
///
/// Each iteration: the stopping tests at the linearisation point ([`converged_at`]), then a
/// chord step with the previous factor when the last step showed the model is good
/// ([`chord_step`]), else the damped inner loop ([`damped_step`]); the accepted trial point
/// becomes the new values and, unless [`stop_after_step`] ends the run, is relinearised.
fn run_from(
    graph: &mut Graph,
    sys: &mut System,
    work: &mut [Work],
    options: &SolverOptions,
    timing: &mut Timing,
    start_cost: &mut f64,
) -> Result<Inner, GraphError> {
    let mut st = StepState {
        lm: Damping {
            lambda: options.initial_lambda,
            nu: 2.0,
        },
        delta: vec![0.0; sys.n],
        damping: vec![0.0; sys.n],
    };
    let mut cost = timed(&mut timing.linearize_s, || {
        sys.linearize(graph, &graph.values, work)
    })?;
    *start_cost = cost;
    let mut iterations = 1;
    let mut chord_ok = false;
    let mut last_rel = f64::INFINITY;
    loop {
        if let Some(termination) = converged_at(cost, &sys.g, options) {
            return Ok(Inner::at(iterations, cost, termination));
        }
        // A chord step with the previous factor, when the last step showed the model is good.
        let chord = if chord_ok
            && last_rel < CHORD_MAX_REL_DECREASE
            && options.method == Method::Lm
            && options.chord_steps
        {
            chord_step(graph, sys, &mut st.delta, cost, timing)?
        } else {
            None
        };
        let accepted;
        (accepted, chord_ok) = match chord {
            // keep the factor while it still delivers the Newton decrease (Shamanskii)
            Some(a) => {
                let keep = a.3;
                (a, keep)
            }
            None => match damped_step(graph, sys, options, timing, &mut st, cost)? {
                Step::Accepted(a, keep) => (a, keep),
                Step::Stop(termination) => return Ok(Inner::at(iterations, cost, termination)),
            },
        };
        let (trial, new_cost, norms, may_stop) = accepted;
        log_iteration(options.verbose, iterations, cost, new_cost, st.lm.lambda);
        graph.values = trial;
        let decrease = cost - new_cost;
        let rel = decrease / cost.max(1e-300);
        last_rel = rel;
        // Stopping here needs no new linearisation: the trial evaluation already gave the
        // cost and every factor's residual norm (for kernel weights and GNC).
        if let Some(termination) = stop_after_step(rel, may_stop, iterations, options) {
            set_norms(work, &norms);
            return Ok(Inner::at(iterations, new_cost, termination));
        }
        cost = timed(&mut timing.linearize_s, || {
            sys.linearize(graph, &graph.values, work)
        })?;
        iterations += 1;
    }
}

/// One line per iteration: at `info` level when [`SolverOptions::verbose`], else `debug`.
fn log_iteration(verbose: bool, iterations: usize, cost: f64, new_cost: f64, lambda: f64) {
    if verbose {
        tracing::info!(
            "iter {iterations:3}  cost {cost:.12e} -> {new_cost:.12e}  lambda {lambda:.2e}"
        );
    } else {
        tracing::debug!(
            "iter {iterations:3}  cost {cost:.12e} -> {new_cost:.12e}  lambda {lambda:.2e}"
        );
    }
}

/// Stopping tests at a linearisation point: cost `F ≤ absolute_cost_tol`, then
/// `|g|∞ < gradient_tol`.
fn converged_at(cost: f64, g: &[f64], options: &SolverOptions) -> Option<Termination> {
    if cost <= options.absolute_cost_tol {
        return Some(Termination::AbsoluteCost);
    }
    let gmax = g.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    (gmax < options.gradient_tol).then_some(Termination::SmallGradient)
}

/// Stopping tests after an accepted step with relative decrease `rel = (F − F′)/F`: the
/// relative-decrease test (only when the step allows it, `may_stop`), then the iteration limit.
fn stop_after_step(
    rel: f64,
    may_stop: bool,
    iterations: usize,
    options: &SolverOptions,
) -> Option<Termination> {
    if rel < options.relative_cost_tol && may_stop {
        Some(Termination::RelativeCostDecrease)
    } else if iterations >= options.max_iterations {
        Some(Termination::MaxIterations)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stopping_tests() {
        let o = SolverOptions {
            absolute_cost_tol: 1e-3,
            gradient_tol: 1e-6,
            relative_cost_tol: 1e-8,
            max_iterations: 5,
            ..SolverOptions::default()
        };
        assert_eq!(
            converged_at(1e-3, &[1.0], &o),
            Some(Termination::AbsoluteCost)
        );
        assert_eq!(
            converged_at(1.0, &[1e-7, -9e-7], &o),
            Some(Termination::SmallGradient)
        );
        assert_eq!(converged_at(1.0, &[1e-7, -2e-6], &o), None);
        assert_eq!(
            stop_after_step(1e-9, true, 1, &o),
            Some(Termination::RelativeCostDecrease)
        );
        // a chord step that fell short of the Newton decrease may not stop the run
        assert_eq!(stop_after_step(1e-9, false, 1, &o), None);
        assert_eq!(
            stop_after_step(1e-9, false, 5, &o),
            Some(Termination::MaxIterations)
        );
        assert_eq!(stop_after_step(0.5, true, 4, &o), None);
    }
}
