//! Judging registration links against a known true trajectory (simulation and validation).
//!
//! A submap is a rigid cloud built from dead-reckoned poses (`SlamResult::submap_navigation`),
//! so its "true pose" is its DR origin moved by the mean DR error over its pings (translation only: links are 3-DoF by
//! default). A link's error is `a_from_b ⊖ (true_a⁻¹ ∘ true_b)`, judged in its own
//! information: `d² = eᵀ Λ e`, beyond "3σ" when above the χ² 99.73 % point for its rank.
//!
//! A heading bias `b` and a DVL yaw misalignment `m` rotate every submap's cloud about its
//! origin by `θ = b + m` (the DR track by `b + m`, the swaths by `b`; the difference is the
//! `m·J` term slam carries in the link noise, `crate::misalignment`), so a correct
//! registration measures the true offset *rotated by θ*: the offset the DR frame, which terrain
//! cannot rotate back, needs. [`accepted_link_errors`] takes that rotation (in simulation the
//! truth's `heading_bias_deg + dvl_misalignment_deg`) and judges each link against
//! `R(θ)·(true_b − true_a)`; with `θ = 0` against the unrotated truth, where a link between
//! origins `d` apart is "wrong" by `θ·d` (0.35° over 10 m: 6 cm) however good it is.

use crate::pose4::Pose4;
use crate::slam::SlamResult;
use nalgebra::Vector4;

/// χ² 99.73 % points ("3σ") for 1–4 degrees of freedom, rounded to 2 decimals: kept for
/// callers indexing by rank; [`beyond_3sigma_d2`] is the exact value for any rank.
pub const CHI2_3SIGMA: [f64; 4] = [9.0, 11.83, 14.16, 16.25];

/// The exact "3σ" point of a χ² with `rank` degrees of freedom (the probability of ±3σ of a
/// normal, 0.9973).
pub fn beyond_3sigma_d2(rank: usize) -> f64 {
    seachange_core::chi2::chi2_quantile(rank, seachange_core::chi2::sigma_probability(3.0))
}

/// The true pose of submap `k` given the true position (north, east, down) at a time; `None`
/// when the submap or the truth at one of its pings is missing.
pub fn true_submap_pose(
    r: &SlamResult,
    k: usize,
    truth_ned: &dyn Fn(f64) -> Option<[f64; 3]>,
) -> Option<Pose4> {
    let m = r.submaps.get(k)?;
    let d = &r.submap_navigation;
    let (mut en, mut ee, mut ed, mut n) = (0.0, 0.0, 0.0, 0.0);
    for i in m.first_ping..m.end_ping {
        let t = truth_ned(*d.time_s.get(i)?)?;
        en += t[0] - d.north_m.get(i)?;
        ee += t[1] - d.east_m.get(i)?;
        ed += t[2] - d.down_m.get(i)?;
        n += 1.0;
    }
    (n > 0.0).then(|| Pose4 {
        x_m: m.origin[0] + en / n,
        y_m: m.origin[1] + ee / n,
        z_m: m.origin[2] + ed / n,
        yaw_rad: 0.0,
    })
}

/// One accepted link judged against truth.
#[derive(Debug, Clone, Copy)]
pub struct LinkError {
    /// Submaps of the link.
    pub a: usize,
    /// Second submap.
    pub b: usize,
    /// The true `a_from_b`.
    pub truth: Pose4,
    /// `a_from_b ⊖ truth` (x, y, z, yaw).
    pub error: Vector4<f64>,
    /// `eᵀ Λ e` in the link's own information.
    pub d2: f64,
    /// Rank of the link's information.
    pub rank: usize,
}

impl LinkError {
    /// Beyond the χ² 99.73 % point of its rank.
    pub fn beyond_3_sigma(&self) -> bool {
        self.d2 > beyond_3sigma_d2(self.rank.max(1))
    }
}

/// `p` with its horizontal offset rotated by `theta_rad` (heading sense: north towards east).
fn rotated(p: Pose4, theta_rad: f64) -> Pose4 {
    let (s, c) = theta_rad.sin_cos();
    Pose4 {
        x_m: c * p.x_m - s * p.y_m,
        y_m: s * p.x_m + c * p.y_m,
        ..p
    }
}

/// Every accepted link of `r` judged against truth (links whose submaps lack truth are
/// skipped), the true offset rotated by `frame_rotation_rad`, the rotation of the DR frame
/// against truth that no link observes (module docs; 0 to judge against the unrotated truth).
pub fn accepted_link_errors(
    r: &SlamResult,
    truth_ned: &dyn Fn(f64) -> Option<[f64; 3]>,
    frame_rotation_rad: f64,
) -> Vec<LinkError> {
    r.links
        .iter()
        .filter(|l| l.registration.accepted())
        .filter_map(|l| {
            let ta = true_submap_pose(r, l.a, truth_ned)?;
            let tb = true_submap_pose(r, l.b, truth_ned)?;
            let truth = rotated(ta.inverse().compose(&tb), frame_rotation_rad);
            let error = l.registration.a_from_b.difference(&truth);
            let d2 = (error.transpose() * l.registration.information * error)[(0, 0)];
            Some(LinkError {
                a: l.a,
                b: l.b,
                truth,
                error,
                d2,
                rank: l.registration.rank,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounded_table_matches_the_exact_quantile() {
        for (k, t) in CHI2_3SIGMA.iter().enumerate() {
            assert!((beyond_3sigma_d2(k + 1) - t).abs() < 5e-3, "rank {}", k + 1);
        }
        assert!((beyond_3sigma_d2(1) - 9.0).abs() < 1e-9);
    }

    #[test]
    fn a_positive_rotation_turns_north_towards_east() {
        let p = Pose4 {
            x_m: 10.0,
            y_m: 0.0,
            z_m: 0.5,
            yaw_rad: 0.0,
        };
        let q = rotated(p, 0.01);
        assert!((q.x_m - 10.0 * 0.01f64.cos()).abs() < 1e-12);
        assert!((q.y_m - 10.0 * 0.01f64.sin()).abs() < 1e-12);
        assert_eq!((q.z_m, q.yaw_rad), (0.5, 0.0));
        let back = rotated(q, -0.01);
        assert!((back.x_m - 10.0).abs() < 1e-12 && back.y_m.abs() < 1e-12);
    }
}
