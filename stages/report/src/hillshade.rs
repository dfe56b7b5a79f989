//! Hillshade (Horn 1981 gradients, Lambertian illumination).
//!
//! With elevation z (m, positive up) on a north-up raster of cell size h, Horn's 3×3 weights
//! give ∂z/∂x (east) and ∂z/∂y (north). The surface normal is n = (−z_x, −z_y, 1)/‖·‖ and
//! the sun direction s = (sin A cos E, cos A cos E, sin E) for azimuth A (clockwise from north)
//! and elevation E. Shade = max(0, n·s), in [0, 1]. Missing neighbours take the centre value.
//! A vertical exaggeration `z_factor` scales the gradients.

use crate::gridview::GridView;

/// Hillshade parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sun {
    /// Azimuth, degrees clockwise from north (315 = from the north-west, the cartographic norm).
    pub azimuth_deg: f64,
    /// Elevation above the horizon, degrees.
    pub altitude_deg: f64,
    /// Vertical exaggeration.
    pub z_factor: f64,
}

impl Default for Sun {
    fn default() -> Self {
        Sun {
            azimuth_deg: 315.0,
            altitude_deg: 45.0,
            z_factor: 1.0,
        }
    }
}

/// Shade per cell (row 0 north), NaN where the grid has no data.
pub fn hillshade(g: &GridView, sun: &Sun) -> Vec<f32> {
    let az = sun.azimuth_deg.to_radians();
    let alt = sun.altitude_deg.to_radians();
    let s = [az.sin() * alt.cos(), az.cos() * alt.cos(), alt.sin()];
    let h = g.cell_m.max(f64::MIN_POSITIVE);
    let mut out = vec![f32::NAN; g.rows * g.cols];
    for r in 0..g.rows {
        for c in 0..g.cols {
            let Some(z0) = g.get(r, c) else { continue };
            let z = |dr: isize, dc: isize| -> f64 {
                let rr = r as isize + dr;
                let cc = c as isize + dc;
                if rr < 0 || cc < 0 {
                    return z0 as f64;
                }
                g.get(rr as usize, cc as usize).unwrap_or(z0) as f64
            };
            // Row −1 is north. x east, y north.
            let zx = ((z(-1, 1) + 2.0 * z(0, 1) + z(1, 1))
                - (z(-1, -1) + 2.0 * z(0, -1) + z(1, -1)))
                / (8.0 * h);
            let zy = ((z(-1, -1) + 2.0 * z(-1, 0) + z(-1, 1))
                - (z(1, -1) + 2.0 * z(1, 0) + z(1, 1)))
                / (8.0 * h);
            let (zx, zy) = (zx * sun.z_factor, zy * sun.z_factor);
            let norm = (zx * zx + zy * zy + 1.0).sqrt();
            let d = (-zx * s[0] - zy * s[1] + s[2]) / norm;
            if let Some(o) = out.get_mut(r * g.cols + c) {
                *o = d.max(0.0) as f32;
            }
        }
    }
    out
}

/// Modulate a colour by a shade so that flat ground (shade = sin E) keeps its colour:
/// factor = 0.45 + 0.55·shade / sin E, clamped to [0.25, 1.25].
pub fn shade_colour(c: [u8; 3], shade: f32, sun: &Sun) -> [u8; 3] {
    if !shade.is_finite() {
        return c;
    }
    let flat = sun.altitude_deg.to_radians().sin().max(1e-3);
    let f = (0.45 + 0.55 * shade as f64 / flat).clamp(0.25, 1.25);
    c.map(|u| (u as f64 * f).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(a: f64, b: f64) -> GridView {
        // z = a·east + b·north on a 20 × 30 grid, 0.5 m cells.
        let (rows, cols, h) = (20, 30, 0.5);
        let north_m = 100.0;
        let west_m = 50.0;
        let mut values = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                let e = west_m + (c as f64 + 0.5) * h;
                let n = north_m - (r as f64 + 0.5) * h;
                values.push((a * e + b * n) as f32);
            }
        }
        GridView {
            cols,
            rows,
            west_m,
            north_m,
            cell_m: h,
            values,
        }
    }

    #[test]
    fn plane_has_the_analytic_constant_shade_inside() {
        let sun = Sun::default();
        for (a, b) in [(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4), (1.0, 1.0)] {
            let g = plane(a, b);
            let s = hillshade(&g, &sun);
            let az = sun.azimuth_deg.to_radians();
            let alt = sun.altitude_deg.to_radians();
            let want = ((-a * az.sin() * alt.cos() - b * az.cos() * alt.cos() + alt.sin())
                / (1.0 + a * a + b * b).sqrt())
            .max(0.0);
            for r in 1..g.rows - 1 {
                for c in 1..g.cols - 1 {
                    let v = s[r * g.cols + c] as f64;
                    assert!(
                        (v - want).abs() < 1e-4,
                        "a {a} b {b} ({r},{c}): {v} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn slope_facing_the_sun_is_brighter_and_nodata_stays_nodata() {
        let sun = Sun::default();
        // Sun from the north-west: ground rising to the south-east faces it (z = e − n... no:
        // normal points up-hill-away; ground descending toward the NW faces the NW sun).
        let facing = plane(0.3, -0.3); // rises to the east and to the south → faces north-west
        let away = plane(-0.3, 0.3);
        let sf = hillshade(&facing, &sun)[45];
        let sa = hillshade(&away, &sun)[45];
        assert!(sf > sa, "{sf} vs {sa}");
        let mut g = plane(0.0, 0.0);
        g.values[0] = f32::NAN;
        let s = hillshade(&g, &sun);
        assert!(s[0].is_nan());
        // Neighbours of a hole still see a flat plane.
        assert!((s[1] as f64 - 45f64.to_radians().sin()).abs() < 1e-6);
        // Flat ground keeps its colour.
        assert_eq!(shade_colour([100, 150, 200], s[1], &sun), [100, 150, 200]);
    }
}
