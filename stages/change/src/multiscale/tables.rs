//! The block tests' tables: the error model's inverse-variance-weighted sums over the lattice
//! ([`Sums`], independent of the variogram) and, under one variogram, a block's weighted mean
//! and σ ([`Tables::block`]; the formulas are in the parent module's documentation).

use crate::sigma::ErrorModel;
use crate::variogram::{Variogram, mean_correlation};
use seachange_core::grid::GridSpec;
use seachange_core::summed_area::SummedAreas;

/// The error model's pieces for one pair, with the cells' calibration factors applied, as
/// inverse-variance-weighted sums. They do not depend on the variogram, so the two block-test
/// passes of a method share them ([`super::multiscale_with`]).
#[derive(Debug, Clone)]
pub struct Sums {
    pub(super) rows: usize,
    pub(super) cols: usize,
    /// Interleaved tables, channels [`VALID`], [`W`], [`W_DELTA`], [`SQRT_W`], [`W_K2`],
    /// [`W_GN`], [`W_GE`]: 1 per usable cell, w, w·Δ, √w, w·k², w·∂z/∂n, w·∂z/∂e of `to`.
    pub(super) tables: SummedAreas<CHANNELS>,
    pub(super) cell_m: f64,
    pub(super) horizontal_m2: f64,
    pub(super) common_m2: f64,
}

/// [`Sums`] with the variogram's correlated fraction and range.
pub(super) struct Tables<'a> {
    pub(super) sums: &'a Sums,
    pub(super) rows: usize,
    pub(super) cols: usize,
    pub(super) phi: f64,
    pub(super) range_m: f64,
    pub(super) cell_area_m2: f64,
}

/// A block's statistics.
#[derive(Debug, Clone, Copy)]
pub(super) struct Block {
    pub(super) n: f64,
    pub(super) mean: f64,
    pub(super) sigma: f64,
}

/// Channels of [`Sums::tables`].
const CHANNELS: usize = 7;
const VALID: usize = 0;
const W: usize = 1;
const W_DELTA: usize = 2;
const SQRT_W: usize = 3;
const W_K2: usize = 4;
const W_GN: usize = 5;
const W_GE: usize = 6;

/// Smallest per-cell variance a weight is computed from, m² (1 mm²).
const MIN_LOCAL_M2: f64 = 1e-6;

impl Sums {
    /// The sums of `change` under `model` with the slope-class factors `k` on `spec`.
    pub fn new(change: &[f32], model: &ErrorModel, k: &[f64], spec: &GridSpec) -> Self {
        let (rows, cols) = (spec.rows, spec.cols);
        let ok = |i: usize| change[i].is_finite() && model.sigma_model_m[i].is_finite();
        // k_i² and w_i once per cell; six tables read them.
        let kk: Vec<f64> = (0..change.len())
            .map(|i| k[model.class_of(i)].powi(2))
            .collect();
        let w: Vec<f64> = (0..change.len())
            .map(|i| {
                if ok(i) {
                    1.0 / (kk[i] * f64::from(model.local_m2[i])).max(MIN_LOCAL_M2)
                } else {
                    0.0
                }
            })
            .collect();
        let tables = SummedAreas::new(rows, cols, |i| {
            let mut v = [0.0; CHANNELS];
            v[VALID] = f64::from(u8::from(ok(i)));
            v[W] = w[i];
            v[W_DELTA] = w[i] * f64::from(change[i]);
            v[SQRT_W] = w[i].sqrt();
            v[W_K2] = w[i] * kk[i];
            v[W_GN] = w[i] * f64::from(model.gradient_to.0[i]);
            v[W_GE] = w[i] * f64::from(model.gradient_to.1[i]);
            v
        });
        Sums {
            rows,
            cols,
            tables,
            cell_m: spec.cell_m,
            horizontal_m2: f64::from(model.horizontal_m2),
            common_m2: f64::from(model.common_m2),
        }
    }
}

impl<'a> Tables<'a> {
    pub(super) fn of(sums: &'a Sums, vg: &Variogram) -> Self {
        Tables {
            sums,
            rows: sums.rows,
            cols: sums.cols,
            phi: vg.correlated_fraction(),
            range_m: vg.range_m,
            cell_area_m2: sums.cell_m * sums.cell_m,
        }
    }

    /// Statistics of rows r0..r1, columns c0..c1, with ρ̄ precomputed for the block size:
    /// the inverse-variance-weighted mean and its σ (W = Σw, w = 1/(k²σ_local²); the
    /// correlated share uses the weighted mean σ_local, Σ√w / W).
    pub(super) fn block(&self, r: [usize; 2], c: [usize; 2], rho: f64) -> Option<Block> {
        let sum = self.sums.tables.sum(r[0], c[0], r[1], c[1]);
        let (n, w) = (sum[VALID], sum[W]);
        if n < 0.5 || w <= 0.0 {
            return None;
        }
        let s = |k: usize| sum[k] / w;
        let (gn, ge) = (s(W_GN), s(W_GE));
        let mean_sigma = s(SQRT_W);
        let var = (1.0 - self.phi) / w
            + self.phi * rho * mean_sigma * mean_sigma
            + s(W_K2) * (self.sums.horizontal_m2 * (gn * gn + ge * ge) + self.sums.common_m2);
        Some(Block {
            n,
            mean: s(W_DELTA),
            sigma: var.max(0.0).sqrt(),
        })
    }

    pub(super) fn rho(&self, w: usize) -> f64 {
        mean_correlation((w * w) as f64 * self.cell_area_m2, self.range_m)
    }

    /// Rows (or columns) of the window of side `m` centred on `i` of `len`.
    pub(super) fn centred(i: usize, m: usize, len: usize) -> [usize; 2] {
        let lo = i.saturating_sub(m / 2);
        [lo, (lo + m).min(len)]
    }

    /// The lattice of blocks of side `w`: `(rows, cols)` ranges.
    pub(super) fn lattice(&self, w: usize) -> Vec<([usize; 2], [usize; 2])> {
        let stride = (w / 2).max(1);
        let starts = |len: usize| (0..len).step_by(stride).map(move |s| [s, (s + w).min(len)]);
        starts(self.rows)
            .flat_map(|r| starts(self.cols).map(move |c| (r, c)))
            .collect()
    }
}
