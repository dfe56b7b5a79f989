//! Slam's link noise model applied to a predicted link (see the information view's module
//! docs): the link floor, the submaps' internal DR growth and the DVL misalignment's `σ² J Jᵀ`.
//! The session-wide modes no link observes are in `rigid_modes`.

use super::{AcceptedLink, RigidModes, var_at};
use crate::submaps::SubmapRow;
use nalgebra::{Matrix2, Vector2};
use seachange_core::navtable::NavTable;

/// What a predicted link's noise model needs besides the windows.
#[derive(Debug, Clone, Copy)]
pub struct LinkModel<'a> {
    /// The DR navigation (its σ gives each submap's internal growth).
    pub dr: &'a NavTable,
    /// Slam's link floor σ_f, m (`seachange_slam::slam::link_sigma_floor_m`).
    pub sigma_floor_m: f64,
    /// Cells of a full window.
    pub window_cells: f64,
    /// Slam's DVL yaw-misalignment 1-σ, rad
    /// (`seachange_slam::slam::link_misalignment_sigma_rad`).
    pub misalignment_sigma_rad: f64,
    /// The session-wide rotation and scale no link observes, added to every graph's
    /// offset-removed marginal ([`RigidModes`]).
    pub rigid_modes: RigidModes,
}

impl LinkModel<'_> {
    /// The link-offset covariance of the DVL yaw misalignment slam adds to link `l`,
    /// `σ² J Jᵀ` (`seachange_slam::misalignment::covariance`); zero where slam has no `J`.
    pub fn misalignment_covariance(&self, l: &AcceptedLink) -> Matrix2<f64> {
        let j = l.misalignment_jacobian_m;
        if j.iter().all(|v| v.is_finite()) {
            seachange_slam::misalignment::covariance(j, self.misalignment_sigma_rad)
        } else {
            Matrix2::zeros()
        }
    }
}

/// Growth of the DR variance (north, east) from the first to the last ping of `w`'s submap,
/// m² (0 where the DR has no σ there).
pub(super) fn internal_growth_m2(w: &SubmapRow, dr: &NavTable) -> [f64; 2] {
    match (
        var_at(dr, w.span.first_ping_time_s),
        var_at(dr, w.span.last_ping_time_s),
    ) {
        (Some(a), Some(b)) => [(b[0] - a[0]).max(0.0), (b[1] - a[1]).max(0.0)],
        _ => [0.0; 2],
    }
}

/// A predicted link's information under slam's link noise model: each observed direction
/// (eigenvalue λ > 0 of `windows_info`) no more certain than `floor_m`, plus the covariance `g`
/// of the two submaps' internal DR growth
/// (`seachange_slam::slam::internal_growth_covariance`). With one direction unobserved the
/// information stays along the other, `u uᵀ / (σ² + uᵀ g u)` (the limit of the sum as the
/// unobserved variance grows without bound).
pub fn link_information(
    windows_info: &Matrix2<f64>,
    floor_m: f64,
    g: &Matrix2<f64>,
) -> Matrix2<f64> {
    let eig = nalgebra::SymmetricEigen::new(*windows_info);
    let floor2 = floor_m * floor_m;
    let observed: Vec<(f64, Vector2<f64>)> = (0..2)
        .filter(|&k| eig.eigenvalues[k].is_finite() && eig.eigenvalues[k] > 0.0)
        .map(|k| {
            let u: Vector2<f64> = eig.eigenvectors.column(k).into_owned();
            ((1.0 / eig.eigenvalues[k]).max(floor2), u)
        })
        .collect();
    match observed.as_slice() {
        [(v, u)] => u * u.transpose() / (v + (u.transpose() * g * u)[(0, 0)]),
        [(v0, u0), (v1, u1)] => {
            let cov = u0 * u0.transpose() * *v0 + u1 * u1.transpose() * *v1 + g;
            cov.try_inverse().unwrap_or_else(Matrix2::zeros)
        }
        _ => Matrix2::zeros(),
    }
}
