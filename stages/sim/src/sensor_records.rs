//! The navigation-sensor records of one simulated session — attitude, DVL, depth, USBL, LBL,
//! tide and barometer — with the session's random biases, each drawn from its own RNG stream
//! of the session seed (stream numbers are part of the output: do not renumber them).

use crate::error::SimError;
use crate::scenario::{Scenario, SessionSpec};
use crate::sensors::{self, Biases, DvlErrors};
use crate::simulate::stream;
use crate::terrain::TerrainModel;
use crate::trajectory::TruthTrajectory;
use rand_distr::{Distribution, StandardNormal};
use seachange_core::geodesy::LocalFrame;
use seachange_survey::{Attitude, Barometer, Depth, Dvl, Lbl, Tide, Usbl};

/// RNG stream of the depth sensor's bias draw.
const STREAM_DEPTH_BIAS: u64 = 2;
/// RNG stream of the attitude noise.
const STREAM_ATTITUDE: u64 = 3;
/// RNG stream of the DVL noise and dropouts.
const STREAM_DVL: u64 = 4;
/// RNG stream of the depth sensor noise.
const STREAM_DEPTH: u64 = 5;
/// RNG stream of the USBL fixes' noise and outliers.
const STREAM_USBL: u64 = 6;
/// RNG stream of the LBL ranges' noise and outliers.
const STREAM_LBL: u64 = 7;
/// RNG stream of the USBL bias (its own, so the fixes' draws are those without it).
const STREAM_USBL_BIAS: u64 = 8;

/// A beacon: id, true NED position, NED position given in session.toml.
pub(crate) type BeaconPositions = Vec<(String, [f64; 3], [f64; 3])>;

/// Every navigation-sensor record of a session and the biases that went into them.
#[derive(Debug, Clone)]
pub(crate) struct SensorRecords {
    pub attitude: Attitude,
    pub dvl: Dvl,
    pub depth: Depth,
    /// `None` when the session has no USBL.
    pub usbl: Option<Usbl>,
    /// `None` when the session has no LBL (or the scenario no beacons).
    pub lbl: Option<Lbl>,
    pub tide: Tide,
    pub barometer: Barometer,
    /// The scenario's beacons (whether or not the session ranges to them).
    pub beacons: BeaconPositions,
    /// The biases; `range_spikes` is the multibeam's and left 0 here.
    pub biases: Biases,
}

/// Simulate the navigation sensors of session `spec` along `tr`; `model` is the session's
/// epoch terrain (beacons stand on it), `frame` the site's local frame.
pub(crate) fn simulate_sensors(
    scenario: &Scenario,
    spec: &SessionSpec,
    seed: u64,
    tr: &TruthTrajectory,
    model: &TerrainModel,
    frame: &LocalFrame,
) -> Result<SensorRecords, SimError> {
    let session = spec.name.as_str();
    let (t0, t1) = (tr.start_time_s, tr.end_time_s());
    let s = &scenario.sensors;
    let (noise, errs, rates, mounts) = (s.noise, s.errors, s.rates, &s.mounts);

    let mut rng_bias = stream(seed, session, STREAM_DEPTH_BIAS);
    let z: f64 = StandardNormal.sample(&mut rng_bias);
    let depth_bias_m = errs.depth_bias_sigma_m * z;

    let attitude = sensors::attitude(
        tr,
        rates.attitude_hz,
        &noise,
        errs.heading_bias_deg,
        &mut stream(seed, session, STREAM_ATTITUDE),
    );
    let (dvl, dropouts, unlocked) = sensors::dvl(
        tr,
        rates.dvl_hz,
        &mounts.dvl,
        &noise,
        &DvlErrors {
            scale: errs.dvl_scale_error,
            misalignment_deg: errs.dvl_misalignment_deg,
            dropouts_per_hour: errs.dvl_dropouts_per_hour,
            dropout_s: errs.dvl_dropout_s,
        },
        &mut stream(seed, session, STREAM_DVL),
    );
    let env = &scenario.environment;
    let (depth, pressure_bias_dbar) = sensors::depth(
        tr,
        rates.depth_hz,
        &mounts.depth,
        &noise,
        env,
        scenario.site.origin_lat_deg,
        depth_bias_m,
        &mut stream(seed, session, STREAM_DEPTH),
    )
    .map_err(|e| SimError::sim(session, e.to_string()))?;
    let usbl_bias_ned_m = usbl_bias(scenario, seed, session);
    let (usbl, usbl_outliers) = usbl_fixes(scenario, spec, seed, tr, frame, usbl_bias_ned_m);
    let beacons = sensors::beacons(scenario, &|n, e| model.depth_at(n, e));
    let (lbl, lbl_outliers) = lbl_ranges(scenario, spec, seed, tr, &beacons);
    let (tide, barometer) = sensors::environment(env, t0, t1, rates.env_hz);
    Ok(SensorRecords {
        attitude,
        dvl,
        depth,
        usbl,
        lbl,
        tide,
        barometer,
        beacons,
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
            range_spikes: 0,
        },
    })
}

/// The session's constant USBL bias, NED m: `usbl_bias_fraction · site depth` times three
/// standard normal draws (north, east, down in that order) of its own stream.
fn usbl_bias(scenario: &Scenario, seed: u64, session: &str) -> [f64; 3] {
    let mut rng_usbl_bias = stream(seed, session, STREAM_USBL_BIAS);
    let s_b = scenario.sensors.errors.usbl_bias_fraction * scenario.site.depth_m;
    std::array::from_fn(|_| {
        let z: f64 = StandardNormal.sample(&mut rng_usbl_bias);
        s_b * z
    })
}

/// USBL fixes (with the session's constant bias `bias_ned_m`) and the outlier count, when the
/// session has USBL; `(None, 0)` otherwise.
fn usbl_fixes(
    scenario: &Scenario,
    spec: &SessionSpec,
    seed: u64,
    tr: &TruthTrajectory,
    frame: &LocalFrame,
    bias_ned_m: [f64; 3],
) -> (Option<Usbl>, u64) {
    if !spec.usbl {
        return (None, 0);
    }
    let s = &scenario.sensors;
    let (u, o) = sensors::usbl(
        tr,
        s.rates.usbl_hz,
        &s.mounts.usbl,
        &s.noise,
        frame,
        &sensors::UsblErrors {
            bias_ned_m,
            outlier_fraction: s.errors.usbl_outlier_fraction,
            outlier_m: s.errors.usbl_outlier_m,
        },
        &mut stream(seed, &spec.name, STREAM_USBL),
    );
    (Some(u), o)
}

/// LBL ranges to the beacons' true positions and the outlier count, when the session has LBL
/// and the scenario beacons; `(None, 0)` otherwise.
fn lbl_ranges(
    scenario: &Scenario,
    spec: &SessionSpec,
    seed: u64,
    tr: &TruthTrajectory,
    beacons: &BeaconPositions,
) -> (Option<Lbl>, u64) {
    if !spec.lbl || beacons.is_empty() {
        return (None, 0);
    }
    let s = &scenario.sensors;
    let truth_pos: Vec<(String, [f64; 3])> =
        beacons.iter().map(|(id, t, _)| (id.clone(), *t)).collect();
    let (l, o) = sensors::lbl(
        tr,
        s.rates.lbl_hz,
        &s.mounts.lbl,
        &s.noise,
        &truth_pos,
        s.errors.lbl_outlier_fraction,
        &mut stream(seed, &spec.name, STREAM_LBL),
    );
    (Some(l), o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usbl_bias_is_three_normal_draws_of_stream_8_scaled_by_depth() {
        let mut s = Scenario::builtin("demo").unwrap();
        s.sensors.errors.usbl_bias_fraction = 0.01;
        let b = usbl_bias(&s, 7, "post");
        let mut rng = stream(7, "post", 8);
        let scale = 0.01 * s.site.depth_m;
        for (k, v) in b.iter().enumerate() {
            let z: f64 = StandardNormal.sample(&mut rng);
            assert_eq!(v.to_bits(), (scale * z).to_bits(), "axis {k}");
        }
        assert_ne!(
            b,
            usbl_bias(&s, 7, "pre-large"),
            "sessions draw independently"
        );
        s.sensors.errors.usbl_bias_fraction = 0.0;
        assert_eq!(usbl_bias(&s, 7, "post"), [0.0; 3]);
    }
}
