//! The 12-D vehicle state shared by the navigation filter and the graph solver.
//!
//! ```text
//! index  0      1     2     3     4      5        6   7   8   9     10    11
//! name   north  east  down  roll  pitch  heading  vn  ve  vd  roll' pitch' heading'
//! unit   m      m     m     rad   rad    rad      m/s (world NED)  rad/s (Euler rates)
//! ```
//!
//! Position is the body origin in the site NED frame; velocity is its world-frame rate ṗ;
//! attitude is ZYX Euler (see [`crate::frames`]); the last three are Euler-angle rates.
//! Heading is wrapped to (−π, π] wherever a difference of two states is formed.

use crate::frames::wrap_pi;

/// State dimension.
pub const DIM: usize = 12;
/// North position index.
pub const N: usize = 0;
/// East position index.
pub const E: usize = 1;
/// Down position index.
pub const D: usize = 2;
/// Roll index.
pub const ROLL: usize = 3;
/// Pitch index.
pub const PITCH: usize = 4;
/// Heading index.
pub const HEADING: usize = 5;
/// North velocity index.
pub const VN: usize = 6;
/// East velocity index.
pub const VE: usize = 7;
/// Down velocity index.
pub const VD: usize = 8;
/// Roll rate index.
pub const ROLL_RATE: usize = 9;
/// Pitch rate index.
pub const PITCH_RATE: usize = 10;
/// Heading rate index.
pub const HEADING_RATE: usize = 11;

/// Names of the state components, in index order (for tables and CSV headers).
pub const NAMES: [&str; DIM] = [
    "north_m",
    "east_m",
    "down_m",
    "roll_rad",
    "pitch_rad",
    "heading_rad",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "roll_rate_radps",
    "pitch_rate_radps",
    "heading_rate_radps",
];

/// Indices whose differences must be wrapped to (−π, π].
pub const ANGLES: [usize; 3] = [ROLL, PITCH, HEADING];

/// `a − b` with angle components wrapped.
pub fn difference(a: &[f64; DIM], b: &[f64; DIM]) -> [f64; DIM] {
    let mut d = [0.0; DIM];
    for i in 0..DIM {
        d[i] = a[i] - b[i];
    }
    for &i in &ANGLES {
        d[i] = wrap_pi(d[i]);
    }
    d
}

/// Wrap the angle components of a state in place.
pub fn normalize(x: &mut [f64; DIM]) {
    for &i in &ANGLES {
        x[i] = wrap_pi(x[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn difference_wraps_heading() {
        let mut a = [0.0; DIM];
        let mut b = [0.0; DIM];
        a[HEADING] = 3.1;
        b[HEADING] = -3.1;
        let d = difference(&a, &b);
        assert!((d[HEADING] - (6.2 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
    }
}
