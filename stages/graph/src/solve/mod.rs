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

use crate::error::GraphError;
use crate::graph::{FactorId, Graph, Values};
use crate::kernel::Kernel;
use crate::linear::{System, Work, set_norms, total_cost_with_norms};
use std::time::Instant;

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
    /// Print one line per iteration to stderr.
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

/// Optimise the graph in place.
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

fn retract_all(values: &Values, offsets: &[Option<usize>], delta: &[f64]) -> Values {
    let vals = values
        .vals
        .iter()
        .zip(offsets)
        .map(|(v, o)| match o {
            Some(o) => v.retract(&delta[*o..*o + v.kind().dim()]),
            None => *v,
        })
        .collect();
    Values { vals }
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
fn run_from(
    graph: &mut Graph,
    sys: &mut System,
    work: &mut [Work],
    options: &SolverOptions,
    timing: &mut Timing,
    start_cost: &mut f64,
) -> Result<Inner, GraphError> {
    let n = sys.n;
    let mut lambda = options.initial_lambda;
    let mut nu = 2.0;
    let mut cost = timed(&mut timing.linearize_s, || {
        sys.linearize(graph, &graph.values, work)
    })?;
    *start_cost = cost;
    let mut iterations = 1;
    let mut delta = vec![0.0; n];
    let mut damping = vec![0.0; n];
    let mut chord_ok = false;
    let mut last_rel = f64::INFINITY;
    loop {
        if cost <= options.absolute_cost_tol {
            return Ok(Inner {
                iterations,
                cost,
                termination: Termination::AbsoluteCost,
            });
        }
        let gmax = sys.g.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        if gmax < options.gradient_tol {
            return Ok(Inner {
                iterations,
                cost,
                termination: Termination::SmallGradient,
            });
        }
        // A chord step with the previous factor, when the last step showed the model is good.
        let chord = if chord_ok
            && last_rel < CHORD_MAX_REL_DECREASE
            && options.method == Method::Lm
            && options.chord_steps
        {
            chord_step(graph, sys, &mut delta, cost, timing, options.verbose)?
        } else {
            None
        };
        chord_ok = false;
        let accepted = match chord {
            Some(a) => {
                // keep the factor while it still delivers the Newton decrease (Shamanskii)
                chord_ok = a.3;
                a
            }
            None => {
                // inner loop: find an acceptable step
                let diag = sys.diagonal();
                loop {
                    match options.method {
                        Method::Gn => damping.iter_mut().for_each(|d| *d = 0.0),
                        Method::Lm => {
                            for (d, h) in damping.iter_mut().zip(&diag) {
                                *d = lambda * h.clamp(1e-6, 1e32);
                            }
                        }
                    }
                    let tf = Instant::now();
                    let fres = timed(&mut timing.factorize_s, || sys.factorize(&damping));
                    if options.verbose {
                        eprintln!("  factorize {:.4}s", tf.elapsed().as_secs_f64());
                    }
                    let ok = match fres {
                        Ok(()) => true,
                        Err(e) => {
                            if options.method == Method::Gn {
                                return Err(e);
                            }
                            false
                        }
                    };
                    if ok {
                        for (d, g) in delta.iter_mut().zip(&sys.g) {
                            *d = -g;
                        }
                        timed(&mut timing.backsolve_s, || {
                            sys.solve_in_place(&mut delta, 1)
                        })?;
                        let step_max = delta.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                        if step_max < options.step_tol || !step_max.is_finite() {
                            return Ok(Inner {
                                iterations,
                                cost,
                                termination: Termination::SmallStep,
                            });
                        }
                        let trial = retract_all(&graph.values, &sys.offsets, &delta);
                        let (new_cost, norms) =
                            timed(&mut timing.cost_s, || total_cost_with_norms(graph, &trial))?;
                        if options.method == Method::Gn {
                            if new_cost > cost {
                                return Ok(Inner {
                                    iterations,
                                    cost,
                                    termination: Termination::CostIncreased,
                                });
                            }
                            break (trial, new_cost, norms, true);
                        }
                        let gd: f64 = delta.iter().zip(&sys.g).map(|(d, g)| d * g).sum();
                        let dd: f64 = delta.iter().zip(&damping).map(|(d, w)| d * d * w).sum();
                        let predicted = -0.5 * gd + 0.5 * dd;
                        let rho = if predicted > 0.0 {
                            (cost - new_cost) / predicted
                        } else {
                            -1.0
                        };
                        if options.verbose {
                            eprintln!("  step: gain ratio {rho:.4}");
                        }
                        if rho > 0.0 && new_cost <= cost {
                            lambda *= options
                                .lambda_min_factor
                                .max(1.0 - (2.0 * rho - 1.0).powi(3));
                            lambda = lambda.max(1e-15);
                            nu = 2.0;
                            chord_ok = rho > options.chord_min_gain;
                            break (trial, new_cost, norms, true);
                        }
                    }
                    lambda *= nu;
                    nu *= 2.0;
                    if lambda > options.max_lambda {
                        return Ok(Inner {
                            iterations,
                            cost,
                            termination: Termination::LambdaTooLarge,
                        });
                    }
                }
            }
        };
        let (trial, new_cost, norms, may_stop) = accepted;
        if options.verbose {
            eprintln!(
                "iter {iterations:3}  cost {cost:.12e} -> {new_cost:.12e}  lambda {lambda:.2e}"
            );
        }
        graph.values = trial;
        let decrease = cost - new_cost;
        let rel = decrease / cost.max(1e-300);
        last_rel = rel;
        // Stopping here needs no new linearisation: the trial evaluation already gave the
        // cost and every factor's residual norm (for kernel weights and GNC).
        let stop = if rel < options.relative_cost_tol && may_stop {
            Some(Termination::RelativeCostDecrease)
        } else if iterations >= options.max_iterations {
            Some(Termination::MaxIterations)
        } else {
            None
        };
        if let Some(termination) = stop {
            set_norms(work, &norms);
            return Ok(Inner {
                iterations,
                cost: new_cost,
                termination,
            });
        }
        cost = timed(&mut timing.linearize_s, || {
            sys.linearize(graph, &graph.values, work)
        })?;
        iterations += 1;
    }
}

/// An accepted step: trial values, their cost, per-factor squared norms, and whether the
/// relative-decrease stopping test may use it.
type Accepted = (Values, f64, Vec<f64>, bool);

/// Chord steps are tried only in the final phase: after a step that lowered the cost by less
/// than this fraction (far from the optimum the Hessian changes too much between points).
const CHORD_MAX_REL_DECREASE: f64 = 0.1;

/// Fraction of the Newton-decrement estimate a chord step must reach (model and actual).
const CHORD_MODEL_RATIO: f64 = 0.9;

/// The chord step `δ = −(H₀ + λD₀)⁻¹ g` with the factor still held by `sys` (from the previous
/// point), judged by its gain ratio under the current model `g`, `H`; `None` when rejected.
fn chord_step(
    graph: &Graph,
    sys: &mut System,
    delta: &mut [f64],
    cost: f64,
    timing: &mut Timing,
    verbose: bool,
) -> Result<Option<Accepted>, GraphError> {
    for (d, g) in delta.iter_mut().zip(&sys.g) {
        *d = -g;
    }
    timed(&mut timing.backsolve_s, || sys.solve_in_place(delta, 1))?;
    if !delta.iter().all(|x| x.is_finite()) {
        return Ok(None);
    }
    let hd = sys.h_mul(delta);
    let gd: f64 = delta.iter().zip(&sys.g).map(|(d, g)| d * g).sum();
    let dhd: f64 = delta.iter().zip(&hd).map(|(d, h)| d * h).sum();
    let predicted = -gd - 0.5 * dhd;
    // With the exact factor of H the model decrease equals ½ gᵀH⁻¹g = −½ gᵀδ; a stale factor
    // that no longer represents H shows as a shortfall (checked before any cost evaluation).
    let newton = -0.5 * gd;
    if verbose {
        eprintln!("  chord step: model {predicted:.3e}, Newton estimate {newton:.3e}");
    }
    if !(predicted > 0.0 && predicted >= CHORD_MODEL_RATIO * newton) {
        return Ok(None);
    }
    let trial = retract_all(&graph.values, &sys.offsets, delta);
    let (new_cost, norms) = timed(&mut timing.cost_s, || total_cost_with_norms(graph, &trial))?;
    let rho = (cost - new_cost) / predicted;
    // The stopping test may use a chord step only when it achieved nearly the decrease the
    // exact Newton step would (`½ gᵀ(H₀ + λD₀)⁻¹g`, the Newton decrement with the old factor).
    let may_stop = cost - new_cost >= CHORD_MODEL_RATIO * newton;
    if verbose {
        eprintln!(
            "  chord step: gain ratio {rho:.4}, decrease {:.3e}",
            cost - new_cost
        );
    }
    Ok((rho > 0.25 && new_cost <= cost).then_some((trial, new_cost, norms, may_stop)))
}

fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let r = f();
    *acc += t.elapsed().as_secs_f64();
    r
}
