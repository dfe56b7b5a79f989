//! Summary statistics of a grid (NaN cells ignored).

use seachange_core::grid::Grid;
use serde::{Deserialize, Serialize};

/// Median, RMS and 95th percentile of the finite cells of a grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridStats {
    /// Median of the finite cells (NaN when none).
    pub median: f64,
    /// Root mean square of the finite cells.
    pub rms: f64,
    /// 95th percentile (nearest rank) of the finite cells.
    pub p95: f64,
    /// Number of finite cells.
    pub cells: usize,
}

/// Statistics of the finite values of `grid`.
pub fn stats(grid: &Grid<f32>) -> GridStats {
    stats_of(&grid.data)
}

/// Statistics of the finite values of a slice.
pub fn stats_of(values: &[f32]) -> GridStats {
    let mut v: Vec<f64> = values
        .iter()
        .filter(|x| x.is_finite())
        .map(|&x| f64::from(x))
        .collect();
    let n = v.len();
    if n == 0 {
        return GridStats {
            median: f64::NAN,
            rms: f64::NAN,
            p95: f64::NAN,
            cells: 0,
        };
    }
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
    v.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    // Nearest rank: the smallest value with at least 95 % of the values at or below it.
    let rank = ((0.95 * n as f64).ceil() as usize).clamp(1, n);
    let p95 = v[rank - 1];
    GridStats {
        median,
        rms,
        p95,
        cells: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textbook_values() {
        let v: Vec<f32> = (1..=100).map(|i| i as f32).chain([f32::NAN]).collect();
        let s = stats_of(&v);
        assert_eq!(s.cells, 100);
        assert_eq!(s.median, 50.5);
        assert_eq!(s.p95, 95.0);
        let rms = ((1..=100).map(|i| (i * i) as f64).sum::<f64>() / 100.0).sqrt();
        assert!((s.rms - rms).abs() < 1e-9);
        assert!(stats_of(&[f32::NAN]).median.is_nan());
    }
}
