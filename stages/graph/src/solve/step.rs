//! One Levenberg–Marquardt / Gauss–Newton step at a linearisation point: the damped inner
//! loop with fresh factorisations, and the chord step that reuses the previous factor.
//!
//! With `H = JᵀJ`, `g = Jᵀr` assembled at `x`, a damped step solves
//! `(H + diag(d)) δ = −g`, `d = λ · clamp(diag(H), 10⁻⁶, 10³²)` (Marquardt; `d = 0` for
//! Gauss–Newton), evaluates `F(x ⊕ δ)` and the gain ratio
//! `ρ = (F(x) − F(x ⊕ δ)) / (−½ gᵀδ + ½ δᵀ diag(d) δ)`, and updates λ by Nielsen's rule
//! (accept: `λ ← λ·max(f, 1 − (2ρ − 1)³)`, `ν ← 2`; reject: `λ ← λ·ν`, `ν ← 2ν`). The chord
//! step `δ = −(H₀ + λD₀)⁻¹ g` keeps the factor of the previous point and is judged against the
//! Newton-decrement estimate `−½ gᵀδ` (parent module docs).

use super::{Method, SolverOptions, Termination, Timing};
use crate::error::GraphError;
use crate::graph::{Graph, Values};
use crate::linear::{System, total_cost_with_norms};
use std::time::Instant;

pub(super) fn retract_all(values: &Values, offsets: &[Option<usize>], delta: &[f64]) -> Values {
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

/// Levenberg–Marquardt damping state (Nielsen's rule, module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Damping {
    /// λ, relative to `diag(H)`.
    pub(super) lambda: f64,
    /// Growth factor ν of λ after a rejected step.
    pub(super) nu: f64,
}

impl Damping {
    /// After an accepted step with gain ratio `ρ`: `λ ← max(λ·max(f, 1 − (2ρ − 1)³), 10⁻¹⁵)`,
    /// `ν ← 2` (`f` = `lambda_min_factor`).
    fn accept(&mut self, rho: f64, min_factor: f64) {
        self.lambda *= min_factor.max(1.0 - (2.0 * rho - 1.0).powi(3));
        self.lambda = self.lambda.max(1e-15);
        self.nu = 2.0;
    }

    /// After a rejected step (or a failed factorisation): `λ ← λ·ν`, `ν ← 2ν`.
    fn reject(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }
}

/// The damping `d` of `H + diag(d)`: Marquardt's `d = λ · clamp(diag(H), 10⁻⁶, 10³²)` for LM,
/// zero for Gauss–Newton.
fn set_damping(method: Method, lambda: f64, diag: &[f64], damping: &mut [f64]) {
    match method {
        Method::Gn => damping.iter_mut().for_each(|d| *d = 0.0),
        Method::Lm => {
            for (d, h) in damping.iter_mut().zip(diag) {
                *d = lambda * h.clamp(1e-6, 1e32);
            }
        }
    }
}

/// LM gain ratio `ρ = (F(x) − F(x ⊕ δ)) / (L(0) − L(δ))` with the predicted decrease
/// `L(0) − L(δ) = −½ gᵀδ + ½ δᵀ diag(d) δ`; −1 when the prediction is not positive.
fn gain_ratio(delta: &[f64], g: &[f64], damping: &[f64], cost: f64, new_cost: f64) -> f64 {
    let gd: f64 = delta.iter().zip(g).map(|(d, g)| d * g).sum();
    let dd: f64 = delta.iter().zip(damping).map(|(d, w)| d * d * w).sum();
    let predicted = -0.5 * gd + 0.5 * dd;
    if predicted > 0.0 {
        (cost - new_cost) / predicted
    } else {
        -1.0
    }
}

/// The step buffers and the LM damping state of one run.
pub(super) struct StepState {
    /// λ and ν.
    pub(super) lm: Damping,
    /// The step `δ` (length n).
    pub(super) delta: Vec<f64>,
    /// The damping `d` of `H + diag(d)` (length n).
    pub(super) damping: Vec<f64>,
}

/// Outcome of the damped inner loop.
pub(super) enum Step {
    /// An accepted step, and whether the next iteration may try a chord step.
    Accepted(Accepted, bool),
    /// The run ends at the current point.
    Stop(Termination),
}

/// Outcome of one step with a fresh factorisation.
enum Trial {
    /// A Gauss–Newton step that did not raise the cost.
    Gn(Accepted),
    /// An LM trial point and its gain ratio (accepted or not by the caller).
    Lm(Accepted, f64),
    /// The run ends at the current point (step too small or not finite, GN cost increase).
    Stop(Termination),
}

/// The damped inner loop: factorise `H + diag(d)` ([`set_damping`]), take the step
/// ([`factorised_step`]) and raise λ ([`Damping::reject`]) until a step is accepted
/// (`ρ > 0` and no cost increase, then [`Damping::accept`]) or a stopping rule fires
/// (λ beyond `max_lambda`). Gauss–Newton takes the first finite step and fails on a singular
/// system.
pub(super) fn damped_step(
    graph: &Graph,
    sys: &mut System,
    options: &SolverOptions,
    timing: &mut Timing,
    st: &mut StepState,
    cost: f64,
) -> Result<Step, GraphError> {
    let diag = sys.diagonal();
    loop {
        set_damping(options.method, st.lm.lambda, &diag, &mut st.damping);
        let tf = Instant::now();
        let fres = timed(&mut timing.factorize_s, || sys.factorize(&st.damping));
        tracing::trace!("  factorize {:.4}s", tf.elapsed().as_secs_f64());
        match fres {
            Ok(()) => match factorised_step(graph, sys, options, timing, st, cost)? {
                Trial::Stop(termination) => return Ok(Step::Stop(termination)),
                Trial::Gn(a) => return Ok(Step::Accepted(a, false)),
                Trial::Lm(a, rho) if rho > 0.0 && a.1 <= cost => {
                    st.lm.accept(rho, options.lambda_min_factor);
                    return Ok(Step::Accepted(a, rho > options.chord_min_gain));
                }
                Trial::Lm(..) => {}
            },
            Err(e) if options.method == Method::Gn => return Err(e),
            Err(_) => {}
        }
        st.lm.reject();
        if st.lm.lambda > options.max_lambda {
            return Ok(Step::Stop(Termination::LambdaTooLarge));
        }
    }
}

/// With a fresh factor of `H + diag(d)`: `δ = −(H + diag(d))⁻¹ g`, the small-step test
/// `|δ|∞ < step_tol` (or not finite), the trial point `x ⊕ δ` and its cost; GN stops on a
/// cost increase, LM reports the gain ratio ([`gain_ratio`]).
fn factorised_step(
    graph: &Graph,
    sys: &mut System,
    options: &SolverOptions,
    timing: &mut Timing,
    st: &mut StepState,
    cost: f64,
) -> Result<Trial, GraphError> {
    let (delta, damping) = (&mut st.delta, &st.damping);
    for (d, g) in delta.iter_mut().zip(&sys.g) {
        *d = -g;
    }
    timed(&mut timing.backsolve_s, || sys.solve_in_place(delta, 1))?;
    let step_max = delta.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if step_max < options.step_tol || !step_max.is_finite() {
        return Ok(Trial::Stop(Termination::SmallStep));
    }
    let trial = retract_all(&graph.values, &sys.offsets, delta);
    let (new_cost, norms) = timed(&mut timing.cost_s, || total_cost_with_norms(graph, &trial))?;
    if options.method == Method::Gn {
        if new_cost > cost {
            return Ok(Trial::Stop(Termination::CostIncreased));
        }
        return Ok(Trial::Gn((trial, new_cost, norms, true)));
    }
    let rho = gain_ratio(delta, &sys.g, damping, cost, new_cost);
    tracing::trace!("  step: gain ratio {rho:.4}");
    Ok(Trial::Lm((trial, new_cost, norms, true), rho))
}

/// An accepted step: trial values, their cost, per-factor squared norms, and whether the
/// relative-decrease stopping test may use it.
pub(super) type Accepted = (Values, f64, Vec<f64>, bool);

/// Chord steps are tried only in the final phase: after a step that lowered the cost by less
/// than this fraction (far from the optimum the Hessian changes too much between points).
pub(super) const CHORD_MAX_REL_DECREASE: f64 = 0.1;

/// Fraction of the Newton-decrement estimate a chord step must reach (model and actual).
const CHORD_MODEL_RATIO: f64 = 0.9;

/// The chord step `δ = −(H₀ + λD₀)⁻¹ g` with the factor still held by `sys` (from the previous
/// point), judged by its gain ratio under the current model `g`, `H`; `None` when rejected.
pub(super) fn chord_step(
    graph: &Graph,
    sys: &mut System,
    delta: &mut [f64],
    cost: f64,
    timing: &mut Timing,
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
    tracing::trace!("  chord step: model {predicted:.3e}, Newton estimate {newton:.3e}");
    if !(predicted > 0.0 && predicted >= CHORD_MODEL_RATIO * newton) {
        return Ok(None);
    }
    let trial = retract_all(&graph.values, &sys.offsets, delta);
    let (new_cost, norms) = timed(&mut timing.cost_s, || total_cost_with_norms(graph, &trial))?;
    let rho = (cost - new_cost) / predicted;
    // The stopping test may use a chord step only when it achieved nearly the decrease the
    // exact Newton step would (`½ gᵀ(H₀ + λD₀)⁻¹g`, the Newton decrement with the old factor).
    let may_stop = cost - new_cost >= CHORD_MODEL_RATIO * newton;
    tracing::trace!(
        "  chord step: gain ratio {rho:.4}, decrease {:.3e}",
        cost - new_cost
    );
    Ok((rho > 0.25 && new_cost <= cost).then_some((trial, new_cost, norms, may_stop)))
}

/// Run `f`, adding its wall time to `acc` (seconds).
pub(super) fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let r = f();
    *acc += t.elapsed().as_secs_f64();
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nielsen_rule_on_accept_and_reject() {
        let mut lm = Damping {
            lambda: 1.0,
            nu: 8.0,
        };
        // ρ = 1: 1 − (2ρ − 1)³ = 0, so λ falls by the floor factor
        lm.accept(1.0, 0.01);
        assert_eq!(
            lm,
            Damping {
                lambda: 0.01,
                nu: 2.0
            }
        );
        // ρ = ½: factor 1 − 0 = 1
        lm.accept(0.5, 0.01);
        assert_eq!(lm.lambda, 0.01);
        // ρ = ¼: factor 1 − (−½)³ = 1.125
        lm.accept(0.25, 0.01);
        assert!((lm.lambda - 0.01125).abs() < 1e-17);
        lm.lambda = 1e-14;
        lm.accept(1.0, 0.01);
        assert_eq!(lm.lambda, 1e-15, "λ floor");
        lm.reject();
        lm.reject();
        assert_eq!(
            lm,
            Damping {
                lambda: 8e-15,
                nu: 8.0
            }
        );
    }

    #[test]
    fn marquardt_damping_is_clamped_and_gauss_newton_has_none() {
        let diag = [0.0, 2.0, 1e40];
        let mut d = [9.0; 3];
        set_damping(Method::Lm, 0.5, &diag, &mut d);
        assert_eq!(d, [0.5e-6, 1.0, 0.5e32]);
        set_damping(Method::Gn, 0.5, &diag, &mut d);
        assert_eq!(d, [0.0; 3]);
    }

    #[test]
    fn gain_ratio_against_the_predicted_decrease() {
        // g = (1, −2), δ = (−1, 1), d = (2, 4): −½ gᵀδ + ½ δᵀdiag(d)δ = 1.5 + 3 = 4.5
        let rho = gain_ratio(&[-1.0, 1.0], &[1.0, -2.0], &[2.0, 4.0], 10.0, 1.0);
        assert_eq!(rho, 2.0);
        // an uphill step predicts no decrease
        assert_eq!(
            gain_ratio(&[1.0, 0.0], &[1.0, 0.0], &[0.0, 0.0], 10.0, 1.0),
            -1.0
        );
    }
}
