//! Rugosity: surface area over planar area. Each observed cell contributes the area factor
//! `√(1 + |∇z|²)` of its bilinear gradient; the planar area is that of the window's
//! least-squares plane over the same cells, so a uniform slope has rugosity 1:
//! `R = mean √(1 + |∇z|²) / √(1 + |∇z_plane|²)`.

use crate::gradients::CellSample;
use crate::zvariance::Plane;

/// Rugosity of the samples against `plane` (NaN without samples).
pub fn rugosity(samples: &[CellSample], plane: &Plane) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    let area: f64 = samples
        .iter()
        .map(|s| (1.0 + s.dz_dx * s.dz_dx + s.dz_dy * s.dz_dy).sqrt())
        .sum();
    let planar = (1.0 + plane.dz_dx * plane.dz_dx + plane.dz_dy * plane.dz_dy).sqrt();
    area / (samples.len() as f64 * planar)
}
