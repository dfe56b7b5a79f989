#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Sensor error statistics against the configured σ (the session.toml [noise] values).

use nalgebra::Vector3;
use seachange_core::frames::{rot_z, wrap_pi};
use seachange_sim::sensors::{barometer_hpa, dvl_true_velocity, tide_m};
use seachange_sim::{Scenario, simulate_session};

fn sample_sigma(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

fn robust_sigma(v: &[f64]) -> f64 {
    let mut a: Vec<f64> = v.to_vec();
    a.sort_by(f64::total_cmp);
    let med = a[a.len() / 2];
    let mut d: Vec<f64> = a.iter().map(|x| (x - med).abs()).collect();
    d.sort_by(f64::total_cmp);
    1.4826 * d[d.len() / 2]
}

fn close(got: f64, want: f64, rel: f64, what: &str) {
    assert!(
        (got - want).abs() <= rel * want,
        "{what}: sample σ {got} vs configured {want}"
    );
}

#[test]
fn every_sensor_has_its_configured_noise_and_biases_go_to_truth() {
    let mut s = Scenario::builtin("demo").unwrap();
    let p = &mut s.sessions[1].pattern;
    p.lines = 3;
    p.line_length_m = 10.0;
    s.sessions[1].lbl = true;
    // More USBL/LBL samples for the statistics.
    s.sensors.rates.usbl_hz = 2.0;
    s.sensors.rates.lbl_hz = 1.0;
    let (b, truth) = simulate_session(&s, "pre-small", 9).unwrap();
    let tr = truth.dense.as_ref().unwrap();
    let n = &b.meta.noise;
    assert_eq!(*n, s.sensors.noise);
    let bias = &truth.biases;

    // Attitude.
    let (mut er, mut eh) = (Vec::new(), Vec::new());
    for i in 0..b.attitude.time_s.len() {
        let st = tr.state(b.attitude.time_s[i]);
        er.push(b.attitude.roll_deg[i] - st.rpy_rad[0].to_degrees());
        eh.push(wrap_pi(b.attitude.heading_deg[i].to_radians() - st.rpy_rad[2]).to_degrees());
    }
    close(sample_sigma(&er), n.roll_pitch_deg, 0.05, "roll");
    close(sample_sigma(&eh), n.heading_deg, 0.05, "heading");
    let mean_h = eh.iter().sum::<f64>() / eh.len() as f64;
    assert!(
        (mean_h - bias.heading_bias_deg).abs() < 0.01,
        "heading bias {mean_h}"
    );

    // DVL: measured − (1 + k) Rz(δ) v_true.
    let mis = rot_z(bias.dvl_misalignment_deg.to_radians());
    let mut ev = Vec::new();
    let mut locked = 0;
    for i in 0..b.dvl.time_s.len() {
        if !b.dvl.bottom_lock[i] {
            assert!(b.dvl.vx_mps[i].is_nan());
            continue;
        }
        locked += 1;
        let v = mis
            * dvl_true_velocity(tr, b.dvl.time_s[i], &b.meta.sensors.dvl)
            * (1.0 + bias.dvl_scale_error);
        let m = Vector3::new(b.dvl.vx_mps[i], b.dvl.vy_mps[i], b.dvl.vz_mps[i]);
        ev.extend((m - v).iter().copied());
    }
    assert!(locked > 100);
    close(sample_sigma(&ev), n.dvl_mps, 0.05, "dvl");

    // Depth: invert the pressure as the navigation does (TEOS-10 z_from_p), minus the bias.
    let lat = s.site.origin_lat_deg;
    let mut ed = Vec::new();
    for i in 0..b.depth.time_s.len() {
        let t = b.depth.time_s[i];
        let sea = b.depth.pressure_dbar[i] - barometer_hpa(&s.environment, t) / 100.0;
        let z = -gsw::conversions::z_from_p(sea, lat, 0.0, 0.0) - tide_m(&s.environment, t);
        let st = tr.state(t);
        let r =
            seachange_core::frames::rotation_from_rpy(st.rpy_rad[0], st.rpy_rad[1], st.rpy_rad[2]);
        let lever = r * Vector3::from(b.meta.sensors.depth.lever_arm_m);
        ed.push(z - (st.pos_m[2] + lever.z));
    }
    let mean_d = ed.iter().sum::<f64>() / ed.len() as f64;
    close(sample_sigma(&ed), n.depth_m, 0.1, "depth");
    assert!(
        (mean_d - bias.depth_bias_m).abs() < 0.005,
        "depth bias {mean_d} vs {}",
        bias.depth_bias_m
    );

    // USBL (robust σ: outliers present).
    let u = b.usbl.as_ref().unwrap();
    let frame =
        seachange_core::geodesy::LocalFrame::new(s.site.origin_lat_deg, s.site.origin_lon_deg);
    let mut eu = Vec::new();
    for i in 0..u.time_s.len() {
        let st = tr.state(u.time_s[i]);
        let r =
            seachange_core::frames::rotation_from_rpy(st.rpy_rad[0], st.rpy_rad[1], st.rpy_rad[2]);
        let l = r * Vector3::from(b.meta.sensors.usbl.lever_arm_m);
        let ned = frame.to_ned(u.lat_deg[i], u.lon_deg[i], u.depth_m[i]);
        eu.push(ned[0] - st.pos_m[0] - l.x - bias.usbl_bias_ned_m[0]);
        eu.push(ned[1] - st.pos_m[1] - l.y - bias.usbl_bias_ned_m[1]);
    }
    close(robust_sigma(&eu), n.usbl_m, 0.12, "usbl");
    assert!(bias.usbl_outliers > 0);

    // LBL ranges to the TRUE beacons (robust σ).
    let lb = b.lbl.as_ref().unwrap();
    let mut el = Vec::new();
    for i in 0..lb.time_s.len() {
        let st = tr.state(lb.time_s[i]);
        let r =
            seachange_core::frames::rotation_from_rpy(st.rpy_rad[0], st.rpy_rad[1], st.rpy_rad[2]);
        let l = r * Vector3::from(b.meta.sensors.lbl.lever_arm_m);
        let p = Vector3::from(st.pos_m) + l;
        let bt = truth
            .beacons
            .iter()
            .find(|x| x.id == lb.beacon_ids[lb.beacon[i] as usize])
            .unwrap();
        el.push(lb.range_m[i] - (p - Vector3::from(bt.true_ned_m)).norm());
    }
    close(robust_sigma(&el), n.lbl_m, 0.1, "lbl");
}

#[test]
fn noise_free_dvl_dead_reckoning_reproduces_the_true_track() {
    // With all DVL/attitude errors off, integrating R (M v_dvl − ω × r) must follow the truth:
    // this checks that the DVL model and the trajectory's velocities/rates are consistent.
    let mut s = Scenario::builtin("demo").unwrap();
    let p = &mut s.sessions[1].pattern;
    p.lines = 2;
    p.line_length_m = 10.0;
    s.sensors.noise.dvl_mps = 0.0;
    let e = &mut s.sensors.errors;
    e.dvl_scale_error = 0.0;
    e.dvl_misalignment_deg = 0.0;
    e.dvl_dropouts_per_hour = 0.0;
    let (b, truth) = simulate_session(&s, "pre-small", 4).unwrap();
    let tr = truth.dense.as_ref().unwrap();
    let m = seachange_core::frames::rotation_from_rpy_deg(b.meta.sensors.dvl.mount_rpy_deg);
    let lever = Vector3::from(b.meta.sensors.dvl.lever_arm_m);
    let world_v = |i: usize| {
        let t = b.dvl.time_s[i];
        let st = tr.state(t);
        let r =
            seachange_core::frames::rotation_from_rpy(st.rpy_rad[0], st.rpy_rad[1], st.rpy_rad[2]);
        let w = seachange_core::frames::euler_rates_to_body_omega(st.rpy_rad[0], st.rpy_rad[1])
            * Vector3::from(st.rates_rps);
        let v = Vector3::new(b.dvl.vx_mps[i], b.dvl.vy_mps[i], b.dvl.vz_mps[i]);
        r * (m * v - w.cross(&lever))
    };
    let first = tr.state(b.dvl.time_s[0]);
    let mut pos = Vector3::from(first.pos_m);
    let mut path = 0.0;
    let mut worst: f64 = 0.0;
    for i in 1..b.dvl.time_s.len() {
        let dt = b.dvl.time_s[i] - b.dvl.time_s[i - 1];
        let step = (world_v(i - 1) + world_v(i)) * 0.5 * dt;
        pos += step;
        path += step.norm();
        let t = Vector3::from(tr.state(b.dvl.time_s[i]).pos_m);
        worst = worst.max((pos - t).norm());
    }
    assert!(path > 20.0);
    // Trapezoid at 5 Hz over the turns: well under a centimetre.
    assert!(worst < 0.01, "DR drift {worst} m over {path} m");
}
