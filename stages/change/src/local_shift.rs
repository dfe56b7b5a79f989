//! Local horizontal co-registration: the residual relative navigation error between two maps
//! after their rigid alignment (or the merge) shifts every steep edge a little, and a shifted
//! edge reads as a coherent band of change (raising on one flank, lowering on the other) that
//! the coherence filter confirms. On the demo's pre-vs-pre pair the steepest slope quintile
//! holds 4–17 × the false change of the flattest.
//!
//! For blocks of side b (`local_shift_block_m`) a horizontal shift s = (s_n, s_e) is fitted to
//! the cells not flagged as changed, by ridge-regularised weighted least squares on
//! `Δ_i ≈ s · ∇z_i` (∇z of `from`, w_i = 1/σ_i²):
//!
//! ```text
//! s = (Σ w_i ∇z_i ∇z_iᵀ + I/σ_p²)⁻¹ Σ w_i ∇z_i Δ_i,      |s| capped at 3 σ_p
//! ```
//!
//! with the prior σ_p = `local_shift_sigma_m`, so a block without relief keeps s = 0. The
//! shifts are interpolated bilinearly between block centres and `s(x) · ∇z(x)` is subtracted
//! from Δ. No vertical term is fitted, so a broad scour or deposit is not absorbed: on textured
//! ground ∇z changes sign within a block and a uniform Δ does not project on it; on the
//! regional slope (≈ 1 %) the cap limits what a shift can explain to 3σ_p · 1 %. A removed
//! object (Δ of one sign on both flanks, whose gradients have opposite signs) is not explained
//! by a shift either, and its cells are flagged and left out of the fit.

use seachange_core::grid::GridSpec;

/// Fewest cells a block needs for its own shift.
pub const MIN_BLOCK_CELLS: usize = 50;

/// The fitted shift field.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalShift {
    /// Block side, cells.
    pub block_cells: usize,
    /// Shift (north, east) per block, row-major over the block lattice, m.
    pub shift_m: Vec<[f64; 2]>,
    /// Block lattice rows and columns.
    pub blocks: (usize, usize),
}

/// What the fit reads.
#[derive(Debug, Clone, Copy)]
pub struct FitInputs<'a> {
    /// Δ, m.
    pub change: &'a [f32],
    /// σ_Δ, m.
    pub sigma: &'a [f32],
    /// ∇z of `from` (north, east).
    pub gradient: (&'a [f32], &'a [f32]),
    /// Cells the fit may use (not flagged as changed).
    pub usable: &'a [bool],
    /// The lattice.
    pub spec: &'a GridSpec,
}

/// Fit one shift per block of side `block_cells` with prior σ `prior_m`.
pub fn fit_local_shift(x: &FitInputs<'_>, block_cells: usize, prior_m: f64) -> LocalShift {
    let b = block_cells.max(1);
    let (rows, cols) = (x.spec.rows, x.spec.cols);
    let (br, bc) = (rows.div_ceil(b), cols.div_ceil(b));
    let mut acc = vec![([0.0f64; 3], [0.0f64; 2], 0usize); br * bc];
    for r in 0..rows {
        for c in 0..cols {
            let i = r * cols + c;
            let (d, s) = (f64::from(x.change[i]), f64::from(x.sigma[i]));
            let (gn, ge) = (f64::from(x.gradient.0[i]), f64::from(x.gradient.1[i]));
            if !(x.usable[i] && d.is_finite() && s > 0.0 && gn.is_finite() && ge.is_finite()) {
                continue;
            }
            let w = 1.0 / (s * s);
            let a = &mut acc[(r / b) * bc + c / b];
            a.0[0] += w * gn * gn;
            a.0[1] += w * gn * ge;
            a.0[2] += w * ge * ge;
            a.1[0] += w * gn * d;
            a.1[1] += w * ge * d;
            a.2 += 1;
        }
    }
    let ridge = 1.0 / (prior_m * prior_m).max(1e-12);
    let cap = 3.0 * prior_m;
    let shift_m = acc
        .iter()
        .map(|(m, v, n)| {
            if *n < MIN_BLOCK_CELLS {
                return [0.0, 0.0];
            }
            let (a, bb, d) = (m[0] + ridge, m[1], m[2] + ridge);
            let det = a * d - bb * bb;
            if det <= 0.0 {
                return [0.0, 0.0];
            }
            let s = [(d * v[0] - bb * v[1]) / det, (a * v[1] - bb * v[0]) / det];
            let len = s[0].hypot(s[1]);
            if len > cap {
                [s[0] * cap / len, s[1] * cap / len]
            } else {
                s
            }
        })
        .collect();
    LocalShift {
        block_cells: b,
        shift_m,
        blocks: (br, bc),
    }
}

impl LocalShift {
    /// The shift at cell (r, c): bilinear between block centres (constant beyond the outer
    /// centres).
    pub fn at(&self, r: usize, c: usize) -> [f64; 2] {
        let (br, bc) = self.blocks;
        if br == 0 || bc == 0 {
            return [0.0, 0.0];
        }
        let b = self.block_cells as f64;
        let coord = |i: usize, n: usize| {
            let u = ((i as f64 + 0.5) / b - 0.5).clamp(0.0, (n - 1) as f64);
            let k = (u.floor() as usize).min(n.saturating_sub(2));
            (k, (u - k as f64).clamp(0.0, 1.0))
        };
        let ((r0, fr), (c0, fc)) = (coord(r, br), coord(c, bc));
        let get = |rr: usize, cc: usize| self.shift_m[rr.min(br - 1) * bc + cc.min(bc - 1)];
        let (a, bq, cq, d) = (
            get(r0, c0),
            get(r0, c0 + 1),
            get(r0 + 1, c0),
            get(r0 + 1, c0 + 1),
        );
        let mix = |k: usize| {
            (1.0 - fr) * ((1.0 - fc) * a[k] + fc * bq[k]) + fr * ((1.0 - fc) * cq[k] + fc * d[k])
        };
        [mix(0), mix(1)]
    }

    /// Δ with the fitted shifts' effect `s · ∇z` removed.
    pub fn corrected(&self, change: &[f32], gradient: (&[f32], &[f32]), cols: usize) -> Vec<f32> {
        (0..change.len())
            .map(|i| {
                let (gn, ge) = (gradient.0[i], gradient.1[i]);
                if !(change[i].is_finite() && gn.is_finite() && ge.is_finite()) {
                    return change[i];
                }
                let s = self.at(i / cols, i % cols);
                change[i] - (s[0] * f64::from(gn) + s[1] * f64::from(ge)) as f32
            })
            .collect()
    }

    /// Median |s| over the blocks that have one, m.
    pub fn median_shift_m(&self) -> f64 {
        seachange_core::robust::median(
            self.shift_m
                .iter()
                .map(|s| s[0].hypot(s[1]))
                .filter(|v| *v > 0.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_shift_of_rough_ground_is_recovered_and_a_flat_scour_is_kept() {
        let n = 120;
        let spec = GridSpec::at_origin(n, n, 0.05);
        // Rough ground: gradients of both signs; Δ = s·∇z with s = (1.5, −1.0) cm, plus a
        // 3 cm scour where the ground is flat-textured (its Δ does not project on ∇z).
        let gn: Vec<f32> = (0..n * n).map(|i| ((i % 7) as f32 - 3.0) * 0.1).collect();
        let ge: Vec<f32> = (0..n * n)
            .map(|i| ((i / 5 % 5) as f32 - 2.0) * 0.1)
            .collect();
        let s = [0.015, -0.010];
        let scour = |i: usize| (45..75).contains(&(i / n)) && (45..75).contains(&(i % n));
        let change: Vec<f32> = (0..n * n)
            .map(|i| {
                let d = (s[0] * f64::from(gn[i]) + s[1] * f64::from(ge[i])) as f32;
                d - if scour(i) { 0.03 } else { 0.0 }
            })
            .collect();
        let sigma = vec![0.01f32; n * n];
        let usable: Vec<bool> = (0..n * n).map(|i| !scour(i)).collect();
        let f = fit_local_shift(
            &FitInputs {
                change: &change,
                sigma: &sigma,
                gradient: (&gn, &ge),
                usable: &usable,
                spec: &spec,
            },
            40,
            0.02,
        );
        for b in &f.shift_m {
            assert!(
                (b[0] - s[0]).abs() < 1e-3 && (b[1] - s[1]).abs() < 1e-3,
                "{b:?}"
            );
        }
        let c = f.corrected(&change, (&gn, &ge), n);
        for (i, v) in c.iter().enumerate() {
            let want = if scour(i) { -0.03 } else { 0.0 };
            assert!((v - want).abs() < 2e-4, "{i}: {v}");
        }
    }

    #[test]
    fn flat_ground_keeps_a_zero_shift() {
        let n = 60;
        let spec = GridSpec::at_origin(n, n, 0.05);
        let zero = vec![0.0f32; n * n];
        let change = vec![-0.02f32; n * n];
        let f = fit_local_shift(
            &FitInputs {
                change: &change,
                sigma: &vec![0.01; n * n],
                gradient: (&zero, &zero),
                usable: &vec![true; n * n],
                spec: &spec,
            },
            20,
            0.02,
        );
        assert!(f.shift_m.iter().all(|s| s == &[0.0, 0.0]));
        assert_eq!(f.corrected(&change, (&zero, &zero), n), change);
    }
}
