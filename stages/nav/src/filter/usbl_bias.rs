//! The session's constant USBL bias `b ~ N(0, σ_b² I₂)` in the solution's horizontal
//! covariance: `P ← P + σ_b² G Gᵀ` with `G = ∂x̂/∂b` ([`add_usbl_bias`]).

use super::NavSolution;
use super::run::filter_solution;
use crate::{Mode, NavError, NavParams};
use seachange_core::geodesy::LocalFrame;
use seachange_core::state::{E, N};
use seachange_survey::Bundle;

/// Add the constant per-session USBL bias `b ~ N(0, σ_b² I₂)` (north, east) to the
/// solution's horizontal covariance: the estimator ignores `b`, so its error is
/// `e₀ + G b` with `e₀` independent of `b` and `G = ∂x̂/∂b`, and the covariance grows by
/// `σ_b² G Gᵀ`. Without LBL every horizontal constraint is a USBL fix or relative, and a
/// common shift of all fixes shifts the whole track: `G = I` exactly (the DR georeferencing
/// median and the aided smoother alike). With LBL ranges used the beacons hold part of the
/// frame and `G` is measured by two more runs with every fix shifted by 1 mm north / east.
pub fn add_usbl_bias(
    sol: &mut NavSolution,
    bundle: &Bundle,
    frame: &LocalFrame,
    params: &NavParams,
    smooth: bool,
) -> Result<(), NavError> {
    let Some(sigma_b) = bundle.usbl_bias_sigma_m() else {
        return Ok(());
    };
    let used = sol.stats.init_usbl_fixes > 0 || sol.stats.usbl_used > 0;
    if !used || sigma_b <= 0.0 {
        return Ok(());
    }
    let s2 = sigma_b * sigma_b;
    if sol.mode == Mode::Dr || sol.stats.lbl_used == 0 {
        for p in &mut sol.covariance {
            p[(N, N)] += s2;
            p[(E, E)] += s2;
        }
        return Ok(());
    }
    const STEP_M: f64 = 1e-3;
    let runs = [[STEP_M, 0.0], [0.0, STEP_M]]
        .map(|d| filter_solution(bundle, frame, params, sol.mode, smooth, d));
    let [Ok(sn), Ok(se)] = runs else {
        let [a, b] = runs;
        a?;
        b?;
        return Ok(());
    };
    for (i, p) in sol.covariance.iter_mut().enumerate() {
        let (Some(x), Some(xn), Some(xe)) = (sol.state.get(i), sn.state.get(i), se.state.get(i))
        else {
            continue;
        };
        // G = [[∂n/∂b_n, ∂n/∂b_e], [∂e/∂b_n, ∂e/∂b_e]]
        let g = nalgebra::Matrix2::new(
            (xn[N] - x[N]) / STEP_M,
            (xe[N] - x[N]) / STEP_M,
            (xn[E] - x[E]) / STEP_M,
            (xe[E] - x[E]) / STEP_M,
        );
        let add = g * g.transpose() * s2;
        p[(N, N)] += add[(0, 0)];
        p[(N, E)] += add[(0, 1)];
        p[(E, N)] += add[(1, 0)];
        p[(E, E)] += add[(1, 1)];
    }
    Ok(())
}
