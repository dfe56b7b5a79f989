//! The constant-velocity process model and the measurement functions with analytic Jacobians.
//!
//! Process (per axis pair `(i, i+6)`, continuous white acceleration of spectral density `q`):
//!
//! ```text
//! F(Δt) = | I  Δt·I |     Q(Δt) = q · | Δt³/3  Δt²/2 |
//!         | 0    I  |                 | Δt²/2  Δt    |
//! ```
//!
//! This discretisation is exact, so `F(a)F(b) = F(a+b)` and `Q(a) + F(a)Q(b)F(a)ᵀ = Q(a+b)`:
//! inserting output or SLAM times between measurements does not change the filter.
//!
//! Measurements (`R = world_from_body(roll, pitch, heading)`, `E = euler_rates_to_body_omega`):
//!
//! * attitude: `[roll, pitch, heading]` (innovation wrapped);
//! * depth: `down` (the depth series is already reduced to the body origin);
//! * DVL: `R_mountᵀ (Rᵀ ṗ + ω × r_dvl)`, `ω = E(roll, pitch) · rates`;
//! * USBL: `p + R r_usbl` (site NED);
//! * LBL: `‖p + R r_lbl − b‖`.
//!
//! Partial derivatives of `R = Rz(ψ) Ry(θ) Rx(φ)`: `∂R/∂φ = R [eₓ]×`,
//! `∂R/∂θ = Rz Ry [e_y]× Rx`, `∂R/∂ψ = [e_z]× R`.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use seachange_core::frames::{euler_rates_to_body_omega, rot_x, rot_y, rot_z, skew};
use seachange_core::state::{DIM, HEADING, PITCH, ROLL, VN};

/// 12-vector.
pub type Vec12 = SVector<f64, DIM>;
/// 12×12 matrix.
pub type Mat12 = SMatrix<f64, DIM, DIM>;

/// Spectral densities of the white accelerations, per axis pair (n, e, d, roll, pitch, heading).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    /// `q` per axis (σ² of the white acceleration per Hz).
    pub q: [f64; 6],
}

impl ProcessNoise {
    /// From 1-σ densities per axis.
    pub fn from_sigmas(s: [f64; 6]) -> Self {
        ProcessNoise {
            q: s.map(|x| x * x),
        }
    }
}

/// Transition matrix `F(Δt)`.
pub fn transition(dt: f64) -> Mat12 {
    let mut f = Mat12::identity();
    for i in 0..6 {
        f[(i, i + 6)] = dt;
    }
    f
}

/// Process noise `Q(Δt)`.
pub fn process_cov(noise: &ProcessNoise, dt: f64) -> Mat12 {
    let mut q = Mat12::zeros();
    let (d2, d3) = (dt * dt, dt * dt * dt);
    for i in 0..6 {
        let s = noise.q[i];
        q[(i, i)] = s * d3 / 3.0;
        q[(i, i + 6)] = s * d2 / 2.0;
        q[(i + 6, i)] = s * d2 / 2.0;
        q[(i + 6, i + 6)] = s * dt;
    }
    q
}

/// Apply `F(Δt)` to a state in place (cheaper than a matrix product).
pub fn propagate_state(x: &mut Vec12, dt: f64) {
    for i in 0..6 {
        x[i] += dt * x[i + 6];
    }
}

/// `F P Fᵀ` exploiting the block structure.
pub fn propagate_cov(p: &Mat12, dt: f64) -> Mat12 {
    // rows: (F P)[i] = P[i] + dt P[i+6] for i<6
    let mut fp = *p;
    for i in 0..6 {
        for j in 0..DIM {
            fp[(i, j)] += dt * p[(i + 6, j)];
        }
    }
    let mut out = fp;
    for j in 0..6 {
        for i in 0..DIM {
            out[(i, j)] += dt * fp[(i, j + 6)];
        }
    }
    out
}

/// Rotation and its three partial derivatives w.r.t. roll, pitch, heading.
pub fn rotation_and_partials(
    roll: f64,
    pitch: f64,
    heading: f64,
) -> (Matrix3<f64>, [Matrix3<f64>; 3]) {
    let (rx, ry, rz) = (rot_x(roll), rot_y(pitch), rot_z(heading));
    let r = rz * ry * rx;
    let ex = skew(&Vector3::x());
    let ey = skew(&Vector3::y());
    let ez = skew(&Vector3::z());
    (r, [r * ex, rz * ry * ey * rx, ez * r])
}

/// Predicted DVL velocity (DVL frame) and its Jacobian.
pub fn dvl_model(
    x: &Vec12,
    body_from_dvl: &Matrix3<f64>,
    lever_dvl_m: &Vector3<f64>,
) -> (Vector3<f64>, SMatrix<f64, 3, DIM>) {
    let (roll, pitch, heading) = (x[ROLL], x[PITCH], x[HEADING]);
    let (r, dr) = rotation_and_partials(roll, pitch, heading);
    let v = Vector3::new(x[VN], x[VN + 1], x[VN + 2]);
    let rates = Vector3::new(x[9], x[10], x[11]);
    let e = euler_rates_to_body_omega(roll, pitch);
    let omega = e * rates;
    let mt = body_from_dvl.transpose();
    let h = mt * (r.transpose() * v + omega.cross(lever_dvl_m));
    let mut jac = SMatrix::<f64, 3, DIM>::zeros();
    // d/dv
    let dv = mt * r.transpose();
    jac.fixed_view_mut::<3, 3>(0, VN).copy_from(&dv);
    // d/drates: ω × r = −[r]× ω
    let neg_skew_r = -skew(lever_dvl_m);
    let dw = mt * neg_skew_r * e;
    jac.fixed_view_mut::<3, 3>(0, 9).copy_from(&dw);
    // d/dangles
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let de_droll = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sr, cr * cp, 0.0, -cr, -sr * cp);
    let de_dpitch = Matrix3::new(0.0, 0.0, -cp, 0.0, 0.0, -sr * sp, 0.0, 0.0, -cr * sp);
    let col_roll = mt * (dr[0].transpose() * v + neg_skew_r * (de_droll * rates));
    let col_pitch = mt * (dr[1].transpose() * v + neg_skew_r * (de_dpitch * rates));
    let col_heading = mt * (dr[2].transpose() * v);
    jac.fixed_view_mut::<3, 1>(0, ROLL).copy_from(&col_roll);
    jac.fixed_view_mut::<3, 1>(0, PITCH).copy_from(&col_pitch);
    jac.fixed_view_mut::<3, 1>(0, HEADING)
        .copy_from(&col_heading);
    (h, jac)
}

/// Position of a body-mounted point in the site frame (`p + R r`) and its Jacobian.
pub fn lever_point_model(
    x: &Vec12,
    lever_m: &Vector3<f64>,
) -> (Vector3<f64>, SMatrix<f64, 3, DIM>) {
    let (r, dr) = rotation_and_partials(x[ROLL], x[PITCH], x[HEADING]);
    let p = Vector3::new(x[0], x[1], x[2]);
    let h = p + r * lever_m;
    let mut jac = SMatrix::<f64, 3, DIM>::zeros();
    jac.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    for (k, d) in dr.iter().enumerate() {
        jac.fixed_view_mut::<3, 1>(0, ROLL + k)
            .copy_from(&(d * lever_m));
    }
    (h, jac)
}

/// Slant range from the body-mounted transducer to a beacon and its Jacobian; `None` when the
/// transducer sits on the beacon (range 0, direction undefined).
pub fn range_model(
    x: &Vec12,
    lever_m: &Vector3<f64>,
    beacon_ned_m: &Vector3<f64>,
) -> Option<(f64, SMatrix<f64, 1, DIM>)> {
    let (q, jq) = lever_point_model(x, lever_m);
    let d = q - beacon_ned_m;
    let rng = d.norm();
    if rng < 1e-9 {
        return None;
    }
    let u = d / rng;
    Some((rng, u.transpose() * jq))
}

#[cfg(test)]
mod tests {
    use super::*;
    use seachange_core::frames::rotation_from_rpy;

    fn sample_state() -> Vec12 {
        Vec12::from_column_slice(&[
            3.0, -2.0, 1300.0, 0.05, -0.08, 2.9, 0.12, -0.07, 0.01, 0.02, -0.015, 0.03,
        ])
    }

    fn numeric<const M: usize>(
        f: impl Fn(&Vec12) -> SVector<f64, M>,
        x: &Vec12,
    ) -> SMatrix<f64, M, DIM> {
        let mut j = SMatrix::<f64, M, DIM>::zeros();
        for k in 0..DIM {
            let h = 1e-6 * (1.0 + x[k].abs().min(10.0));
            let mut a = *x;
            let mut b = *x;
            a[k] += h;
            b[k] -= h;
            let col = (f(&a) - f(&b)) / (2.0 * h);
            j.set_column(k, &col);
        }
        j
    }

    #[test]
    fn rotation_partials_match_numeric() {
        let (r0, p0, y0) = (0.3, -0.2, 1.1);
        let (_, d) = rotation_and_partials(r0, p0, y0);
        let h = 1e-6;
        let nums = [
            (rotation_from_rpy(r0 + h, p0, y0) - rotation_from_rpy(r0 - h, p0, y0)) / (2.0 * h),
            (rotation_from_rpy(r0, p0 + h, y0) - rotation_from_rpy(r0, p0 - h, y0)) / (2.0 * h),
            (rotation_from_rpy(r0, p0, y0 + h) - rotation_from_rpy(r0, p0, y0 - h)) / (2.0 * h),
        ];
        for k in 0..3 {
            assert!((d[k] - nums[k]).norm() < 1e-8, "{k}");
        }
    }

    #[test]
    fn dvl_jacobian_matches_numeric() {
        let x = sample_state();
        let m = rotation_from_rpy(0.01, -0.02, 0.785);
        let lever = Vector3::new(0.35, -0.1, 0.55);
        let (_, ja) = dvl_model(&x, &m, &lever);
        let jn = numeric(|s| dvl_model(s, &m, &lever).0, &x);
        assert!((ja - jn).norm() < 1e-7, "{ja}\n{jn}");
    }

    #[test]
    fn dvl_model_is_the_physical_velocity() {
        // Body-frame velocity of the DVL point by finite differences of its world position.
        let x = sample_state();
        let lever = Vector3::new(0.35, -0.1, 0.55);
        let m = rotation_from_rpy(0.0, 0.0, 0.785);
        let dt = 1e-5;
        let mut a = x;
        let mut b = x;
        propagate_state(&mut a, -dt);
        propagate_state(&mut b, dt);
        let (qa, _) = lever_point_model(&a, &lever);
        let (qb, _) = lever_point_model(&b, &lever);
        let v_world = (qb - qa) / (2.0 * dt);
        let r = rotation_from_rpy(x[ROLL], x[PITCH], x[HEADING]);
        let expect = m.transpose() * r.transpose() * v_world;
        let (h, _) = dvl_model(&x, &m, &lever);
        assert!((h - expect).norm() < 1e-7, "{h} vs {expect}");
    }

    #[test]
    fn lever_and_range_jacobians_match_numeric() {
        let x = sample_state();
        let lever = Vector3::new(-0.5, 0.1, -0.9);
        let (_, ja) = lever_point_model(&x, &lever);
        let jn = numeric(|s| lever_point_model(s, &lever).0, &x);
        assert!((ja - jn).norm() < 1e-6);
        let b = Vector3::new(40.0, 25.0, 1320.0);
        let (_, ra) = range_model(&x, &lever, &b).unwrap();
        let rn = numeric(
            |s| SVector::<f64, 1>::new(range_model(s, &lever, &b).unwrap().0),
            &x,
        );
        assert!((ra - rn).norm() < 1e-6);
    }

    #[test]
    fn discretisation_is_exact_under_splitting() {
        let noise = ProcessNoise::from_sigmas([0.1, 0.2, 0.05, 0.01, 0.02, 0.03]);
        let (a, b) = (0.7, 1.9);
        let fa = transition(a);
        let lhs = process_cov(&noise, a) + fa * process_cov(&noise, b) * fa.transpose();
        let rhs = process_cov(&noise, a + b);
        assert!((lhs - rhs).norm() < 1e-12);
        assert!((transition(a) * transition(b) - transition(a + b)).norm() < 1e-14);
        let p = Mat12::from_fn(|i, j| {
            ((i * 7 + j * 3) % 11) as f64 * 0.1 + if i == j { 2.0 } else { 0.0 }
        });
        let p = p + p.transpose();
        assert!((propagate_cov(&p, a) - fa * p * fa.transpose()).norm() < 1e-12);
    }
}
