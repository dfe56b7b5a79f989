//! A small deterministic synthetic [`Bundle`] (a few seconds of a dive) for tests, examples
//! and other crates' tests. Every series is valid, so reading it back yields no warnings; values are non-round so that round trips exercise full precision.

use crate::types::*;

/// Start time of the sample, UTC s.
pub const T0: f64 = 1_700_000_000.123_456_7;

/// A small valid bundle: 5 s of attitude (10 Hz), DVL (5 Hz, two samples without bottom
/// lock), depth (2 Hz), USBL, LBL (beacons `A`, `B`), 20 pings of up to 16 beams, tide,
/// barometer and a CTD profile.
pub fn small_bundle() -> Bundle {
    let meta = SessionMeta {
        name: "sample".into(),
        vehicle: Some("rov".into()),
        sensors: Sensors::example_rov(),
        sonar: SonarInfo {
            beams: 16,
            fov_deg: 90.0,
        },
        noise: Noise::default(),
        lbl: LblSection {
            beacons: vec![
                BeaconSpec {
                    id: "A".into(),
                    lat_deg: 27.5203,
                    lon_deg: -93.4711,
                    depth_m: 1325.5,
                    sigma_m: 5.0,
                    depth_sigma_m: None,
                },
                BeaconSpec {
                    id: "B".into(),
                    lat_deg: 27.5211,
                    lon_deg: -93.4702,
                    depth_m: 1327.25,
                    sigma_m: 3.0,
                    depth_sigma_m: None,
                },
            ],
        },
    };
    let f = |i: usize| i as f64;
    let mut attitude = Attitude::default();
    for i in 0..50 {
        attitude.time_s.push(T0 + 0.1 * f(i));
        attitude.roll_deg.push(1.5 * (0.3 * f(i)).sin());
        attitude.pitch_deg.push(-0.7 + 0.25 * (0.2 * f(i)).cos());
        attitude
            .heading_deg
            .push(90.0 + 3.0 * (0.05 * f(i)).sin() / 7.0);
    }
    let mut dvl = Dvl::default();
    for i in 0..25 {
        let lock = !(i == 3 || i == 4);
        dvl.time_s.push(T0 + 0.2 * f(i) + 0.013);
        let v = |x: f64| if lock { x } else { f64::NAN };
        dvl.vx_mps.push(v(0.15 + 0.01 * (0.1 * f(i)).sin()));
        dvl.vy_mps.push(v(-0.02 + 0.003 * f(i) / 9.0));
        dvl.vz_mps.push(v(0.001 * (f(i) / 3.0).cos()));
        dvl.bottom_lock.push(lock);
    }
    let mut depth = Depth::default();
    for i in 0..10 {
        depth.time_s.push(T0 + 0.5 * f(i) + 0.031);
        depth.pressure_dbar.push(1340.123 + 0.01 * f(i) / 3.0);
    }
    let usbl = Usbl {
        time_s: vec![T0 + 0.7, T0 + 2.7],
        lat_deg: vec![27.520_712_3, 27.520_714_9],
        lon_deg: vec![-93.470_633_1, -93.470_631_7],
        depth_m: vec![1320.4, 1320.45],
    };
    let mut lbl = Lbl {
        beacon_ids: vec!["A".into(), "B".into()],
        ..Lbl::default()
    };
    for i in 0..6 {
        lbl.time_s.push(T0 + 0.8 * f(i) + 0.05);
        lbl.beacon.push((i % 2) as u32);
        lbl.range_m.push(85.0 + 0.37 * f(i) + 12.5 * f(i % 2));
    }
    let mut pings = Pings::default();
    pings.ping_start.push(0);
    for p in 0..20 {
        pings.ping_time_s.push(T0 + 0.25 * f(p) + 0.007);
        for b in 0..16u32 {
            // Swath-edge dropouts: the outermost beam is missing on every third ping.
            if b == 15 && p % 3 == 0 {
                continue;
            }
            let a = -45.0 + 90.0 * f(b as usize) / 15.0;
            pings.beam.push(b);
            pings.angle_deg.push(a as f32);
            let r = 4.0 / (a.to_radians().cos()) + 0.01 * (f(p) + f(b as usize)).sin();
            pings.range_m.push(r as f32);
        }
        pings.ping_start.push(pings.beam.len() as u32);
    }
    let tide = Tide {
        time_s: vec![T0 - 600.0, T0 + 600.0],
        height_m: vec![0.231, 0.244],
    };
    let barometer = Barometer {
        time_s: vec![T0 - 600.0, T0 + 600.0],
        pressure_hpa: vec![1013.25, 1012.8],
    };
    let ctd = Ctd {
        pressure_dbar: vec![0.0, 500.0, 1000.0, 1400.0],
        temperature_c: vec![26.5, 9.1, 5.2, 4.4],
        salinity_psu: vec![36.2, 35.0, 34.95, 34.97],
    };
    Bundle {
        meta,
        attitude,
        dvl,
        depth,
        usbl: Some(usbl),
        lbl: Some(lbl),
        pings,
        tide: Some(tide),
        barometer: Some(barometer),
        ctd: Some(ctd),
        warnings: Vec::new(),
    }
}
