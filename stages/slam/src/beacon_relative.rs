//! An LBL beacon's position **relative to the session's own map**.
//!
//! A beacon's marginal from the session's solve is dominated by what the session's map as a
//! whole does not know — its USBL bias, the beacon's given position (metres) — and says little
//! about how well the ranges tie the beacon to the map. Sessions that ranged the same beacon
//! are tied to each other through that second quantity: the beacon position conditioned on
//! the solved track,
//!
//! `Σ_rel = (Σᵢ wᵢ uᵢ uᵢᵀ / σᵢ²)⁻¹`
//!
//! over the ranges `i` used, with `uᵢ` the unit vector from the transducer to the beacon at the
//! solution, `σᵢ` the range factor's σ (range noise and the DR growth since the submap origin)
//! and `wᵢ = 0` for ranges beyond [`RANGE_GATE_SIGMA`] of their residual (what the solve's
//! robust kernel set aside). A direction the ranges do not observe (all ranges from one
//! side, in one plane) makes the information singular: the covariance is then `None`.

use nalgebra::{Matrix3, Vector3};
use seachange_survey::georef::BodyPose;

/// Ranges whose residual at the solution exceeds this many σ are left out, σ.
pub const RANGE_GATE_SIGMA: f64 = 3.0;
/// Smallest eigenvalue of the range information (relative to its largest) for a usable
/// covariance.
const MIN_EIGEN_RATIO: f64 = 1e-9;

/// One range as the solve used it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeUse {
    /// Index of the beacon.
    pub beacon: usize,
    /// Submap whose origin state carries the transducer.
    pub submap: usize,
    /// Transducer position in the frame of the submap's origin, m.
    pub lever_origin_m: [f64; 3],
    /// Measured range, m.
    pub range_m: f64,
    /// The range factor's 1-σ, m.
    pub sigma_m: f64,
}

/// `Σ_rel` of `beacon` at `position_ned_m` from the ranges that name it, given the solved
/// origin states; `None` without an observed 3-D position.
pub fn relative_covariance(
    beacon: usize,
    position_ned_m: [f64; 3],
    ranges: &[RangeUse],
    states: &[[f64; 12]],
) -> Option<Matrix3<f64>> {
    let b = Vector3::from(position_ned_m);
    let mut info = Matrix3::zeros();
    for r in ranges.iter().filter(|r| r.beacon == beacon) {
        let Some(x) = states.get(r.submap) else {
            continue;
        };
        let o = BodyPose::from_state(x);
        let q = o.position + o.rotation * Vector3::from(r.lever_origin_m);
        let d = b - q;
        let n = d.norm();
        if !(n > 1e-9 && r.sigma_m > 0.0) || ((n - r.range_m) / r.sigma_m).abs() > RANGE_GATE_SIGMA
        {
            continue;
        }
        let u = d / n;
        info += u * u.transpose() / (r.sigma_m * r.sigma_m);
    }
    let eig = info.symmetric_eigenvalues();
    let (lo, hi) = (eig.min(), eig.max());
    if !(hi > 0.0 && lo > MIN_EIGEN_RATIO * hi) {
        return None;
    }
    info.try_inverse()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level_state(n: f64, e: f64, d: f64) -> [f64; 12] {
        let mut x = [0.0; 12];
        x[0] = n;
        x[1] = e;
        x[2] = d;
        x
    }

    #[test]
    fn ranges_from_all_around_give_the_textbook_covariance() {
        // Four transducer positions at the corners of a square 10 m above the beacon and the
        // beacon's own distances: Σ = (Σ u uᵀ/σ²)⁻¹, checked against the closed form.
        let beacon = [0.0, 0.0, 50.0];
        let states: Vec<[f64; 12]> = [(10.0, 0.0), (0.0, 10.0), (-10.0, 0.0), (0.0, -10.0)]
            .iter()
            .map(|&(n, e)| level_state(n, e, 40.0))
            .collect();
        let ranges: Vec<RangeUse> = (0..4)
            .map(|k| RangeUse {
                beacon: 0,
                submap: k,
                lever_origin_m: [0.0; 3],
                range_m: 200f64.sqrt(),
                sigma_m: 0.1,
            })
            .collect();
        let cov = relative_covariance(0, beacon, &ranges, &states).unwrap();
        // u = (±1, 0, 1)/√2 etc.: info_nn = info_ee = 2·½/σ², info_dd = 4·½/σ².
        let s2 = 0.01;
        assert!((cov[(0, 0)] - s2).abs() < 1e-12, "{cov}");
        assert!((cov[(1, 1)] - s2).abs() < 1e-12);
        assert!((cov[(2, 2)] - s2 / 2.0).abs() < 1e-12);
        assert!(cov[(0, 1)].abs() < 1e-12);
    }

    #[test]
    fn outliers_are_left_out_and_one_line_of_sight_is_unobserved() {
        let beacon = [0.0, 0.0, 50.0];
        let states = vec![level_state(10.0, 0.0, 50.0), level_state(0.0, 10.0, 50.0)];
        let mut ranges = vec![
            RangeUse {
                beacon: 0,
                submap: 0,
                lever_origin_m: [0.0; 3],
                range_m: 10.0,
                sigma_m: 0.1,
            },
            RangeUse {
                beacon: 0,
                submap: 1,
                lever_origin_m: [0.0; 3],
                range_m: 10.0,
                sigma_m: 0.1,
            },
        ];
        // Two horizontal lines of sight: depth is not observed.
        assert!(relative_covariance(0, beacon, &ranges, &states).is_none());
        // A third range from above, and a gross outlier that must not count.
        let mut states = states;
        states.push(level_state(0.0, 0.0, 40.0));
        ranges.push(RangeUse {
            beacon: 0,
            submap: 2,
            lever_origin_m: [0.0; 3],
            range_m: 10.0,
            sigma_m: 0.1,
        });
        let clean = relative_covariance(0, beacon, &ranges, &states).unwrap();
        ranges.push(RangeUse {
            range_m: 14.0,
            ..ranges[0]
        });
        let with_outlier = relative_covariance(0, beacon, &ranges, &states).unwrap();
        assert_eq!(clean, with_outlier);
        assert!((clean[(2, 2)] - 0.01).abs() < 1e-12);
        // Another beacon's ranges do not count.
        assert!(relative_covariance(1, beacon, &ranges, &states).is_none());
    }
}
