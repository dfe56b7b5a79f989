//! Session DVL yaw-misalignment calibration from terrain links.
//!
//! A DVL yaw misalignment `m` (rotation about the DVL z axis, unmodelled by the navigation
//! filter) rotates the dead-reckoned *track* by `m` while the swaths keep the compass
//! orientation. In the frame where the DR track is self-consistent (truth rotated by the
//! heading bias plus `m`, a rigid rotation that terrain cannot observe) each sounding is then
//! displaced from where it belongs by `e = s − Rz(m)s ≈ −m·perp(s)`, `s` the horizontal
//! vehicle-to-sounding vector at its ping time, `perp(x, y) = (−y, x)`. Registering rigid
//! submaps `b` onto `a` therefore measures the level-frame offset biased by
//!
//! `t_meas − t = mean_overlap(e_a − e_b) = m · J`,  `J = mean_overlap(perp(s_b) − perp(s_a))`
//!
//! (opposite-direction lines 2L apart overlap where `s_a = −s_b`, so `|J| = 2L`: 0.2° on
//! 10 m of swath separation would be 3.5 cm; on the demo's overlaps `|J| ≈ 2–3 m`, < 1 cm).
//! With `d = t_meas − (o_b − o_a)_DR` the link's disagreement with DR,
//! `d = J m + ε`, `ε ~ N(0, Λ_h⁺ + C_DR)` (link and DR relative covariance, horizontal),
//! weighted least squares gives `m̂ = Σ Jᵀ W d / Σ Jᵀ W J`, `σ²(m̂) = 1 / Σ Jᵀ W J`, with the
//! rank-safe information form `W = Λ_h (I + C_DR Λ_h)⁻¹` of `(Λ_h⁻¹ + C_DR)⁻¹`. The DR errors
//! of different links are correlated (shared drift), which this ignores, so `σ(m̂)` is
//! optimistic. [`crate::slam::run_slam`] reports `m̂` as a diagnostic (not applied: on the
//! demo `|J| ≈ 2–3 m`, so the 0.2° misalignment biases links by < 1 cm and `σ(m̂) ≈ 0.3°`).
//! [`inflate`] adds `σ_a² J Jᵀ` (σ_a = heading-sensor σ) to each link's covariance.

use crate::submaps::Submap;
use nalgebra::{Matrix2, Vector2};

/// `J` of a 3-DoF link: mean over the overlap of `perp(s_b) − perp(s_a)` (metres per radian
/// of misalignment), with `a_from_b_xy` the registered level-frame offset. `None` without
/// overlapping cells that carry swath vectors on both sides.
pub fn link_jacobian(a: &Submap, b: &Submap, a_from_b_xy: [f64; 2]) -> Option<[f64; 2]> {
    let ha = a.surface.as_ref()?.finest()?;
    let hb = b.surface.as_ref()?.finest()?;
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for r in 0..hb.rows {
        for c in 0..hb.cols {
            let Some(sb) = b.swath_m.get(r * hb.cols + c) else {
                continue;
            };
            if !sb[0].is_finite() {
                continue;
            }
            let (x, y) = hb.center(r, c);
            let Some(ia) = ha.cell_index(x + a_from_b_xy[0], y + a_from_b_xy[1]) else {
                continue;
            };
            let Some(sa) = a.swath_m.get(ia) else {
                continue;
            };
            if !sa[0].is_finite() {
                continue;
            }
            // perp(s_b) − perp(s_a), perp(x, y) = (−y, x).
            sx += -(sb[1] as f64) + sa[1] as f64;
            sy += sb[0] as f64 - sa[0] as f64;
            n += 1;
        }
    }
    (n > 0).then(|| [sx / n as f64, sy / n as f64])
}

/// The link-offset covariance `σ² J Jᵀ` (horizontal, m²) of an alignment error of 1-σ
/// `sigma_rad` on a link with jacobian `J` (m/rad).
pub fn covariance(jacobian: [f64; 2], sigma_rad: f64) -> Matrix2<f64> {
    let j = Vector2::new(jacobian[0], jacobian[1]);
    j * j.transpose() * (sigma_rad * sigma_rad)
}

/// Add the link-offset uncertainty of an alignment error of 1-σ `sigma_rad` to a link:
/// covariance `Σ' = Σ + σ² J Jᵀ` (horizontal block, [`covariance`]) in the rank-safe
/// information form `Λ' = Λ (I + S Λ)⁻¹`, `S = σ² J Jᵀ`; unobserved directions stay
/// unobserved. The 1-σ of finite horizontal axes grow by `σ |J_axis|` in quadrature.
pub fn inflate(reg: &mut crate::registration::Registration, jacobian: [f64; 2], sigma_rad: f64) {
    reg.add_horizontal_covariance(&covariance(jacobian, sigma_rad));
}

/// One link's contribution: `J`, the disagreement `d` with DR, the horizontal link
/// information `Λ_h` and the DR relative covariance `C_DR` (both 2×2, m⁻² / m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkObservation {
    /// Bias of the link offset per radian of misalignment, m/rad.
    pub jacobian: [f64; 2],
    /// Measured minus DR level-frame offset, m.
    pub disagreement: [f64; 2],
    /// Horizontal information of the link (possibly rank-deficient).
    pub information: Matrix2<f64>,
    /// DR relative horizontal covariance between the two origins.
    pub dr_covariance: Matrix2<f64>,
}

/// Weighted least-squares misalignment estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Estimated misalignment (measured DVL = Rz(m) · true), rad.
    pub misalignment_rad: f64,
    /// Its 1-σ (ignoring correlated DR drift between links), rad.
    pub sigma_rad: f64,
    /// Links used.
    pub links: usize,
}

/// Estimate `m` from link observations; `None` when they carry no information about it.
pub fn estimate(obs: &[LinkObservation]) -> Option<Estimate> {
    let (mut num, mut den, mut used) = (0.0, 0.0, 0usize);
    for o in obs {
        let j = Vector2::new(o.jacobian[0], o.jacobian[1]);
        let d = Vector2::new(o.disagreement[0], o.disagreement[1]);
        if !(j.iter().chain(d.iter()).all(|v| v.is_finite())
            && o.information.iter().all(|v| v.is_finite())
            && o.dr_covariance.iter().all(|v| v.is_finite()))
        {
            continue;
        }
        let Some(inv) = (Matrix2::identity() + o.dr_covariance * o.information).try_inverse()
        else {
            continue;
        };
        let w = o.information * inv;
        let w = 0.5 * (w + w.transpose());
        let jw = j.transpose() * w;
        num += (jw * d)[(0, 0)];
        den += (jw * j)[(0, 0)];
        used += 1;
    }
    (den > 0.0 && den.is_finite()).then(|| Estimate {
        misalignment_rad: num / den,
        sigma_rad: 1.0 / den.sqrt(),
        links: used,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::heightfield::HeightField;
    use crate::registration::Surface;
    use rand::{Rng, SeedableRng};

    /// A flat 4 × 4 m submap whose cells all carry the swath vector `s`.
    fn submap(s: [f32; 2]) -> Submap {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                pts.push([i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, 10.0]);
            }
        }
        let h = HeightField::from_points(pts.iter(), 0.1).unwrap();
        let n = h.rows * h.cols;
        Submap {
            id: 0,
            first_ping: 0,
            end_ping: 1,
            first_time_s: 0.0,
            last_time_s: 0.0,
            origin: [0.0; 12],
            points_origin: Vec::new(),
            surface: Some(Surface::from_finest(h, 1)),
            swath_m: vec![s; n],
            end: crate::submaps::SubmapEnd::End,
            dropout: false,
        }
    }

    #[test]
    fn opposite_lines_give_twice_the_swath_offset_along_track() {
        // a runs north with the overlap 5 m to starboard (east), b runs south with it 5 m to
        // its port (also east of b's track... i.e. west of b): s_a = (0, 5), s_b = (0, −5).
        let a = submap([0.0, 5.0]);
        let b = submap([0.0, -5.0]);
        let j = link_jacobian(&a, &b, [0.0, 0.0]).unwrap();
        // perp(s_b) − perp(s_a) = (5, 0) − (−5, 0) = (10, 0).
        assert!((j[0] - 10.0).abs() < 1e-9 && j[1].abs() < 1e-9, "{j:?}");
        // Brute force: rotate both soundings by m about their vehicles and difference.
        let m = 1e-4_f64;
        let rot = |s: [f64; 2]| {
            [
                s[0] * m.cos() - s[1] * m.sin(),
                s[0] * m.sin() + s[1] * m.cos(),
            ]
        };
        let (sa, sb) = ([0.0, 5.0], [0.0, -5.0]);
        let (ra, rb) = (rot(sa), rot(sb));
        // e = s − Rz(m)s; t_meas − t = e_a − e_b.
        let bias = [
            (sa[0] - ra[0]) - (sb[0] - rb[0]),
            (sa[1] - ra[1]) - (sb[1] - rb[1]),
        ];
        // First order in m: the second-order term is |s| m² / 2 ≈ 2.5e-8 m.
        assert!((bias[0] - m * j[0]).abs() < 1e-7 && (bias[1] - m * j[1]).abs() < 1e-7);
        assert!(bias[0] > 0.9e-3, "{bias:?}");
        // Disjoint submaps: no overlap, no Jacobian.
        assert!(link_jacobian(&a, &b, [100.0, 0.0]).is_none());
    }

    #[test]
    fn inflation_adds_the_alignment_covariance() {
        let mut reg = crate::registration::Registration {
            information: nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(
                1e4, 1e4, 1e6, 0.0,
            )),
            covariance: nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(
                1e-4, 1e-4, 1e-6, 0.0,
            )),
            sigma: [0.01, 0.01, 0.001, f64::INFINITY],
            a_from_b: crate::pose4::Pose4 {
                x_m: 0.0,
                y_m: 0.0,
                z_m: 0.0,
                yaw_rad: 0.0,
            },
            rank: 3,
            residual_rms_m: 0.01,
            overlap_fraction: 1.0,
            overlap_cells: 1000,
            best_score_m2: 0.0,
            second_score_m2: 1.0,
            rival_a_from_b: None,
            distinctiveness: 1.0,
            mahalanobis2: 0.0,
            iterations: 1,
            reason: crate::registration::LinkReason::Accepted,
        };
        // J = (10, 0) m/rad, σ = 1 mrad ⇒ +1 cm along x: σ_x = √2 cm, y unchanged.
        inflate(&mut reg, [10.0, 0.0], 1e-3);
        let cov_x = 1.0 / reg.information[(0, 0)];
        assert!((cov_x - 2e-4).abs() < 1e-9, "{cov_x}");
        assert!((reg.information[(1, 1)] - 1e4).abs() < 1e-6);
        assert!((reg.sigma[0] - 0.02f64.hypot(0.0) / 2f64.sqrt()).abs() < 1e-9);
        assert_eq!(reg.information[(3, 3)], 0.0);
    }

    #[test]
    fn estimate_recovers_misalignment_from_noisy_links() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Uniform noise of σ = 1 cm.
        let mut noise = || rng.gen_range(-0.01732..0.01732);
        let m = 0.2_f64.to_radians();
        let mut obs = Vec::new();
        for k in 0..200 {
            let ang = k as f64 * 0.7;
            let j = [10.0 * ang.cos(), 10.0 * ang.sin()];
            // Rank-1 links (ripples) half of the time: information along one axis only.
            let info = if k % 2 == 0 {
                Matrix2::new(1e4, 0.0, 0.0, 1e4)
            } else {
                Matrix2::new(1e4, 0.0, 0.0, 0.0)
            };
            obs.push(LinkObservation {
                jacobian: j,
                disagreement: [j[0] * m + noise(), j[1] * m + noise()],
                information: info,
                dr_covariance: Matrix2::identity() * 1e-4,
            });
        }
        let e = estimate(&obs).unwrap();
        assert!(
            (e.misalignment_rad - m).abs() < 4.0 * e.sigma_rad,
            "{e:?} vs {m}"
        );
        assert!(e.sigma_rad < 0.02_f64.to_radians(), "{e:?}");
        assert_eq!(e.links, 200);
        // No information: no estimate.
        let none: Vec<LinkObservation> = obs
            .iter()
            .map(|o| LinkObservation {
                information: Matrix2::zeros(),
                ..*o
            })
            .collect();
        assert!(estimate(&none).is_none());
    }
}
