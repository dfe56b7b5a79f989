//! A small deterministic synthetic [`Bundle`] (a few seconds of a dive) for tests, examples
//! and other crates' tests. Every series is valid, so reading it back yields no warnings; values are non-round so that round trips exercise full precision.

use crate::types::*;

/// Start time of the sample, UTC s.
pub const T0: f64 = 1_700_000_000.123_456_7;

/// A small valid bundle: 5 s of attitude (10 Hz), DVL (5 Hz, two samples without bottom
/// lock), depth (2 Hz), USBL, LBL (beacons `A`, `B`), 20 pings of up to 16 beams, tide,
/// barometer and a CTD profile.
pub fn small_bundle() -> Bundle {
    let (usbl, lbl) = sample_acoustic();
    Bundle {
        meta: sample_meta(),
        attitude: sample_attitude(),
        dvl: sample_dvl(),
        depth: sample_depth(),
        usbl: Some(usbl),
        lbl: Some(lbl),
        pings: sample_pings(),
        tide: Some(Tide {
            time_s: vec![T0 - 600.0, T0 + 600.0],
            height_m: vec![0.231, 0.244],
        }),
        barometer: Some(Barometer {
            time_s: vec![T0 - 600.0, T0 + 600.0],
            pressure_hpa: vec![1013.25, 1012.8],
        }),
        ctd: Some(Ctd {
            pressure_dbar: vec![0.0, 500.0, 1000.0, 1400.0],
            temperature_c: vec![26.5, 9.1, 5.2, 4.4],
            salinity_psu: vec![36.2, 35.0, 34.95, 34.97],
        }),
        warnings: Vec::new(),
    }
}

/// The session metadata: the example ROV, 16 beams over 90°, LBL beacons `A` and `B`.
fn sample_meta() -> SessionMeta {
    SessionMeta {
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
    }
}

/// 5 s of attitude at 10 Hz.
fn sample_attitude() -> Attitude {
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
    attitude
}

/// 5 s of DVL at 5 Hz; samples 3 and 4 without bottom lock (NaN velocities).
fn sample_dvl() -> Dvl {
    let f = |i: usize| i as f64;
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
    dvl
}

/// 5 s of depth at 2 Hz.
fn sample_depth() -> Depth {
    let f = |i: usize| i as f64;
    let mut depth = Depth::default();
    for i in 0..10 {
        depth.time_s.push(T0 + 0.5 * f(i) + 0.031);
        depth.pressure_dbar.push(1340.123 + 0.01 * f(i) / 3.0);
    }
    depth
}

/// Two USBL fixes and six LBL ranges alternating between beacons `A` and `B`.
fn sample_acoustic() -> (Usbl, Lbl) {
    let f = |i: usize| i as f64;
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
    (usbl, lbl)
}

/// 20 pings at 4 Hz of 16 beams over ±45°; the outermost beam is missing on every third ping.
fn sample_pings() -> Pings {
    let f = |i: usize| i as f64;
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
    pings
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sample_holds_what_its_doc_says() {
        let b = small_bundle();
        assert_eq!(b.attitude.time_s.len(), 50);
        assert_eq!(b.dvl.time_s.len(), 25);
        let unlocked: Vec<usize> = (0..25).filter(|&i| !b.dvl.bottom_lock[i]).collect();
        assert_eq!(unlocked, vec![3, 4]);
        assert!(b.dvl.vx_mps[3].is_nan() && b.dvl.vz_mps[4].is_nan() && !b.dvl.vy_mps[5].is_nan());
        assert_eq!(b.depth.time_s.len(), 10);
        b.pings.check_layout().unwrap();
        assert_eq!(b.pings.len(), 20);
        // 7 of the 20 pings (0, 3, ..., 18) lack beam 15.
        assert_eq!(b.pings.soundings(), 20 * 16 - 7);
        assert_eq!(b.pings.range_of(0).len(), 15);
        let lbl = b.lbl.as_ref().unwrap();
        assert_eq!(lbl.beacon, vec![0, 1, 0, 1, 0, 1]);
        assert_eq!(b.meta.lbl.beacons.len(), lbl.beacon_ids.len());
        assert_eq!(b.attitude.time_s[0], T0);
    }
}
