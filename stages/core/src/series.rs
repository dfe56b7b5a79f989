//! Time-series lookup and interpolation over sorted `time_s` arrays.

use crate::frames::wrap_pi;

/// Index `i` such that `times[i] <= t < times[i + 1]`, or `None` outside `[first, last]`.
/// `t == last` returns the second-to-last index so that interpolation uses the last segment.
pub fn bracket(times: &[f64], t: f64) -> Option<usize> {
    let n = times.len();
    if n < 2 || !(t >= times[0] && t <= times[n - 1]) {
        return None;
    }
    let i = times.partition_point(|&x| x <= t);
    Some(i.saturating_sub(1).min(n - 2))
}

/// Linear interpolation of `values` at `t`; `None` outside the time span.
pub fn interp_linear(times: &[f64], values: &[f64], t: f64) -> Option<f64> {
    if times.len() == 1 && times[0] == t {
        return values.first().copied();
    }
    let i = bracket(times, t)?;
    let (t0, t1) = (times[i], times[i + 1]);
    let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(values[i] + s * (values[i + 1] - values[i]))
}

/// Linear interpolation clamped to the end values outside the span (for slowly varying
/// environment series such as tide or barometric pressure). `None` only when empty.
pub fn interp_clamped(times: &[f64], values: &[f64], t: f64) -> Option<f64> {
    let n = times.len().min(values.len());
    if n == 0 {
        return None;
    }
    if t <= times[0] {
        return Some(values[0]);
    }
    if t >= times[n - 1] {
        return Some(values[n - 1]);
    }
    interp_linear(&times[..n], &values[..n], t)
}

/// Interpolation of an angle in radians along the shortest arc; `None` outside the span.
pub fn interp_angle(times: &[f64], values_rad: &[f64], t: f64) -> Option<f64> {
    let i = bracket(times, t)?;
    let (t0, t1) = (times[i], times[i + 1]);
    let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    let d = wrap_pi(values_rad[i + 1] - values_rad[i]);
    Some(wrap_pi(values_rad[i] + s * d))
}

/// True when `times` is non-decreasing and finite.
pub fn is_sorted_finite(times: &[f64]) -> bool {
    times.iter().all(|t| t.is_finite()) && times.windows(2).all(|w| w[0] <= w[1])
}

/// Gaps longer than `max_gap_s`: list of (start time, gap length).
pub fn gaps(times: &[f64], max_gap_s: f64) -> Vec<(f64, f64)> {
    times
        .windows(2)
        .filter(|w| w[1] - w[0] > max_gap_s)
        .map(|w| (w[0], w[1] - w[0]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_and_bounds() {
        let t = [0.0, 1.0, 3.0];
        let v = [0.0, 10.0, 30.0];
        assert_eq!(interp_linear(&t, &v, 2.0), Some(20.0));
        assert_eq!(interp_linear(&t, &v, 3.0), Some(30.0));
        assert_eq!(interp_linear(&t, &v, 3.5), None);
        assert_eq!(interp_clamped(&t, &v, 5.0), Some(30.0));
        assert_eq!(interp_clamped(&t, &v, -1.0), Some(0.0));
    }

    #[test]
    fn angle_shortest_arc() {
        let t = [0.0, 1.0];
        let v = [179f64.to_radians(), -179f64.to_radians()];
        let m = interp_angle(&t, &v, 0.5).unwrap();
        assert!((m.abs() - std::f64::consts::PI).abs() < 1e-9);
    }

    #[test]
    fn gap_listing() {
        assert_eq!(gaps(&[0.0, 1.0, 5.0, 6.0], 2.0), vec![(1.0, 4.0)]);
    }
}
