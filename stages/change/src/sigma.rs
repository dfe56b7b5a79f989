//! The relative uncertainty of a difference of two co-registered maps.
//!
//! σ_Δ holds what differs between the two maps, not their absolute georeferencing error (which
//! the alignment removes). Per cell, with `f`, `t` the two sessions:
//!
//! ```text
//! σ_Δ² = k_b² · ( σ_f² + σ_t²  +  σ_h² · |∇z|²  +  σ_v²  +  2 σ_env² )
//! σ_s² = (π/2) · s_s² / min(n_s, L)  +  (c_s / 2)²           one session's cell
//! σ_env² = σ_tide² + (0.01 m/hPa · σ_baro)²                   per session
//! ```
//!
//! * a gap-filled cell (`use_interpolated`, crate::interpolated) has no soundings: its σ_s² is
//!   the larger of the one-sounding value below (session medians of s and c) and its fill σ².
//! * `s`, `n`: the cell's sounding standard deviation and count (the grid's bands 2 and 3);
//!   `(π/2)s²/n` is the variance of a median of n samples; `L` (`independent_looks`) caps n
//!   because the beams of one ping share its attitude and range-scale error. Cells with one
//!   sounding take the session's median `s`.
//! * `c`: the session's self-consistency at the cell (Roman & Singh: the mean distance between
//!   overlapping submaps; the session's median where one submap covers the cell), the
//!   intra-session navigation residual; `c/2` is the error of either submap about their mean.
//! * `σ_h`, `σ_v`: the relative horizontal and vertical σ of the two sessions — from the
//!   rigid alignment's registration covariance for dr/aided/slam (the level of detection from
//!   the registration covariance of M3C2-EP), from the merge link's covariance for merged;
//!   `|∇z|` the slope of `to`: with `from` as the reference, a relative shift δ of `to` makes
//!   the error `∇z_t · δ` (on stable ground the two slopes agree; on changed ground — a pit
//!   wall dug into flat sediment — only `to`'s is right). The slope classes of the
//!   calibration stay those of `from`.
//! * `σ_env`: the environmental corrections' residual varying within a session (the
//!   constant part is a vertical offset, aligned away); user-set (`tide_residual_m`,
//!   `barometer_residual_hpa`) since no sensor measures it.
//! * `k_b` (when `calibrate_sigma`): per slope class b (quintiles of |∇z|), the factor that
//!   makes the quantile q (`calibration_quantile`) of |Δ|/σ on stable ground that of a unit
//!   normal, `k_b = Q_q(|Δ|/σ) / Φ⁻¹((1 + q)/2)`. q = 0.5 is xDEM's NMAD calibration
//!   (`k_b = 1.4826 · median(|Δ|/σ)`, Hugonnet et al. 2022). Stable-ground Δ is heavier-tailed
//!   than a normal, so a σ calibrated at its median leaves ≈ 7 % rather than 5 % beyond 1.96σ;
//!   a quantile nearer the test's tail fixes that, but the higher q the more undetected real
//!   change in the calibration set inflates it (a contamination f moves Q_q to the noise's
//!   q/(1−f) quantile). The default q = 0.8 is the compromise measured on 20 seeds. Estimated
//!   on the cells not flagged as changed, so it is iterated with the significance test.

use crate::surfaces::{Cells, PairGrid};
use seachange_core::robust::{median, quantile as robust_quantile};
use seachange_grid::sounding_sigma::slope_of;

/// The relative terms of a pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeTerms {
    /// Relative horizontal 1-σ, m.
    pub horizontal_m: f64,
    /// Relative vertical 1-σ, m.
    pub vertical_m: f64,
    /// Environmental residual 1-σ per session, m.
    pub environment_m: f64,
}

/// Slope classes for the calibration: upper bounds of |∇z| (the last is +∞).
pub const SLOPE_CLASSES: usize = 5;

/// The error model of a pair, before calibration.
#[derive(Debug, Clone)]
pub struct ErrorModel {
    /// σ_Δ per cell without calibration (NaN where either map is empty), m.
    pub sigma_model_m: Vec<f32>,
    /// |∇z| of `from` per cell.
    pub slope: Vec<f32>,
    /// Upper bound of each slope class.
    pub class_upper: [f32; SLOPE_CLASSES],
    /// The per-cell part σ_f² + σ_t² (sounding and self-consistency), m².
    pub local_m2: Vec<f32>,
    /// ∇z of `from` (north, east components) per cell.
    pub gradient: (Vec<f32>, Vec<f32>),
    /// ∇z of `to` (north, east components) per cell: the slope a relative horizontal error
    /// of `to` against `from` acts on.
    pub gradient_to: (Vec<f32>, Vec<f32>),
    /// σ_h², m².
    pub horizontal_m2: f32,
    /// σ_v² + 2σ_env², common to every cell, m².
    pub common_m2: f32,
}

fn session_variance(cells: &Cells, looks: u32) -> Vec<f32> {
    let s_med = median(cells.std_m.iter().map(|&v| f64::from(v))) as f32;
    let c_med = median(cells.consistency_m.iter().map(|&v| f64::from(v))) as f32;
    let s_med = if s_med.is_finite() { s_med } else { 0.0 };
    let c_med = if c_med.is_finite() { c_med } else { 0.0 };
    (0..cells.elevation_m.len())
        .map(|i| {
            let s = Some(cells.std_m[i])
                .filter(|v| v.is_finite())
                .unwrap_or(s_med);
            let n = cells.count[i].max(1.0).min(looks as f32);
            let c = Some(cells.consistency_m[i])
                .filter(|v| v.is_finite())
                .unwrap_or(c_med);
            let v = std::f32::consts::FRAC_PI_2 * s * s / n + 0.25 * c * c;
            if cells.interpolated.get(i).copied().unwrap_or(false) {
                // A gap-filled cell: no soundings; at least its own fill σ² (crate::interpolated).
                let u = cells.fill_sigma_m.get(i).copied().unwrap_or(f32::NAN);
                if u.is_finite() { v.max(u * u) } else { v }
            } else {
                v
            }
        })
        .collect()
}

/// The uncalibrated σ_Δ of every cell of `pair`.
pub fn error_model(pair: &PairGrid, rel: &RelativeTerms, looks: u32) -> ErrorModel {
    let vf = session_variance(&pair.from, looks);
    let vt = session_variance(&pair.to, looks);
    let (gn, ge) = slope_of(&pair.spec, &pair.from.elevation_m);
    let slope: Vec<f32> = gn.iter().zip(&ge).map(|(a, b)| a.hypot(*b)).collect();
    let (tn, te) = slope_of(&pair.spec, &pair.to.elevation_m);
    let slope_to: Vec<f32> = tn.iter().zip(&te).map(|(a, b)| a.hypot(*b)).collect();
    let common = (rel.vertical_m.powi(2) + 2.0 * rel.environment_m.powi(2)) as f32;
    let h2 = rel.horizontal_m.powi(2) as f32;
    let sigma_model_m = (0..pair.spec.len())
        .map(|i| {
            if !(pair.from.elevation_m[i].is_finite() && pair.to.elevation_m[i].is_finite()) {
                return f32::NAN;
            }
            (vf[i] + vt[i] + h2 * slope_to[i] * slope_to[i] + common).sqrt()
        })
        .collect();
    let compared: Vec<f64> = slope
        .iter()
        .zip(&pair.from.elevation_m)
        .zip(&pair.to.elevation_m)
        .filter(|((_, a), b)| a.is_finite() && b.is_finite())
        .map(|((s, _), _)| f64::from(*s))
        .collect();
    let mut class_upper = [f32::INFINITY; SLOPE_CLASSES];
    for (k, u) in class_upper.iter_mut().enumerate().take(SLOPE_CLASSES - 1) {
        // A selection quantile: the same value as of the sorted slopes.
        *u = robust_quantile(
            compared.iter().copied(),
            (k + 1) as f64 / SLOPE_CLASSES as f64,
        ) as f32;
    }
    let local_m2 = vf.iter().zip(&vt).map(|(a, b)| a + b).collect();
    ErrorModel {
        sigma_model_m,
        slope,
        class_upper,
        local_m2,
        gradient: (gn, ge),
        gradient_to: (tn, te),
        horizontal_m2: h2,
        common_m2: common,
    }
}

impl ErrorModel {
    /// Slope class of cell `i`.
    pub fn class_of(&self, i: usize) -> usize {
        self.class_upper
            .iter()
            .position(|&u| self.slope[i] <= u)
            .unwrap_or(SLOPE_CLASSES - 1)
    }

    /// Calibration factors per slope class from the stable cells (`stable[i]`):
    /// Q_q(|Δ|/σ_model) / Φ⁻¹((1 + q)/2) with q = `quantile`; a class with fewer than
    /// `min_cells` stable cells takes the factor of all stable cells (1 when there are none).
    pub fn calibration(
        &self,
        change_m: &[f32],
        stable: &[bool],
        min_cells: usize,
        quantile: f64,
    ) -> [f64; SLOPE_CLASSES] {
        let z_q = crate::significance::z_threshold(quantile);
        let factor = |v: Vec<f64>| robust_quantile(v, quantile) / z_q;
        let mut per: Vec<Vec<f64>> = vec![Vec::new(); SLOPE_CLASSES];
        let mut all = Vec::new();
        for i in 0..change_m.len() {
            let (d, s) = (change_m[i], self.sigma_model_m[i]);
            if stable[i] && d.is_finite() && s.is_finite() && s > 0.0 {
                let z = f64::from((d / s).abs());
                per[self.class_of(i)].push(z);
                all.push(z);
            }
        }
        let global = if all.is_empty() { 1.0 } else { factor(all) };
        let mut k = [global; SLOPE_CLASSES];
        for (c, v) in per.into_iter().enumerate() {
            if v.len() >= min_cells {
                k[c] = factor(v);
            }
        }
        k.map(|v| if v.is_finite() && v > 0.0 { v } else { 1.0 })
    }

    /// σ_Δ with per-class factors `k`.
    pub fn calibrated(&self, k: &[f64; SLOPE_CLASSES]) -> Vec<f32> {
        (0..self.sigma_model_m.len())
            .map(|i| self.sigma_model_m[i] * k[self.class_of(i)] as f32)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::grid::GridSpec;

    fn flat_pair(n: usize, std: f32, count: f32) -> PairGrid {
        let spec = GridSpec::at_origin(n, n, 0.05);
        let cells = Cells {
            elevation_m: vec![-10.0; n * n],
            std_m: vec![std; n * n],
            count: vec![count; n * n],
            consistency_m: vec![f32::NAN; n * n],
            ..Cells::default()
        };
        PairGrid {
            spec,
            from: cells.clone(),
            to: cells,
        }
    }

    #[test]
    fn flat_ground_sigma_is_the_sounding_and_vertical_terms() {
        let p = flat_pair(20, 0.02, 9.0);
        let rel = RelativeTerms {
            horizontal_m: 1.0,
            vertical_m: 0.003,
            environment_m: 0.0,
        };
        let m = error_model(&p, &rel, 4);
        // Each session: (π/2)·0.02²/4; flat → no slope term.
        let want = (2.0 * std::f64::consts::FRAC_PI_2 * 0.0004 / 4.0 + 0.003f64.powi(2)).sqrt();
        assert!(
            (f64::from(m.sigma_model_m[50]) - want).abs() < 1e-6,
            "{}",
            m.sigma_model_m[50]
        );
    }

    #[test]
    fn the_slope_term_is_that_of_the_to_map() {
        // `from` flat; `to` dug into a ramp of slope 0.5 (a pit wall): a relative horizontal
        // error of `to` acts on its own slope, so σ has the slope term there although `from`
        // is flat.
        let n = 20;
        let mut p = flat_pair(n, 0.02, 9.0);
        for r in 0..n {
            for c in 0..n {
                p.to.elevation_m[r * n + c] = -10.0 - 0.5 * 0.05 * c as f32;
            }
        }
        let rel = RelativeTerms {
            horizontal_m: 0.01,
            vertical_m: 0.0,
            environment_m: 0.0,
        };
        let m = error_model(&p, &rel, 4);
        let local = 2.0 * std::f64::consts::FRAC_PI_2 * 0.0004 / 4.0;
        let want = (local + (0.01f64 * 0.5).powi(2)).sqrt();
        let got = f64::from(m.sigma_model_m[10 * n + 10]);
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        assert_eq!(m.slope[10 * n + 10], 0.0, "the slope classes stay `from`'s");
        assert!((m.gradient_to.1[10 * n + 10] + 0.5).abs() < 1e-5);
    }

    #[test]
    fn calibration_recovers_a_scale_error() {
        // Δ drawn as 3 × σ_model (deterministic normal quantiles): k ≈ 3.
        let p = flat_pair(40, 0.01, 4.0);
        let rel = RelativeTerms {
            horizontal_m: 0.0,
            vertical_m: 0.0,
            environment_m: 0.0,
        };
        let m = error_model(&p, &rel, 4);
        let n = m.sigma_model_m.len();
        let change: Vec<f32> = (0..n)
            .map(|i| {
                let q = seachange_core::robust::normal_quantile((i as f64 + 0.5) / n as f64);
                3.0 * q as f32 * m.sigma_model_m[i]
            })
            .collect();
        for q in [0.5, 0.95] {
            let k = m.calibration(&change, &vec![true; n], 100, q);
            assert!((k[0] - 3.0).abs() < 0.05, "q {q}: {k:?}");
        }
        // Heavy tails (Laplace Δ with unit NMAD): the median calibration gives ≈ 1, the 95 %
        // one a larger factor so 5 % of cells lie beyond 1.96σ.
        let laplace: Vec<f32> = (0..n)
            .map(|i| {
                let u = (i as f64 + 0.5) / n as f64 - 0.5;
                let x = -u.signum() * (1.0 - 2.0 * u.abs()).ln() / (2f64.ln() / 0.6745);
                x as f32 * m.sigma_model_m[i]
            })
            .collect();
        let (k50, k95) = (
            m.calibration(&laplace, &vec![true; n], 100, 0.5)[0],
            m.calibration(&laplace, &vec![true; n], 100, 0.95)[0],
        );
        assert!((k50 - 1.0).abs() < 0.02, "{k50}");
        let beyond = laplace
            .iter()
            .zip(&m.sigma_model_m)
            .filter(|(d, s)| (**d / (**s * k95 as f32)).abs() > 1.96)
            .count();
        let frac = beyond as f64 / n as f64;
        assert!(
            k95 > 1.2 && (frac - 0.05).abs() < 0.005,
            "k95 {k95}, beyond {frac}"
        );
    }
}
