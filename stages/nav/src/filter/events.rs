//! The merged, time-sorted measurement stream of a bundle: one [`Event`] per usable sample of
//! attitude, DVL and depth (dead reckoning), plus USBL fixes and LBL ranges in aided mode, and
//! the output marks (pings, SLAM times, georeferencing fixes) the callers add.
//!
//! Samples that cannot be used (non-finite values, DVL without bottom lock or above the speed
//! limit, ranges to beacons missing from session.toml) are counted in [`NavStats`] instead.

use super::NavStats;
use crate::depth::DepthSolution;
use crate::{Mode, NavParams};
use seachange_core::geodesy::LocalFrame;
use seachange_survey::types::Usbl;
use seachange_survey::{Attitude, BeaconSpec, Bundle, Dvl, Lbl};

/// One measurement (or output mark) of the merged, time-sorted stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obs {
    /// Roll, pitch, heading, rad.
    Attitude([f64; 3]),
    /// DVL-frame velocity, m/s.
    Dvl([f64; 3]),
    /// Body-origin depth, m.
    Depth(f64),
    /// USBL transponder position in the site frame, m.
    Usbl([f64; 3]),
    /// Range to LBL beacon (index into the beacon table), m.
    Lbl {
        /// Beacon index.
        beacon: u32,
        /// Range, m.
        range_m: f64,
    },
    /// A measurement supplied by the caller's update function (tests, other models).
    Custom(u32),
    /// Output the state at this time (ping index).
    Ping(u32),
    /// A SLAM time (index into the SLAM times).
    Slam(u32),
    /// A USBL fix time used to georeference the DR track (index into the fixes).
    Fix(u32),
}

impl Obs {
    fn rank(&self) -> u8 {
        match self {
            Obs::Ping(_) | Obs::Slam(_) | Obs::Fix(_) => 1,
            _ => 0,
        }
    }
}

/// A time-stamped [`Obs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Time, s.
    pub t: f64,
    /// What.
    pub obs: Obs,
}

/// Sort events by time; measurements before marks at equal times; otherwise stable.
pub fn sort_events(ev: &mut [Event]) {
    ev.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.obs.rank().cmp(&b.obs.rank())));
}

/// How the USBL fixes enter the event stream.
#[derive(Debug, Clone, Copy, Default)]
pub struct UsblInput<'a> {
    /// Per USBL record: `false` to leave it out (pre-screened); missing entries count as kept.
    pub keep: &'a [bool],
    /// Horizontal shift added to every fix, m (north, east): zero except when measuring the
    /// solution's sensitivity to a common USBL bias.
    pub shift_ne_m: [f64; 2],
}

impl UsblInput<'_> {
    /// Fix `i` in the site frame, shifted.
    pub fn fix_ned(&self, frame: &LocalFrame, u: &Usbl, i: usize) -> [f64; 3] {
        let mut ned = frame.to_ned(u.lat_deg[i], u.lon_deg[i], u.depth_m[i]);
        ned[0] += self.shift_ne_m[0];
        ned[1] += self.shift_ne_m[1];
        ned
    }
}

/// The merged event stream of a bundle (dead-reckoning sensors, plus USBL/LBL in aided mode).
pub fn build_events(
    bundle: &Bundle,
    frame: &LocalFrame,
    depth: &DepthSolution,
    params: &NavParams,
    mode: Mode,
    usbl: UsblInput<'_>,
    stats: &mut NavStats,
) -> Vec<Event> {
    let a = &bundle.attitude;
    let d = &bundle.dvl;
    let mut ev = Vec::with_capacity(a.time_s.len() + d.time_s.len() + depth.time_s.len() + 16);
    attitude_events(a, &mut ev, stats);
    dvl_events(d, params.dvl_max_speed_mps, &mut ev, stats);
    depth_events(depth, &mut ev);
    if mode == Mode::Aided {
        if let Some(u) = &bundle.usbl {
            usbl_events(u, frame, usbl, &mut ev);
        }
        if let Some(l) = &bundle.lbl {
            lbl_events(l, &bundle.meta.lbl.beacons, &mut ev, stats);
        }
    }
    ev
}

/// Attitude samples (degrees → radians); a sample with a non-finite time or angle is dropped
/// and counted.
fn attitude_events(a: &Attitude, ev: &mut Vec<Event>, stats: &mut NavStats) {
    let na = a
        .time_s
        .len()
        .min(a.roll_deg.len())
        .min(a.pitch_deg.len())
        .min(a.heading_deg.len());
    for i in 0..na {
        let v = [a.roll_deg[i], a.pitch_deg[i], a.heading_deg[i]];
        if a.time_s[i].is_finite() && v.iter().all(|x| x.is_finite()) {
            ev.push(Event {
                t: a.time_s[i],
                obs: Obs::Attitude(v.map(f64::to_radians)),
            });
        } else {
            stats.attitude_dropped += 1;
        }
    }
}

/// DVL velocities with bottom lock and every component within `max_speed_mps`; records the
/// longest interval between used velocities.
fn dvl_events(d: &Dvl, max_speed_mps: f64, ev: &mut Vec<Event>, stats: &mut NavStats) {
    let mut last_dvl: Option<f64> = None;
    let nd = d
        .time_s
        .len()
        .min(d.vx_mps.len())
        .min(d.vy_mps.len())
        .min(d.vz_mps.len());
    for i in 0..nd {
        let v = [d.vx_mps[i], d.vy_mps[i], d.vz_mps[i]];
        let t = d.time_s[i];
        let lock = d.bottom_lock.get(i).copied().unwrap_or(false);
        if !lock || !t.is_finite() || v.iter().any(|x| !x.is_finite()) {
            stats.dvl_no_bottom_lock += 1;
            continue;
        }
        if v.iter().any(|x| x.abs() > max_speed_mps) {
            stats.dvl_too_fast += 1;
            continue;
        }
        if let Some(l) = last_dvl {
            stats.longest_dvl_gap_s = stats.longest_dvl_gap_s.max(t - l);
        }
        last_dvl = Some(t);
        ev.push(Event {
            t,
            obs: Obs::Dvl(v),
        });
    }
}

/// Every body-origin depth of the depth series.
fn depth_events(depth: &DepthSolution, ev: &mut Vec<Event>) {
    for (t, z) in depth.time_s.iter().zip(&depth.depth_m) {
        ev.push(Event {
            t: *t,
            obs: Obs::Depth(*z),
        });
    }
}

/// The USBL fixes kept by `usbl` (shifted, in the site frame) with finite time and position.
fn usbl_events(u: &Usbl, frame: &LocalFrame, usbl: UsblInput<'_>, ev: &mut Vec<Event>) {
    let nu = u
        .time_s
        .len()
        .min(u.lat_deg.len())
        .min(u.lon_deg.len())
        .min(u.depth_m.len());
    for i in 0..nu {
        if !usbl.keep.get(i).copied().unwrap_or(true) {
            continue;
        }
        let ned = usbl.fix_ned(frame, u, i);
        if u.time_s[i].is_finite() && ned.iter().all(|x| x.is_finite()) {
            ev.push(Event {
                t: u.time_s[i],
                obs: Obs::Usbl(ned),
            });
        }
    }
}

/// LBL ranges with finite time and range to beacons listed in `beacons` (session.toml);
/// ranges to other beacons are counted.
fn lbl_events(l: &Lbl, beacons: &[BeaconSpec], ev: &mut Vec<Event>, stats: &mut NavStats) {
    let nl = l.time_s.len().min(l.beacon.len()).min(l.range_m.len());
    for i in 0..nl {
        let b = l.beacon[i];
        let known = l.beacon_ids.get(b as usize).is_some()
            && beacons
                .iter()
                .any(|s| Some(&s.id) == l.beacon_ids.get(b as usize));
        if !known {
            stats.lbl_unknown_beacon += 1;
            continue;
        }
        if l.time_s[i].is_finite() && l.range_m[i].is_finite() {
            ev.push(Event {
                t: l.time_s[i],
                obs: Obs::Lbl {
                    beacon: b,
                    range_m: l.range_m[i],
                },
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_follow_measurements_at_equal_times_and_ties_stay_stable() {
        let mut ev = vec![
            Event {
                t: 2.0,
                obs: Obs::Ping(0),
            },
            Event {
                t: 2.0,
                obs: Obs::Depth(1.0),
            },
            Event {
                t: 1.0,
                obs: Obs::Slam(0),
            },
            Event {
                t: 2.0,
                obs: Obs::Depth(2.0),
            },
        ];
        sort_events(&mut ev);
        let obs: Vec<Obs> = ev.iter().map(|e| e.obs).collect();
        assert_eq!(
            obs,
            [Obs::Slam(0), Obs::Depth(1.0), Obs::Depth(2.0), Obs::Ping(0)]
        );
    }

    #[test]
    fn attitude_samples_are_converted_and_bad_ones_counted() {
        let a = Attitude {
            time_s: vec![0.0, f64::NAN, 2.0, 3.0],
            roll_deg: vec![180.0, 0.0, f64::INFINITY, 0.0],
            pitch_deg: vec![90.0, 0.0, 0.0, 0.0],
            heading_deg: vec![-90.0, 0.0, 0.0],
        };
        let mut ev = Vec::new();
        let mut st = NavStats::default();
        attitude_events(&a, &mut ev, &mut st);
        // the fourth sample has no heading: the shortest column bounds the series
        assert_eq!(st.attitude_dropped, 2);
        assert_eq!(ev.len(), 1);
        let h = std::f64::consts::FRAC_PI_2;
        assert_eq!(
            ev[0],
            Event {
                t: 0.0,
                obs: Obs::Attitude([2.0 * h, h, -h]),
            }
        );
    }

    #[test]
    fn dvl_without_lock_or_too_fast_is_counted_and_gaps_measured() {
        let d = Dvl {
            time_s: vec![0.0, 1.0, 2.0, 3.0, 7.0],
            vx_mps: vec![0.1, 0.1, 9.0, f64::NAN, 0.2],
            vy_mps: vec![0.0; 5],
            vz_mps: vec![0.0; 5],
            bottom_lock: vec![true, false, true, true, true],
        };
        let mut ev = Vec::new();
        let mut st = NavStats::default();
        dvl_events(&d, 2.0, &mut ev, &mut st);
        assert_eq!(st.dvl_no_bottom_lock, 2, "no lock, NaN");
        assert_eq!(st.dvl_too_fast, 1);
        assert_eq!(st.longest_dvl_gap_s, 7.0);
        let t: Vec<f64> = ev.iter().map(|e| e.t).collect();
        assert_eq!(t, [0.0, 7.0]);
        assert_eq!(ev[1].obs, Obs::Dvl([0.2, 0.0, 0.0]));
    }

    #[test]
    fn depth_events_follow_the_depth_series() {
        let depth = DepthSolution {
            time_s: vec![1.0, 2.0],
            depth_m: vec![10.0, 11.0],
            ..DepthSolution::default()
        };
        let mut ev = Vec::new();
        depth_events(&depth, &mut ev);
        assert_eq!(
            ev,
            [
                Event {
                    t: 1.0,
                    obs: Obs::Depth(10.0)
                },
                Event {
                    t: 2.0,
                    obs: Obs::Depth(11.0)
                }
            ]
        );
    }

    #[test]
    fn usbl_fixes_honour_keep_and_shift() {
        let frame = LocalFrame::new(10.0, 20.0);
        let u = Usbl {
            time_s: vec![5.0, 6.0, 7.0, f64::NAN],
            lat_deg: vec![10.0; 4],
            lon_deg: vec![20.0; 4],
            depth_m: vec![100.0; 4],
        };
        let input = UsblInput {
            keep: &[true, false],
            shift_ne_m: [1.5, -2.0],
        };
        let mut ev = Vec::new();
        usbl_events(&u, &frame, input, &mut ev);
        // record 1 is left out; record 2 is beyond `keep` (kept); record 3 has no time
        let t: Vec<f64> = ev.iter().map(|e| e.t).collect();
        assert_eq!(t, [5.0, 7.0]);
        let origin = frame.to_ned(10.0, 20.0, 100.0);
        assert_eq!(
            ev[0].obs,
            Obs::Usbl([origin[0] + 1.5, origin[1] - 2.0, origin[2]])
        );
    }

    #[test]
    fn lbl_ranges_to_unlisted_beacons_are_counted() {
        let l = Lbl {
            beacon_ids: vec!["A".into(), "B".into()],
            time_s: vec![1.0, 2.0, 3.0, 4.0],
            beacon: vec![0, 1, 5, 0],
            range_m: vec![10.0, 20.0, 30.0, f64::NAN],
        };
        let spec = BeaconSpec {
            id: "A".into(),
            lat_deg: 0.0,
            lon_deg: 0.0,
            depth_m: 0.0,
            sigma_m: 1.0,
            depth_sigma_m: None,
        };
        let mut ev = Vec::new();
        let mut st = NavStats::default();
        lbl_events(&l, &[spec], &mut ev, &mut st);
        // "B" is not in session.toml, index 5 has no id; the NaN range is dropped silently
        assert_eq!(st.lbl_unknown_beacon, 2);
        assert_eq!(
            ev,
            [Event {
                t: 1.0,
                obs: Obs::Lbl {
                    beacon: 0,
                    range_m: 10.0
                }
            }]
        );
    }
}
