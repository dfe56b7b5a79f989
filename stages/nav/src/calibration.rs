//! Consistency of a navigation solution against truth: the horizontal normalised estimation
//! error squared (NEES) `εᵀ P⁻¹ ε` with `ε` the north/east error and `P` its 2 × 2 covariance
//! block. For a calibrated Gaussian estimate it is χ²₂-distributed with mean 2.
//!
//! A session's error is dominated by one georeferencing offset (constant over the dive), so a
//! session's *time-averaged* NEES is close to a single χ²₂ draw (exponential with mean 2:
//! 5 % of calibrated sessions exceed 6). Calibration is therefore judged over many independent
//! sessions (`examples/nees_monte_carlo.rs`), where the mean has a standard error ≈ 2/√K.

use crate::filter::NavSolution;
use nalgebra::{Matrix2, Vector2};

/// Time-averaged horizontal NEES and horizontal RMS error (m) of `sol` against `truth_ne`
/// (north, east at a time; `None` where truth is unknown). `None` when no sample has truth or
/// a covariance block is singular.
pub fn horizontal_nees(
    sol: &NavSolution,
    truth_ne: impl Fn(f64) -> Option<[f64; 2]>,
) -> Option<(f64, f64)> {
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0usize);
    for ((t, x), p) in sol.time_s.iter().zip(&sol.state).zip(&sol.covariance) {
        let Some(tr) = truth_ne(*t) else {
            continue;
        };
        let e = Vector2::new(x[0] - tr[0], x[1] - tr[1]);
        let inv = Matrix2::new(p[(0, 0)], p[(0, 1)], p[(1, 0)], p[(1, 1)]).try_inverse()?;
        sum += (e.transpose() * inv * e)[(0, 0)];
        sq += e.norm_squared();
        n += 1;
    }
    (n > 0).then(|| (sum / n as f64, (sq / n as f64).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::NavStats;
    use crate::model::Mat12;
    use crate::params::Mode;

    #[test]
    fn nees_of_a_known_error() {
        let mut p = Mat12::identity();
        p[(0, 0)] = 4.0; // σ_north 2 m, σ_east 1 m
        let sol = NavSolution {
            mode: Mode::Dr,
            time_s: vec![0.0, 1.0],
            state: vec![[0.0; 12]; 2],
            covariance: vec![p; 2],
            stats: NavStats::default(),
            depth: Default::default(),
            warnings: Vec::new(),
        };
        // error (2, 1): 2²/4 + 1²/1 = 2
        let (nees, rms) = horizontal_nees(&sol, |_| Some([-2.0, -1.0])).unwrap();
        assert!((nees - 2.0).abs() < 1e-12 && (rms - 5f64.sqrt()).abs() < 1e-12);
        assert!(horizontal_nees(&sol, |_| None).is_none());
    }
}
