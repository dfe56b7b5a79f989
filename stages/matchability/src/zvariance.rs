//! Detrended z-variance: the variance of the heights about their least-squares plane.

use nalgebra::{Matrix3, Vector3};

/// A plane `z = z0 + g_x·x + g_y·y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Height at the origin, m.
    pub z0_m: f64,
    /// ∂z/∂x.
    pub dz_dx: f64,
    /// ∂z/∂y.
    pub dz_dy: f64,
}

impl Plane {
    /// Height at (x, y), m.
    pub fn at(&self, x: f64, y: f64) -> f64 {
        self.z0_m + self.dz_dx * x + self.dz_dy * y
    }
}

/// The least-squares plane through `points` (`[x, y, z]`); `None` for fewer than 3 points or
/// collinear ones. Coordinates are centred before the solve.
pub fn fit_plane(points: &[[f64; 3]]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold([0.0; 3], |m, p| {
        [m[0] + p[0] / n, m[1] + p[1] / n, m[2] + p[2] / n]
    });
    let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
    for p in points {
        let v = Vector3::new(1.0, p[0] - mean[0], p[1] - mean[1]);
        a += v * v.transpose();
        b += v * (p[2] - mean[2]);
    }
    let s = a.cholesky()?.solve(&b);
    let (gx, gy) = (s[1], s[2]);
    Some(Plane {
        z0_m: mean[2] + s[0] - gx * mean[0] - gy * mean[1],
        dz_dx: gx,
        dz_dy: gy,
    })
}

/// Population variance of `points`' heights about `plane`, m².
pub fn detrended_variance_m2(points: &[[f64; 3]], plane: &Plane) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    let s: f64 = points
        .iter()
        .map(|p| (p[2] - plane.at(p[0], p[1])).powi(2))
        .sum();
    s / points.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_is_recovered_and_leaves_the_wave() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = (i as f64 * 0.1 + 3.0, j as f64 * 0.1 - 1.0);
                pts.push([x, y, 100.0 + 0.2 * x - 0.1 * y]);
            }
        }
        let p = fit_plane(&pts).unwrap();
        assert!((p.dz_dx - 0.2).abs() < 1e-9 && (p.dz_dy + 0.1).abs() < 1e-9);
        assert!((p.at(1.0, 1.0) - 100.1).abs() < 1e-9);
        assert!(detrended_variance_m2(&pts, &p) < 1e-18);
        // A ±a square wave on the plane has variance a².
        let wave: Vec<[f64; 3]> = pts
            .iter()
            .enumerate()
            .map(|(k, q)| [q[0], q[1], q[2] + if k % 2 == 0 { 0.01 } else { -0.01 }])
            .collect();
        let v = detrended_variance_m2(&wave, &fit_plane(&wave).unwrap());
        assert!((v - 1e-4).abs() < 2e-6, "{v}");
        assert!(fit_plane(&pts[..2]).is_none());
        let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 0.0, 1.0]).collect();
        assert!(fit_plane(&line).is_none());
    }
}
