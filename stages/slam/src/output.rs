//! The CSV outputs of the slam stage: `submaps.csv`, `links.csv`, `beacons.csv`.
//!
//! Relative poses in links.csv are `a_from_b` between the level frames of the two submap
//! origins (axes parallel to the site NED frame): `x_m` north-aligned, `y_m` east-aligned,
//! `z_m` down, `yaw_deg` about down. A σ of `inf` marks a direction the terrain does not
//! constrain.

use crate::slam::SlamResult;
use seachange_core::CoreError;
use seachange_core::atomic::write_atomic_with;
use seachange_core::frames::wrap_360_deg;
use seachange_core::layout::{slam_beacons, slam_links, slam_submaps};
use std::io::Write;
use std::path::Path;

fn pose_cols(x: &[f64; 12]) -> String {
    format!(
        "{},{},{},{},{},{}",
        x[0],
        x[1],
        x[2],
        x[3].to_degrees(),
        x[4].to_degrees(),
        wrap_360_deg(x[5].to_degrees())
    )
}

/// Write submaps.csv.
pub fn write_submaps(path: &Path, r: &SlamResult) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", slam_submaps::HEADER)?;
        for (m, after) in r.submaps.iter().zip(&r.origins_after) {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{}",
                m.id,
                m.first_time_s,
                m.last_time_s,
                m.first_ping,
                m.end_ping - m.first_ping,
                m.soundings(),
                m.end.as_str(),
                u8::from(m.surface.is_some()),
                pose_cols(&m.origin),
                pose_cols(after)
            )?;
        }
        Ok(())
    })
}

/// Write links.csv.
pub fn write_links(path: &Path, r: &SlamResult) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", slam_links::HEADER)?;
        for l in &r.links {
            let g = &l.registration;
            let p = &g.a_from_b;
            let jacobian = l.misalignment_jacobian_m.unwrap_or([f64::NAN; 2]);
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                l.a,
                l.b,
                u8::from(g.accepted()),
                g.reason.as_str(),
                l.round,
                p.x_m,
                p.y_m,
                p.z_m,
                p.yaw_rad.to_degrees(),
                g.sigma[0],
                g.sigma[1],
                g.sigma[2],
                g.sigma[3].to_degrees(),
                g.rank,
                g.residual_rms_m,
                g.overlap_fraction,
                g.overlap_cells,
                l.candidate_overlap,
                g.distinctiveness,
                g.mahalanobis2,
                l.solver_weight,
                jacobian[0],
                jacobian[1]
            )?;
        }
        Ok(())
    })
}

/// Write beacons.csv.
pub fn write_beacons(path: &Path, r: &SlamResult) -> Result<(), CoreError> {
    write_atomic_with(path, |w| {
        writeln!(w, "{}", slam_beacons::HEADER)?;
        for b in &r.beacons {
            let (g, e, s) = (b.given_ned_m, b.estimated_ned_m, b.sigma_ned_m);
            let c = b
                .relative_covariance_m2
                .unwrap_or_else(|| nalgebra::Matrix3::from_element(f64::NAN));
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                b.id,
                g[0],
                g[1],
                g[2],
                e[0],
                e[1],
                e[2],
                s[0],
                s[1],
                s[2],
                b.ranges,
                c[(0, 0)],
                c[(0, 1)],
                c[(0, 2)],
                c[(1, 1)],
                c[(1, 2)],
                c[(2, 2)]
            )?;
        }
        Ok(())
    })
}
