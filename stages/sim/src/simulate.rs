//! One session end to end: terrain rasters, trajectory, sensors, pings, truth.

use crate::error::SimError;
use crate::multibeam;
use crate::scenario::Scenario;
use crate::sensors::{self, Biases, DvlErrors};
use crate::terrain::TerrainModel;
use crate::texture::mix64;
use crate::trajectory::{pattern_path, simulate_trajectory};
use crate::truth::{BeaconTruth, TRUTH_FORMAT, Truth, TruthMeta};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use seachange_core::geodesy::LocalFrame;
use seachange_core::grid::{Grid, GridSpec};
use seachange_core::navtable::NavTable;
use seachange_survey::{BeaconSpec, Bundle, LblSection, PingFormat, SessionMeta, SonarInfo};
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

fn stream(seed: u64, session: &str, k: u64) -> ChaCha8Rng {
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
    // Rasters of every epoch on the session's grid (f32-rounded: identical to the truth files).
    let mut terrains: Vec<(String, Grid<f64>)> = Vec::with_capacity(scenario.epochs.len());
    for (k, e) in scenario.epochs.iter().enumerate() {
        let mut t = TerrainModel::new(scenario, k).rasterize(grid).grid;
        t.data.iter_mut().for_each(|v| *v = f64::from(*v as f32));
        terrains.push((e.name.clone(), t));
    }
    let terrain = crate::terrain::Terrain {
        grid: terrains
            .get(epoch_index)
            .map(|(_, g)| g.clone())
            .ok_or_else(|| SimError::sim(session, "epoch raster missing"))?,
    };
    let model = TerrainModel::new(scenario, epoch_index);

    let mut rng_traj = stream(seed, session, 1);
    let tr = simulate_trajectory(scenario, session, &terrain, &mut rng_traj)?;
    let (t0, t1) = (tr.start_time_s, tr.end_time_s());
    let sensors_spec = &scenario.sensors;
    let noise = sensors_spec.noise;
    let errs = sensors_spec.errors;
    let rates = sensors_spec.rates;
    let mounts = &sensors_spec.mounts;
    let frame = LocalFrame::new(scenario.site.origin_lat_deg, scenario.site.origin_lon_deg);

    let mut rng_bias = stream(seed, session, 2);
    let z: f64 = StandardNormal.sample(&mut rng_bias);
    let depth_bias_m = errs.depth_bias_sigma_m * z;

    let attitude = sensors::attitude(
        &tr,
        rates.attitude_hz,
        &noise,
        errs.heading_bias_deg,
        &mut stream(seed, session, 3),
    );
    let (dvl, dropouts, unlocked) = sensors::dvl(
        &tr,
        rates.dvl_hz,
        &mounts.dvl,
        &noise,
        &DvlErrors {
            scale: errs.dvl_scale_error,
            misalignment_deg: errs.dvl_misalignment_deg,
            dropouts_per_hour: errs.dvl_dropouts_per_hour,
            dropout_s: errs.dvl_dropout_s,
        },
        &mut stream(seed, session, 4),
    );
    let env = &scenario.environment;
    let (depth, pressure_bias_dbar) = sensors::depth(
        &tr,
        rates.depth_hz,
        &mounts.depth,
        &noise,
        env,
        scenario.site.origin_lat_deg,
        depth_bias_m,
        &mut stream(seed, session, 5),
    )
    .map_err(|e| SimError::sim(session, e.to_string()))?;
    // The USBL bias: its own stream, so the fixes' noise draws are those without it.
    let mut rng_usbl_bias = stream(seed, session, 8);
    let s_b = errs.usbl_bias_fraction * scenario.site.depth_m;
    let usbl_bias_ned_m: [f64; 3] = std::array::from_fn(|_| {
        let z: f64 = StandardNormal.sample(&mut rng_usbl_bias);
        s_b * z
    });
    let (usbl, usbl_outliers) = if spec.usbl {
        let (u, o) = sensors::usbl(
            &tr,
            rates.usbl_hz,
            &mounts.usbl,
            &noise,
            &frame,
            &sensors::UsblErrors {
                bias_ned_m: usbl_bias_ned_m,
                outlier_fraction: errs.usbl_outlier_fraction,
                outlier_m: errs.usbl_outlier_m,
            },
            &mut stream(seed, session, 6),
        );
        (Some(u), o)
    } else {
        (None, 0)
    };
    let beacons = sensors::beacons(scenario, &|n, e| model.depth_at(n, e));
    let (lbl, lbl_outliers) = if spec.lbl && !beacons.is_empty() {
        let truth_pos: Vec<(String, [f64; 3])> =
            beacons.iter().map(|(id, t, _)| (id.clone(), *t)).collect();
        let (l, o) = sensors::lbl(
            &tr,
            rates.lbl_hz,
            &mounts.lbl,
            &noise,
            &truth_pos,
            errs.lbl_outlier_fraction,
            &mut stream(seed, session, 7),
        );
        (Some(l), o)
    } else {
        (None, 0)
    };
    let (tide, barometer) = sensors::environment(env, t0, t1, rates.env_hz);

    let n_pings = ((t1 - t0 - 1.0) * spec.ping_rate_hz).floor().max(0.0) as usize;
    let ping_times: Vec<f64> = (0..n_pings)
        .map(|k| t0 + 0.5 + k as f64 / spec.ping_rate_hz)
        .collect();
    let (pings, spikes) = multibeam::pings(
        &tr,
        &terrain,
        &ping_times,
        &sensors_spec.sonar,
        &mounts.sonar,
        noise.range_m,
        &errs,
        mix64(session_seed(seed, session) ^ 0x50_4E47),
    );
    if pings.is_empty() {
        return Err(SimError::sim(
            session,
            "the multibeam saw no seafloor (altitude above max_range_m?)",
        ));
    }

    let mut trajectory = NavTable::default();
    for &t in &pings.ping_time_s {
        let s = tr.state(t);
        trajectory.push(t, s.pos_m, s.rpy_rad, [0.0; 3]);
    }

    let lbl_meta = if lbl.is_some() {
        beacons
            .iter()
            .map(|(id, _, g)| {
                let geo = frame.to_geodetic(*g);
                BeaconSpec {
                    id: id.clone(),
                    lat_deg: geo[0],
                    lon_deg: geo[1],
                    depth_m: geo[2],
                    sigma_m: errs.beacon_sigma_m,
                    // the generator's depth error is a third of the horizontal one
                    depth_sigma_m: Some(errs.beacon_sigma_m / 3.0),
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    let meta = SessionMeta {
        name: session.to_string(),
        vehicle: Some("rov (simulated)".into()),
        sensors: mounts.clone(),
        sonar: SonarInfo {
            beams: sensors_spec.sonar.beams,
            fov_deg: sensors_spec.sonar.fov_deg,
        },
        noise,
        lbl: LblSection { beacons: lbl_meta },
    };
    let soundings = pings.soundings() as u64;
    let n_pings_out = pings.len() as u64;
    let bundle = Bundle {
        meta,
        attitude,
        dvl,
        depth,
        usbl,
        lbl,
        pings,
        tide: Some(tide),
        barometer: Some(barometer),
        ctd: None,
        warnings: Vec::new(),
    };
    let mut changes = Vec::new();
    for w in terrains.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let data = a.1.data.iter().zip(&b.1.data).map(|(x, y)| x - y).collect();
        changes.push((a.0.clone(), b.0.clone(), Grid { spec: grid, data }));
    }
    let truth = Truth {
        meta: TruthMeta {
            format: TRUTH_FORMAT.into(),
            scenario: scenario.name.clone(),
            session: session.to_string(),
            epoch: spec.epoch.clone(),
            epochs: scenario.epochs.iter().map(|e| e.name.clone()).collect(),
            seed,
            origin_lat_deg: scenario.site.origin_lat_deg,
            origin_lon_deg: scenario.site.origin_lon_deg,
            start_time_s: t0,
            end_time_s: t1,
            pings: n_pings_out,
            soundings,
            noise,
            cell_m: grid.cell_m,
        },
        biases: Biases {
            heading_bias_deg: errs.heading_bias_deg,
            dvl_scale_error: errs.dvl_scale_error,
            dvl_misalignment_deg: errs.dvl_misalignment_deg,
            depth_bias_m,
            pressure_bias_dbar,
            usbl_bias_ned_m,
            dvl_dropouts: dropouts,
            dvl_samples_unlocked: unlocked,
            usbl_outliers,
            lbl_outliers,
            range_spikes: spikes,
        },
        trajectory,
        terrains,
        changes,
        beacons: beacons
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
