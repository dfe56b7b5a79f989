//! Areas and volumes of lowering and raising, with their uncertainty.
//!
//! A budget sums over two sets of cells of area a: L (lowering) and R (raising). *Raw*: L =
//! every compared cell with Δ < 0, R with Δ > 0 (GCD's unthresholded budget). *Thresholded*:
//! L = the significant lowering patches grown by `dilation` cells, R likewise (cells in both
//! go by the sign of Δ): the walls and rims of a pit or heap, where the change fades below
//! the detection limit, are part of it, and summing the signed Δ there lets their noise
//! cancel instead of cutting the volume at the threshold. With A = |S|·a:
//!
//! ```text
//! V_L    = −a · Σ_L Δ_i,   V_R = a · Σ_R Δ_i
//! E_ind² = (1 − φ) · a² · Σ_S σ_i²                    the per-cell (uncorrelated) part
//! E_cor  = √(φ · ρ̄(A, L)) · a · Σ_S σ_i                the spatially correlated part
//! E_sys  = σ_v · A                                    the vertical alignment, common to all
//! E      = √(E_ind² + E_cor² + E_sys²)
//! net    = V_R − V_L,  E_net = √(E_L² + E_R²)
//! ```
//!
//! φ = c₁/(c₀ + c₁) is the correlated share of the stable-ground variance and L its range
//! ([`variogram`](crate::variogram)); ρ̄ the mean correlation over a disk of area A. Summing
//! σ_i for the correlated part treats the patch's errors as sharing one correlated field;
//! σ_v is the relative vertical σ of the two maps (a constant offset is invisible to the
//! variogram, which differences cells).

use crate::variogram::{Variogram, mean_correlation};
use serde::Serialize;

/// Area and volume of one class of cells.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Part {
    /// Cells.
    pub cells: u64,
    /// Area, m².
    pub area_m2: f64,
    /// Volume (positive), m³.
    pub volume_m3: f64,
    /// 1-σ of the volume, m³.
    pub volume_sigma_m3: f64,
}

/// Lowering, raising and net of one selection.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Budget {
    /// Lowering (Δ < 0).
    pub lowering: Part,
    /// Raising (Δ > 0).
    pub raising: Part,
    /// Net volume raise − lower, m³.
    pub net_m3: f64,
    /// 1-σ of the net volume, m³.
    pub net_sigma_m3: f64,
}

#[derive(Default)]
struct Acc {
    n: u64,
    v: f64,
    s: f64,
    s2: f64,
}

impl Acc {
    fn part(&self, cell_area: f64, vg: &Variogram, sigma_v_m: f64) -> Part {
        let area = self.n as f64 * cell_area;
        let phi = vg.correlated_fraction();
        let rho = mean_correlation(area, vg.range_m);
        let e_ind2 = (1.0 - phi) * cell_area * cell_area * self.s2;
        let e_cor = (phi * rho).sqrt() * cell_area * self.s;
        let e_sys = sigma_v_m * area;
        Part {
            cells: self.n,
            area_m2: area,
            volume_m3: cell_area * self.v,
            volume_sigma_m3: (e_ind2 + e_cor * e_cor + e_sys * e_sys).sqrt(),
        }
    }
}

/// Which set a cell belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Member {
    /// Not counted.
    None,
    /// Lowering set.
    Lowering,
    /// Raising set.
    Raising,
}

/// The budget of the cells by `member(i)`; `sigma_v_m` is the systematic vertical σ.
pub fn budget(
    change_m: &[f32],
    sigma_m: &[f32],
    cell_m: f64,
    vg: &Variogram,
    sigma_v_m: f64,
    member: impl Fn(usize) -> Member,
) -> Budget {
    let (mut lo, mut hi) = (Acc::default(), Acc::default());
    for i in 0..change_m.len() {
        let (d, s) = (f64::from(change_m[i]), f64::from(sigma_m[i]));
        if !(d.is_finite() && s.is_finite()) {
            continue;
        }
        let (acc, v) = match member(i) {
            Member::None => continue,
            Member::Lowering => (&mut lo, -d),
            Member::Raising => (&mut hi, d),
        };
        acc.n += 1;
        acc.v += v;
        acc.s += s;
        acc.s2 += s * s;
    }
    let a = cell_m * cell_m;
    let (lowering, raising) = (lo.part(a, vg, sigma_v_m), hi.part(a, vg, sigma_v_m));
    Budget {
        lowering,
        raising,
        net_m3: raising.volume_m3 - lowering.volume_m3,
        net_sigma_m3: lowering.volume_sigma_m3.hypot(raising.volume_sigma_m3),
    }
}

/// Raw membership: by the sign of Δ.
pub fn by_sign(d: f32) -> Member {
    if d < 0.0 {
        Member::Lowering
    } else if d > 0.0 {
        Member::Raising
    } else {
        Member::None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_and_uncorrelated_sigma() {
        let vg = Variogram {
            nugget_m2: 1.0,
            correlated_m2: 0.0,
            range_m: 1.0,
            pairs: 1,
        };
        let change = [-0.1f32, -0.2, 0.3, f32::NAN, 0.0];
        let sigma = [0.01f32; 5];
        let raw = |i: usize| by_sign(change[i]);
        let b = budget(&change, &sigma, 0.5, &vg, 0.0, raw);
        assert_eq!(b.lowering.cells, 2);
        assert!((b.lowering.volume_m3 - 0.25 * 0.3).abs() < 1e-7);
        assert!((b.raising.volume_m3 - 0.25 * 0.3).abs() < 1e-7);
        assert!((b.lowering.volume_sigma_m3 - 0.25 * (2.0f64 * 1e-4).sqrt()).abs() < 1e-7);
        assert!(b.net_m3.abs() < 1e-7);
        // Fully correlated over a huge range: E = a Σσ.
        let vg = Variogram {
            nugget_m2: 0.0,
            correlated_m2: 1.0,
            range_m: 1e6,
            pairs: 1,
        };
        let b = budget(&change, &sigma, 0.5, &vg, 0.0, raw);
        assert!(
            (b.lowering.volume_sigma_m3 - 0.25 * 0.02).abs() < 1e-5,
            "{b:?}"
        );
        // A systematic vertical σ adds σ_v·A.
        let vg = Variogram {
            nugget_m2: 1.0,
            correlated_m2: 0.0,
            range_m: 1.0,
            pairs: 1,
        };
        let b = budget(&change, &sigma, 0.5, &vg, 0.1, raw);
        let want = (0.25f64.powi(2) * 2e-4 + (0.1 * 0.5f64).powi(2)).sqrt();
        assert!((b.lowering.volume_sigma_m3 - want).abs() < 1e-7);
    }
}
