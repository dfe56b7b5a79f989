//! Measurement dispatch: each [`Obs`] is linearised at the filter's current state into an
//! innovation `ν = z − h(x)`, Jacobian `H` and noise `R`, then applied to the filter (and to the
//! conditional accumulator) by [`update_both`]; [`apply`] counts what was used, gated and
//! singular.
//!
//! ```text
//! attitude  ν = wrap(z − [φ, θ, ψ])             R = diag(σ_rp², σ_rp², σ_ψ²)
//! DVL       ν = z − h_dvl(x)                    R = (σ_dvl² + c |z|²) I
//! depth     ν = z − d                           R = σ_d²
//! USBL      ν = z − (p + R r_usbl)              R = σ_usbl² I, gated (χ², 3 dof)
//! LBL       ν = ρ − ‖p + R r_lbl − b‖           R = σ_ρ² (+ inflated σ_b²), gated on σ_ρ² + σ_b²
//! ```

use super::{NavStats, Obs, SensorSetup};
use crate::engine::{CondAcc, Engine, UpdateOutcome};
use crate::model::{Vec12, dvl_model, lever_point_model, range_model};
use nalgebra::{SMatrix, SVector, Vector3};
use seachange_core::frames::wrap_pi;
use seachange_core::state::{D, DIM, HEADING, PITCH, ROLL};

/// Update the filter and, when the update is applied, the conditional accumulator (linearised
/// at the filter's pre-update state).
pub fn update_both<const M: usize>(
    eng: &mut Engine,
    cond: Option<&mut CondAcc>,
    nu: SVector<f64, M>,
    h: SMatrix<f64, M, DIM>,
    r: SMatrix<f64, M, M>,
    gate: Option<(f64, SMatrix<f64, M, M>)>,
) -> UpdateOutcome {
    let x_lin = eng.x;
    let o = eng.update(&nu, &h, &r, gate);
    if let (Some(c), UpdateOutcome::Applied(_)) = (cond, o) {
        c.update(&nu, &h, &r, &x_lin);
        c.follow(&eng.x);
    }
    o
}

/// A measurement linearised at a state: innovation, Jacobian and noise covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Linearised<const M: usize> {
    nu: SVector<f64, M>,
    h: SMatrix<f64, M, DIM>,
    r: SMatrix<f64, M, M>,
}

/// Roll, pitch and heading `z` (rad) with wrapped innovations.
fn attitude_measurement(x: &Vec12, z: [f64; 3], s: &SensorSetup) -> Linearised<3> {
    let mut h = SMatrix::<f64, 3, DIM>::zeros();
    h[(0, ROLL)] = 1.0;
    h[(1, PITCH)] = 1.0;
    h[(2, HEADING)] = 1.0;
    let nu = SVector::<f64, 3>::new(
        wrap_pi(z[0] - x[ROLL]),
        wrap_pi(z[1] - x[PITCH]),
        wrap_pi(z[2] - x[HEADING]),
    );
    let r = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::<f64, 3>::from(s.r_attitude));
    Linearised { nu, h, r }
}

/// DVL-frame velocity `z` (m/s); the variance grows with the speed (scale and heading bias).
fn dvl_measurement(x: &Vec12, z: [f64; 3], s: &SensorSetup) -> Linearised<3> {
    let (pred, h) = dvl_model(x, &s.body_from_dvl, &s.lever_dvl_m);
    let zv = Vector3::from(z);
    let var = s.r_dvl_white + s.r_dvl_speed2 * zv.norm_squared();
    let r = SMatrix::<f64, 3, 3>::identity() * var;
    Linearised {
        nu: zv - pred,
        h,
        r,
    }
}

/// Body-origin depth `z` (m).
fn depth_measurement(x: &Vec12, z: f64, s: &SensorSetup) -> Linearised<1> {
    let mut h = SMatrix::<f64, 1, DIM>::zeros();
    h[(0, D)] = 1.0;
    let nu = SVector::<f64, 1>::new(z - x[D]);
    let r = SMatrix::<f64, 1, 1>::new(s.r_depth);
    Linearised { nu, h, r }
}

/// USBL transponder position `z` in the site frame (m).
fn usbl_measurement(x: &Vec12, z: [f64; 3], s: &SensorSetup) -> Linearised<3> {
    let (pred, h) = lever_point_model(x, &s.lever_usbl_m);
    let r = SMatrix::<f64, 3, 3>::identity() * s.r_usbl;
    Linearised {
        nu: Vector3::from(z) - pred,
        h,
        r,
    }
}

/// An LBL range, linearised, or why it cannot be.
#[derive(Debug, Clone, Copy, PartialEq)]
enum LblMeasurement {
    /// The beacon index has no position or variance in the setup.
    UnknownBeacon,
    /// The transducer sits on the beacon: the range has no direction.
    Degenerate,
    /// The measurement and the variance its gate uses.
    Usable(Linearised<1>, SMatrix<f64, 1, 1>),
}

/// Range `range_m` (m) to beacon `beacon`.
fn lbl_measurement(x: &Vec12, beacon: u32, range_m: f64, s: &SensorSetup) -> LblMeasurement {
    let (Some(Some(b)), Some(&var), Some(&var_gate)) = (
        s.beacons_ned_m.get(beacon as usize),
        s.r_lbl.get(beacon as usize),
        s.r_lbl_gate.get(beacon as usize),
    ) else {
        return LblMeasurement::UnknownBeacon;
    };
    let Some((pred, h)) = range_model(x, &s.lever_lbl_m, b) else {
        return LblMeasurement::Degenerate;
    };
    let r = SMatrix::<f64, 1, 1>::new(var);
    let m = Linearised {
        nu: SVector::<f64, 1>::new(range_m - pred),
        h,
        r,
    };
    LblMeasurement::Usable(m, SMatrix::<f64, 1, 1>::new(var_gate))
}

/// Apply one measurement to the filter (and to the conditional accumulator when given).
pub fn apply(
    eng: &mut Engine,
    cond: Option<&mut CondAcc>,
    obs: &Obs,
    s: &SensorSetup,
    stats: &mut NavStats,
) {
    match *obs {
        Obs::Attitude(z) => {
            let m = attitude_measurement(&eng.x, z, s);
            let t = tally(update_both(eng, cond, m.nu, m.h, m.r, None));
            stats.attitude_used += t.0;
            stats.singular_updates += t.2;
        }
        Obs::Dvl(z) => {
            let m = dvl_measurement(&eng.x, z, s);
            let t = tally(update_both(eng, cond, m.nu, m.h, m.r, None));
            stats.dvl_used += t.0;
            stats.singular_updates += t.2;
        }
        Obs::Depth(z) => {
            let m = depth_measurement(&eng.x, z, s);
            let t = tally(update_both(eng, cond, m.nu, m.h, m.r, None));
            stats.depth_used += t.0;
            stats.singular_updates += t.2;
        }
        Obs::Usbl(z) => {
            let m = usbl_measurement(&eng.x, z, s);
            let gate = Some((s.gate_usbl, m.r));
            let t = tally(update_both(eng, cond, m.nu, m.h, m.r, gate));
            stats.usbl_used += t.0;
            stats.usbl_rejected += t.1;
            stats.singular_updates += t.2;
        }
        Obs::Lbl { beacon, range_m } => match lbl_measurement(&eng.x, beacon, range_m, s) {
            LblMeasurement::UnknownBeacon => stats.lbl_unknown_beacon += 1,
            LblMeasurement::Degenerate => stats.singular_updates += 1,
            LblMeasurement::Usable(m, var_gate) => {
                let gate = Some((s.gate_lbl, var_gate));
                let t = tally(update_both(eng, cond, m.nu, m.h, m.r, gate));
                stats.lbl_used += t.0;
                stats.lbl_rejected += t.1;
                stats.singular_updates += t.2;
            }
        },
        Obs::Custom(_) | Obs::Ping(_) | Obs::Slam(_) | Obs::Fix(_) => {}
    }
}

/// (applied, gated, singular) as counts.
fn tally(o: UpdateOutcome) -> (u64, u64, u64) {
    match o {
        UpdateOutcome::Applied(_) => (1, 0, 0),
        UpdateOutcome::Gated(_) => (0, 1, 0),
        UpdateOutcome::Singular => (0, 0, 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Mat12, ProcessNoise};
    use nalgebra::Matrix3;
    use seachange_core::state::{E, N};
    use std::f64::consts::PI;

    fn setup() -> SensorSetup {
        SensorSetup {
            body_from_dvl: Matrix3::identity(),
            lever_dvl_m: Vector3::zeros(),
            lever_usbl_m: Vector3::new(0.0, 0.0, -1.0),
            lever_lbl_m: Vector3::zeros(),
            beacons_ned_m: vec![Some(Vector3::new(30.0, 40.0, 0.0)), None],
            r_attitude: [1e-4, 2e-4, 3e-4],
            r_dvl_white: 0.01,
            r_dvl_speed2: 0.5,
            r_depth: 0.04,
            r_usbl: 4.0,
            r_lbl: vec![1.0, 1.0],
            r_lbl_gate: vec![0.5, 0.5],
            gate_usbl: 11.34,
            gate_lbl: 6.63,
        }
    }

    fn engine() -> Engine {
        Engine {
            x: Vec12::zeros(),
            p: Mat12::identity(),
            t: 0.0,
            noise: ProcessNoise::from_sigmas([0.1; 6]),
        }
    }

    #[test]
    fn attitude_innovations_wrap_across_pi() {
        let mut x = Vec12::zeros();
        x[HEADING] = -PI + 0.01;
        let m = attitude_measurement(&x, [0.1, -0.2, PI - 0.01], &setup());
        assert!((m.nu[2] + 0.02).abs() < 1e-12, "{}", m.nu[2]);
        assert!((m.nu[0] - 0.1).abs() < 1e-12 && (m.nu[1] + 0.2).abs() < 1e-12);
        assert_eq!(m.h.sum(), 3.0);
        assert_eq!(
            (m.h[(0, ROLL)], m.h[(1, PITCH)], m.h[(2, HEADING)]),
            (1.0, 1.0, 1.0)
        );
        assert_eq!(m.r, Matrix3::from_diagonal(&Vector3::new(1e-4, 2e-4, 3e-4)));
    }

    #[test]
    fn dvl_variance_grows_with_speed() {
        let mut x = Vec12::zeros();
        x[6] = 1.0;
        let m = dvl_measurement(&x, [3.0, 4.0, 0.0], &setup());
        // level, identity mount, no rates: the DVL sees the NED velocity
        assert!(
            (m.nu - Vector3::new(2.0, 4.0, 0.0)).norm() < 1e-12,
            "{}",
            m.nu
        );
        assert_eq!(m.r, Matrix3::identity() * (0.01 + 0.5 * 25.0));
    }

    #[test]
    fn depth_innovation_is_z_minus_d() {
        let mut x = Vec12::zeros();
        x[D] = 100.0;
        let m = depth_measurement(&x, 101.5, &setup());
        assert_eq!(m.nu[0], 1.5);
        assert_eq!(m.h[(0, D)], 1.0);
        assert_eq!(m.h.sum(), 1.0);
        assert_eq!(m.r[(0, 0)], 0.04);
    }

    #[test]
    fn usbl_innovation_removes_the_lever_arm() {
        let m = usbl_measurement(&Vec12::zeros(), [1.0, 2.0, 3.0], &setup());
        // transponder 1 m above the origin (down = −1)
        assert!(
            (m.nu - Vector3::new(1.0, 2.0, 4.0)).norm() < 1e-12,
            "{}",
            m.nu
        );
        assert_eq!((m.h[(0, N)], m.h[(1, E)], m.h[(2, D)]), (1.0, 1.0, 1.0));
        assert_eq!(m.r, Matrix3::identity() * 4.0);
    }

    #[test]
    fn lbl_measurement_knows_beacons_and_degenerate_geometry() {
        let s = setup();
        let x = Vec12::zeros();
        let LblMeasurement::Usable(m, gate) = lbl_measurement(&x, 0, 52.0, &s) else {
            panic!("beacon 0 is known");
        };
        assert!((m.nu[0] - 2.0).abs() < 1e-12, "{}", m.nu[0]);
        assert_eq!((m.r[(0, 0)], gate[(0, 0)]), (1.0, 0.5));
        assert_eq!(
            lbl_measurement(&x, 1, 5.0, &s),
            LblMeasurement::UnknownBeacon
        );
        assert_eq!(
            lbl_measurement(&x, 7, 5.0, &s),
            LblMeasurement::UnknownBeacon
        );
        let mut on = Vec12::zeros();
        on[N] = 30.0;
        on[E] = 40.0;
        assert_eq!(lbl_measurement(&on, 0, 5.0, &s), LblMeasurement::Degenerate);
    }

    #[test]
    fn apply_counts_used_gated_unknown_and_ignores_marks() {
        let s = setup();
        let mut eng = engine();
        let mut st = NavStats::default();
        apply(&mut eng, None, &Obs::Depth(0.5), &s, &mut st);
        assert_eq!(st.depth_used, 1);
        assert!(eng.x[D] > 0.0, "the update moved the depth");
        // a USBL fix 1 km away fails the gate and leaves the state alone
        let x = eng.x;
        apply(&mut eng, None, &Obs::Usbl([1000.0, 0.0, 0.0]), &s, &mut st);
        assert_eq!((st.usbl_used, st.usbl_rejected), (0, 1));
        assert_eq!(eng.x, x);
        let lbl = Obs::Lbl {
            beacon: 1,
            range_m: 5.0,
        };
        apply(&mut eng, None, &lbl, &s, &mut st);
        assert_eq!(st.lbl_unknown_beacon, 1);
        apply(&mut eng, None, &Obs::Ping(0), &s, &mut st);
        assert_eq!(eng.x, x);
        assert_eq!(st.singular_updates, 0);
    }

    #[test]
    fn tally_maps_outcomes_to_counts() {
        assert_eq!(tally(UpdateOutcome::Applied(1.0)), (1, 0, 0));
        assert_eq!(tally(UpdateOutcome::Gated(1.0)), (0, 1, 0));
        assert_eq!(tally(UpdateOutcome::Singular), (0, 0, 1));
    }
}
