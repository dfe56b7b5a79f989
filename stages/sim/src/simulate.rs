//! One session end to end: terrain rasters, trajectory, sensors, pings, truth.

use crate::error::SimError;
use crate::multibeam;
use crate::scenario::{Scenario, SessionSpec};
use crate::sensor_records::{BeaconPositions, simulate_sensors};
use crate::terrain::TerrainModel;
use crate::texture::mix64;
use crate::trajectory::{TruthTrajectory, pattern_path, simulate_trajectory};
use crate::truth::{BeaconTruth, TRUTH_FORMAT, Truth, TruthMeta};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use seachange_core::geodesy::LocalFrame;
use seachange_core::grid::{Grid, GridSpec};
use seachange_core::navtable::NavTable;
use seachange_survey::{BeaconSpec, Bundle, LblSection, PingFormat, Pings, SessionMeta, SonarInfo};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What [`simulate_to_dir`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSummary {
    /// Scenario name.
    pub scenario: String,
    /// Session name.
    pub session: String,
    /// Epoch.
    pub epoch: String,
    /// Seed.
    pub seed: u64,
    /// Pings written.
    pub pings: u64,
    /// Soundings written.
    pub soundings: u64,
    /// Session duration, s.
    pub duration_s: f64,
    /// Bundle folder.
    pub bundle_dir: String,
    /// Wall time of the simulation (excluding writing), s.
    pub simulate_s: f64,
    /// Wall time of writing, s.
    pub write_s: f64,
}

/// Seed of a session: the user seed mixed with an FNV-1a hash of the session name, so sessions
/// simulated with the same seed are independent.
fn session_seed(seed: u64, session: &str) -> u64 {
    let h = session.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    mix64(seed ^ h)
}

/// RNG stream `k` of a session's seed (stream 1: trajectory; the sensors' in
/// [`crate::sensor_records`]).
pub(crate) fn stream(seed: u64, session: &str, k: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(session_seed(seed, session));
    rng.set_stream(k);
    rng
}

/// The terrain raster spec covering a session's sonar footprint.
pub fn session_grid_spec(scenario: &Scenario, session: &str) -> Result<GridSpec, SimError> {
    let spec = scenario.session(session)?;
    let p = &spec.pattern;
    let b = pattern_path(p).bbox();
    let sonar = &scenario.sensors.sonar;
    let reach = (p.altitude_m + 1.5) * (0.5 * sonar.fov_deg + 8.0).to_radians().tan().abs();
    let margin = reach.min(sonar.max_range_m) + 2.5;
    let cell = scenario.site.cell_m;
    let mut g = GridSpec::covering(
        b[0] - margin,
        b[1] - margin,
        b[2] + margin,
        b[3] + margin,
        cell,
    );
    // Snap the corner to a short decimal so the spec survives JSON text exactly.
    g.north0_m = (g.north0_m * 1e9).round() / 1e9;
    g.east0_m = (g.east0_m * 1e9).round() / 1e9;
    if g.len() > 400_000_000 {
        return Err(SimError::sim(
            session,
            format!(
                "the terrain raster would have {} cells; use a larger site.cell_m",
                g.len()
            ),
        ));
    }
    Ok(g)
}

/// Simulate one session in memory: the bundle (as ingest would produce it) and its truth.
pub fn simulate_session(
    scenario: &Scenario,
    session: &str,
    seed: u64,
) -> Result<(Bundle, Truth), SimError> {
    let spec = scenario.session(session)?.clone();
    let epoch_index = scenario
        .epoch_index(&spec.epoch)
        .ok_or_else(|| SimError::sim(session, format!("unknown epoch `{}`", spec.epoch)))?;
    let grid = session_grid_spec(scenario, session)?;
    let terrains = epoch_rasters(scenario, grid);
    let terrain = crate::terrain::Terrain {
        grid: terrains
            .get(epoch_index)
            .map(|(_, g)| g.clone())
            .ok_or_else(|| SimError::sim(session, "epoch raster missing"))?,
    };
    let model = TerrainModel::new(scenario, epoch_index);

    let mut rng_traj = stream(seed, session, 1);
    let tr = simulate_trajectory(scenario, session, &terrain, &mut rng_traj)?;
    let frame = LocalFrame::new(scenario.site.origin_lat_deg, scenario.site.origin_lon_deg);
    let mut records = simulate_sensors(scenario, &spec, seed, &tr, &model, &frame)?;

    let times = ping_times(tr.start_time_s, tr.end_time_s(), spec.ping_rate_hz);
    let (pings, spikes) = simulate_pings(scenario, session, seed, &tr, &terrain, &times)?;
    records.biases.range_spikes = spikes;
    let trajectory = true_trajectory(&tr, &pings.ping_time_s);
    let lbl_meta = if records.lbl.is_some() {
        beacon_meta(
            &records.beacons,
            &frame,
            scenario.sensors.errors.beacon_sigma_m,
        )
    } else {
        Vec::new()
    };
    let truth_meta = truth_meta(scenario, &spec, seed, &tr, &pings, grid.cell_m);
    let changes = epoch_changes(&terrains, grid);
    let bundle = Bundle {
        meta: session_meta(scenario, session, lbl_meta),
        attitude: records.attitude,
        dvl: records.dvl,
        depth: records.depth,
        usbl: records.usbl,
        lbl: records.lbl,
        pings,
        tide: Some(records.tide),
        barometer: Some(records.barometer),
        ctd: None,
        warnings: Vec::new(),
    };
    let truth = Truth {
        meta: truth_meta,
        biases: records.biases,
        trajectory,
        terrains,
        changes,
        beacons: records
            .beacons
            .into_iter()
            .map(|(id, t, g)| BeaconTruth {
                id,
                true_ned_m: t,
                given_ned_m: g,
            })
            .collect(),
        dense: Some(tr),
    };
    Ok((bundle, truth))
}

/// The multibeam pings at `times` over the session's epoch `terrain` and their spike count
/// (the pings' RNG is seeded from the session seed); an error when no ping saw the seafloor.
fn simulate_pings(
    scenario: &Scenario,
    session: &str,
    seed: u64,
    tr: &TruthTrajectory,
    terrain: &crate::terrain::Terrain,
    times: &[f64],
) -> Result<(Pings, u64), SimError> {
    let s = &scenario.sensors;
    let (pings, spikes) = multibeam::pings(
        tr,
        terrain,
        times,
        &s.sonar,
        &s.mounts.sonar,
        s.noise.range_m,
        &s.errors,
        mix64(session_seed(seed, session) ^ 0x50_4E47),
    );
    if pings.is_empty() {
        return Err(SimError::sim(
            session,
            "the multibeam saw no seafloor (altitude above max_range_m?)",
        ));
    }
    Ok((pings, spikes))
}

/// Rasters of every epoch on the session's grid, f32-rounded (identical to the truth files),
/// each named by its epoch.
fn epoch_rasters(scenario: &Scenario, grid: GridSpec) -> Vec<(String, Grid<f64>)> {
    let mut terrains: Vec<(String, Grid<f64>)> = Vec::with_capacity(scenario.epochs.len());
    for (k, e) in scenario.epochs.iter().enumerate() {
        let mut t = TerrainModel::new(scenario, k).rasterize(grid).grid;
        t.data.iter_mut().for_each(|v| *v = f64::from(*v as f32));
        terrains.push((e.name.clone(), t));
    }
    terrains
}

/// Ping times of a session from `t0` to `t1`: from `t0 + 0.5` s at `rate_hz`, as many as fit
/// in `t1 − t0 − 1` s.
fn ping_times(t0: f64, t1: f64, rate_hz: f64) -> Vec<f64> {
    let n_pings = ((t1 - t0 - 1.0) * rate_hz).floor().max(0.0) as usize;
    (0..n_pings)
        .map(|k| t0 + 0.5 + k as f64 / rate_hz)
        .collect()
}

/// The true pose at each ping time (velocity columns zero).
fn true_trajectory(tr: &TruthTrajectory, ping_time_s: &[f64]) -> NavTable {
    let mut trajectory = NavTable::default();
    for &t in ping_time_s {
        let s = tr.state(t);
        trajectory.push(t, s.pos_m, s.rpy_rad, [0.0; 3]);
    }
    trajectory
}

/// The beacons as session.toml gives them: their perturbed (given) positions in geodetic
/// coordinates, horizontal σ `sigma_m` and depth σ a third of it.
fn beacon_meta(beacons: &BeaconPositions, frame: &LocalFrame, sigma_m: f64) -> Vec<BeaconSpec> {
    beacons
        .iter()
        .map(|(id, _, g)| {
            let geo = frame.to_geodetic(*g);
            BeaconSpec {
                id: id.clone(),
                lat_deg: geo[0],
                lon_deg: geo[1],
                depth_m: geo[2],
                sigma_m,
                // the generator's depth error is a third of the horizontal one
                depth_sigma_m: Some(sigma_m / 3.0),
            }
        })
        .collect()
}

/// The session.toml of a simulated session.
fn session_meta(scenario: &Scenario, session: &str, beacons: Vec<BeaconSpec>) -> SessionMeta {
    let s = &scenario.sensors;
    SessionMeta {
        name: session.to_string(),
        vehicle: Some("rov (simulated)".into()),
        sensors: s.mounts.clone(),
        sonar: SonarInfo {
            beams: s.sonar.beams,
            fov_deg: s.sonar.fov_deg,
        },
        noise: s.noise,
        lbl: LblSection { beacons },
    }
}

/// The truth's `meta.json` of a session.
fn truth_meta(
    scenario: &Scenario,
    spec: &SessionSpec,
    seed: u64,
    tr: &TruthTrajectory,
    pings: &Pings,
    cell_m: f64,
) -> TruthMeta {
    TruthMeta {
        format: TRUTH_FORMAT.into(),
        scenario: scenario.name.clone(),
        session: spec.name.clone(),
        epoch: spec.epoch.clone(),
        epochs: scenario.epochs.iter().map(|e| e.name.clone()).collect(),
        seed,
        origin_lat_deg: scenario.site.origin_lat_deg,
        origin_lon_deg: scenario.site.origin_lon_deg,
        start_time_s: tr.start_time_s,
        end_time_s: tr.end_time_s(),
        pings: pings.len() as u64,
        soundings: pings.soundings() as u64,
        noise: scenario.sensors.noise,
        cell_m,
    }
}

/// Change grids between consecutive epochs: `(from, to, from − to)` (positive = the seafloor
/// rose, as depths shrank).
fn epoch_changes(
    terrains: &[(String, Grid<f64>)],
    grid: GridSpec,
) -> Vec<(String, String, Grid<f64>)> {
    let mut changes = Vec::new();
    for w in terrains.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let data = a.1.data.iter().zip(&b.1.data).map(|(x, y)| x - y).collect();
        changes.push((a.0.clone(), b.0.clone(), Grid { spec: grid, data }));
    }
    changes
}

/// Simulate one session and write it as a bundle folder at `dir` (with `dir/truth/`).
pub fn simulate_to_dir(
    scenario: &Scenario,
    session: &str,
    seed: u64,
    dir: &Path,
    format: PingFormat,
) -> Result<SimSummary, SimError> {
    let start = std::time::Instant::now();
    let (bundle, truth) = simulate_session(scenario, session, seed)?;
    let simulate_s = start.elapsed().as_secs_f64();
    let w = std::time::Instant::now();
    seachange_survey::write_bundle(&bundle, dir, format)
        .map_err(|e| SimError::Bundle(e.to_string()))?;
    truth.write(&dir.join("truth"))?;
    Ok(SimSummary {
        scenario: scenario.name.clone(),
        session: session.to_string(),
        epoch: truth.meta.epoch.clone(),
        seed,
        pings: truth.meta.pings,
        soundings: truth.meta.soundings,
        duration_s: truth.meta.end_time_s - truth.meta.start_time_s,
        bundle_dir: dir.display().to_string(),
        simulate_s,
        write_s: w.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The demo's `pre-small` session cut down to two 6 m lines (runs in well under a second).
    pub(crate) fn small() -> Scenario {
        let mut s = Scenario::builtin("demo").unwrap();
        let p = &mut s.sessions[1].pattern;
        p.lines = 2;
        p.line_length_m = 6.0;
        p.cross_lines = 1;
        s.sessions[1].lbl = true;
        s
    }

    #[test]
    fn ping_times_start_half_a_second_in_and_stop_a_second_early() {
        let t = ping_times(100.0, 103.0, 2.0);
        assert_eq!(t, vec![100.5, 101.0, 101.5, 102.0]);
        assert!(ping_times(100.0, 100.5, 10.0).is_empty());
        assert_eq!(ping_times(0.0, 1.25, 4.0), vec![0.5]);
    }

    #[test]
    fn epoch_changes_are_consecutive_differences() {
        let spec = GridSpec::covering(0.0, 0.0, 1.0, 2.0, 1.0);
        let g = |v: &[f64]| Grid {
            spec,
            data: v.to_vec(),
        };
        let terrains = vec![
            ("a".to_string(), g(&[10.0, 11.0])),
            ("b".to_string(), g(&[9.5, 11.0])),
            ("c".to_string(), g(&[9.0, 12.0])),
        ];
        let c = epoch_changes(&terrains, spec);
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].0.as_str(), c[0].1.as_str()), ("a", "b"));
        assert_eq!(c[0].2.data, vec![0.5, 0.0]);
        assert_eq!((c[1].0.as_str(), c[1].1.as_str()), ("b", "c"));
        assert_eq!(c[1].2.data, vec![0.5, -1.0]);
        assert!(epoch_changes(&terrains[..1], spec).is_empty());
    }

    #[test]
    fn beacon_meta_gives_the_perturbed_position_and_a_third_depth_sigma() {
        let frame = LocalFrame::new(36.6, -121.9);
        let beacons = vec![("B1".to_string(), [1.0, 2.0, 50.0], [3.0, -4.0, 49.0])];
        let m = beacon_meta(&beacons, &frame, 1.5);
        let geo = frame.to_geodetic([3.0, -4.0, 49.0]);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].id, "B1");
        assert_eq!([m[0].lat_deg, m[0].lon_deg, m[0].depth_m], geo);
        assert_eq!(m[0].sigma_m, 1.5);
        assert_eq!(m[0].depth_sigma_m, Some(0.5));
    }

    #[test]
    fn epoch_rasters_are_f32_rounded_and_named_by_epoch() {
        let s = small();
        let grid = session_grid_spec(&s, "pre-small").unwrap();
        let r = epoch_rasters(&s, grid);
        let names: Vec<&str> = r.iter().map(|(n, _)| n.as_str()).collect();
        let epochs: Vec<&str> = s.epochs.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, epochs);
        for (_, g) in &r {
            assert_eq!(g.spec, grid);
            assert!(g.data.iter().all(|&v| f64::from(v as f32) == v));
        }
    }

    #[test]
    fn true_trajectory_is_the_dense_truth_at_the_ping_times() {
        let s = small();
        let (b, t) = simulate_session(&s, "pre-small", 3).unwrap();
        let Some(tr) = t.dense.as_ref() else {
            panic!("no dense trajectory")
        };
        let nav = true_trajectory(tr, &b.pings.ping_time_s[..5]);
        assert_eq!(nav.len(), 5);
        for k in 0..5 {
            let st = tr.state(b.pings.ping_time_s[k]);
            assert_eq!(nav.time_s[k], b.pings.ping_time_s[k]);
            let Some(q) = nav.pose(k) else {
                panic!("no pose {k}")
            };
            assert_eq!(q.north_m, st.pos_m[0]);
            assert_eq!(q.heading_rad, st.rpy_rad[2]);
        }
        assert_eq!(t.trajectory.time_s, b.pings.ping_time_s);
        // The truth meta counts what the bundle holds.
        assert_eq!(t.meta.pings, b.pings.len() as u64);
        assert_eq!(t.meta.soundings, b.pings.soundings() as u64);
        assert_eq!(b.meta.lbl.beacons.len(), t.beacons.len());
    }

    #[test]
    fn small_session_is_complete_and_deterministic() {
        let s = small();
        let (b, t) = simulate_session(&s, "pre-small", 3).unwrap();
        assert!(
            b.pings.len() > 50 && b.pings.soundings() > 10_000,
            "{}",
            b.pings.soundings()
        );
        b.pings.check_layout().unwrap();
        assert_eq!(t.trajectory.len(), b.pings.len());
        assert!(b.usbl.is_some() && b.lbl.is_some() && b.tide.is_some() && b.barometer.is_some());
        assert_eq!(b.meta.lbl.beacons.len(), 3);
        assert_eq!(t.terrains.len(), 2);
        assert_eq!(t.changes.len(), 1);
        let (b2, t2) = simulate_session(&s, "pre-small", 3).unwrap();
        assert_eq!(b.pings, b2.pings);
        assert_eq!(b.attitude, b2.attitude);
        assert_eq!(b.depth, b2.depth);
        assert_eq!(b.usbl, b2.usbl);
        assert_eq!(b.lbl, b2.lbl);
        assert_eq!(t.trajectory, t2.trajectory);
        let (b3, _) = simulate_session(&s, "pre-small", 4).unwrap();
        assert_ne!(b.pings.range_m, b3.pings.range_m);
        // Beacon given positions are off by metres, not exactly right.
        for bt in &t.beacons {
            let d = ((bt.true_ned_m[0] - bt.given_ned_m[0]).powi(2)
                + (bt.true_ned_m[1] - bt.given_ned_m[1]).powi(2))
            .sqrt();
            assert!(d > 0.05 && d < 20.0, "{d}");
        }
    }
}
