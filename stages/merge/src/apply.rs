//! A session's navigation moved into the common frame by its anchor.
//!
//! With `q = p_s − c` (site centre `c`) and the anchor `p_s − c = Rz(ψ)(p_c − c) + t`:
//! `p_c = c + Rz(−ψ)(q − t)`, heading `ψ_c = ψ_s − ψ`, roll and pitch unchanged.
//!
//! 1-σ per axis: `σ_c² = σ_rel² + (J Σ_θ Jᵀ)_kk`, where `J = ∂p_c/∂θ` and `Σ_θ` is the
//! anchor's covariance (which carries the common frame's own absolute uncertainty), and
//! `σ_rel` the ping's uncertainty *within* its session: horizontally the single-session σ
//! less the part common to every ping of the session (its absolute georeferencing σ, taken as
//! the session's smallest σ), vertically the single-session σ (the depth-sensor bias, which
//! is common, is not in it).

use nalgebra::{Matrix3x4, Matrix4, Vector3};
use seachange_core::navtable::NavTable;
use seachange_slam::pose4::Pose4;

/// The smallest finite horizontal σ of each axis (north, east): the part of the session's
/// σ common to all pings.
pub fn common_sigma(nav: &NavTable) -> [f64; 2] {
    let min = |v: &[f64]| {
        v.iter()
            .copied()
            .filter(|x| x.is_finite() && *x > 0.0)
            .fold(f64::INFINITY, f64::min)
    };
    [min(&nav.sigma_north_m), min(&nav.sigma_east_m)]
}

/// The navigation of one session in the common frame.
pub fn merged_navigation(
    nav: &NavTable,
    anchor: &Pose4,
    anchor_cov: &Matrix4<f64>,
    centre_ned_m: [f64; 3],
) -> NavTable {
    let common = common_sigma(nav);
    let inv = anchor.inverse();
    let (s, c) = anchor.yaw_rad.sin_cos();
    let mut out = NavTable::default();
    for i in 0..nav.len() {
        let q = [
            nav.north_m[i] - centre_ned_m[0],
            nav.east_m[i] - centre_ned_m[1],
            nav.down_m[i] - centre_ned_m[2],
        ];
        let p = inv.apply(&q);
        // J = ∂p_c/∂[t, ψ]: −Rz(−ψ) for t; d Rz(−ψ)/dψ · (q − t) for ψ.
        let (u, v) = (q[0] - anchor.x_m, q[1] - anchor.y_m);
        let mut j = Matrix3x4::zeros();
        j[(0, 0)] = -c;
        j[(0, 1)] = -s;
        j[(1, 0)] = s;
        j[(1, 1)] = -c;
        j[(2, 2)] = -1.0;
        j[(0, 3)] = -s * u + c * v;
        j[(1, 3)] = -c * u - s * v;
        let a: Vector3<f64> = (j * anchor_cov * j.transpose()).diagonal();
        let rel = |sigma: f64, common: f64| {
            if common.is_finite() {
                (sigma * sigma - common * common).max(0.0)
            } else {
                sigma * sigma
            }
        };
        let sn = (rel(nav.sigma_north_m[i], common[0]) + a[0]).sqrt();
        let se = (rel(nav.sigma_east_m[i], common[1]) + a[1]).sqrt();
        let sd = (nav.sigma_down_m[i].powi(2) + a[2]).sqrt();
        out.push(
            nav.time_s[i],
            [
                p[0] + centre_ned_m[0],
                p[1] + centre_ned_m[1],
                p[2] + centre_ned_m[2],
            ],
            [
                nav.roll_deg[i].to_radians(),
                nav.pitch_deg[i].to_radians(),
                (nav.heading_deg[i].to_radians() - anchor.yaw_rad),
            ],
            [sn, se, sd],
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_the_anchor_and_sigma_propagation() {
        let mut nav = NavTable::default();
        nav.push(0.0, [11.0, 20.0, 105.0], [0.0, 0.0, 1.0], [0.5, 0.5, 0.02]);
        nav.push(1.0, [12.0, 20.0, 105.0], [0.0, 0.0, 1.0], [0.6, 0.5, 0.02]);
        let anchor = Pose4 {
            x_m: 1.0,
            y_m: 0.0,
            z_m: 0.05,
            yaw_rad: 0.0,
        };
        let cov = Matrix4::from_diagonal(&nalgebra::Vector4::new(0.01, 0.04, 1e-4, 0.0));
        let m = merged_navigation(&nav, &anchor, &cov, [10.0, 20.0, 100.0]);
        assert!((m.north_m[0] - 10.0).abs() < 1e-12);
        assert!((m.down_m[0] - 104.95).abs() < 1e-12);
        // Row 0 carries only the anchor's σ (its own σ is the session's common part).
        assert!((m.sigma_north_m[0] - 0.1).abs() < 1e-12);
        assert!((m.sigma_east_m[0] - 0.2).abs() < 1e-12);
        let rel = (0.36f64 - 0.25).sqrt();
        assert!((m.sigma_north_m[1] - (rel * rel + 0.01).sqrt()).abs() < 1e-12);
        // Re-applying the anchor gives the session's navigation back.
        let q = anchor.apply(&[m.north_m[1] - 10.0, m.east_m[1] - 20.0, m.down_m[1] - 100.0]);
        assert!((q[0] + 10.0 - 12.0).abs() < 1e-12);
    }

    #[test]
    fn yaw_rotates_about_the_centre() {
        let mut nav = NavTable::default();
        nav.push(0.0, [10.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.1, 0.1, 0.1]);
        let anchor = Pose4 {
            yaw_rad: 0.01,
            ..Pose4::default()
        };
        let m = merged_navigation(&nav, &anchor, &Matrix4::zeros(), [0.0; 3]);
        assert!((m.east_m[0] + 10.0 * 0.01f64.sin()).abs() < 1e-12);
        assert!((m.heading_deg[0] - (0.5f64 - 0.01).to_degrees()).abs() < 1e-9);
    }
}
