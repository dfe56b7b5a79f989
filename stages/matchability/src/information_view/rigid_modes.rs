//! Session-wide dead-reckoning errors that no terrain link can observe: a rotation and a
//! scale of the whole session.
//!
//! A heading-sensor bias `b` rotates the dead-reckoned track *and* the swaths by `b`, so every
//! submap and every offset between submaps is rotated alike and the links agree with the DR.
//! A DVL yaw misalignment `m` rotates the track by `m` and leaves the swaths alone; each
//! submap's cloud is then the true cloud rotated by `b + m` and distorted by `−m·perp(s)`
//! (`seachange_slam::misalignment`), so a link measures the offset rotated by `b + m` plus
//! `m·J`: the rotation is again one the links share, and only `m·J` (in slam's link noise)
//! is seen. A DVL scale error `k` scales the track by `1 + k`; the clouds are the true clouds
//! scaled by `1 + k` less `k·s`, the same structure. To first order the session's map is
//! therefore rotated by `θ = b + m` and scaled by `1 + k` about its start, whatever the links,
//! and the offset-removed error of submap `i` at mean position `pᵢ` gains
//!
//! ```text
//! θ·perp(pᵢ − p̄) + k·(pᵢ − p̄),   perp(n, e) = (−e, n),   p̄ = mean over the compared submaps
//! ```
//!
//! with covariance `σ_θ² perp(dᵢ) perp(dᵢ)ᵀ + σ_k² dᵢ dᵢᵀ`, `dᵢ = pᵢ − p̄`, added to each
//! graph's offset-removed marginal. `σ_θ² = σ_h² + σ_m²` (heading sensor σ as the bound of its
//! bias, slam's misalignment σ) and `σ_k` = session.toml `noise.dvl_scale`. The merge's rigid
//! alignment (translation and yaw) takes the rotation out between sessions; within one
//! session's information view it is part of the error SLAM leaves.

use nalgebra::{Matrix2, Vector2};

/// 1-σ of the session-wide rotation and scale.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigidModes {
    /// Rotation of the whole session, rad (`√(σ_heading² + σ_misalignment²)`).
    pub rotation_sigma_rad: f64,
    /// Scale of the whole session's track (DVL scale factor), dimensionless.
    pub scale_sigma: f64,
}

impl RigidModes {
    /// The offset-removed covariance the two modes add to each node at `positions_m`
    /// (north, east, m): zero for nodes not in `member` or without a finite position; the
    /// centre `p̄` is the mean over the member nodes with a position.
    pub fn covariances(&self, positions_m: &[[f64; 2]], member: &[bool]) -> Vec<Matrix2<f64>> {
        let used = |i: usize| member[i] && positions_m[i].iter().all(|v| v.is_finite());
        let (mut sum, mut k) = (Vector2::zeros(), 0usize);
        for (_, p) in positions_m.iter().enumerate().filter(|(i, _)| used(*i)) {
            sum += Vector2::new(p[0], p[1]);
            k += 1;
        }
        if k == 0 {
            return vec![Matrix2::zeros(); positions_m.len()];
        }
        let centre = sum / k as f64;
        let (s_rot2, s_k2) = (
            self.rotation_sigma_rad * self.rotation_sigma_rad,
            self.scale_sigma * self.scale_sigma,
        );
        positions_m
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if !used(i) {
                    return Matrix2::zeros();
                }
                let d = Vector2::new(p[0], p[1]) - centre;
                let perp = Vector2::new(-d[1], d[0]);
                perp * perp.transpose() * s_rot2 + d * d.transpose() * s_k2
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rotation_and_a_scale_about_the_centre_of_the_compared_nodes() {
        let modes = RigidModes {
            rotation_sigma_rad: 0.01,
            scale_sigma: 0.002,
        };
        // Centre of the members (0, 0) and (4, 2) = (2, 1); the third node is left out.
        let p = [[0.0, 0.0], [4.0, 2.0], [100.0, 100.0], [f64::NAN, 0.0]];
        let c = modes.covariances(&p, &[true, true, false, true]);
        // Node 1: d = (2, 1), perp = (−1, 2).
        let want =
            Matrix2::new(1.0, -2.0, -2.0, 4.0) * 1e-4 + Matrix2::new(4.0, 2.0, 2.0, 1.0) * 4e-6;
        assert!((c[1] - want).abs().max() < 1e-15, "{}", c[1]);
        // Node 0 is the mirror image.
        assert!((c[0] - want).abs().max() < 1e-15);
        assert_eq!(c[2], Matrix2::zeros());
        assert_eq!(c[3], Matrix2::zeros());
        // The rotation's variance is across the radius only: none along d.
        let d = Vector2::new(2.0, 1.0);
        let rot_only = RigidModes {
            scale_sigma: 0.0,
            ..modes
        }
        .covariances(&p, &[true, true, false, true]);
        assert!((d.transpose() * rot_only[1] * d)[(0, 0)].abs() < 1e-15);
    }

    #[test]
    fn no_member_with_a_position_adds_nothing() {
        let modes = RigidModes {
            rotation_sigma_rad: 0.01,
            scale_sigma: 0.01,
        };
        let c = modes.covariances(&[[1.0, 2.0], [f64::NAN; 2]], &[false, true]);
        assert_eq!(c, vec![Matrix2::zeros(); 2]);
    }
}
