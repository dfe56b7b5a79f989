//! `[sensors]`, `[environment]` and `[[beacons]]`: sensor mounts, noise, rates and
//! unmodelled errors, the sonar, tide/barometer/current, and the LBL beacons' true positions.

use seachange_survey::{Noise, Sensors};
use serde::{Deserialize, Serialize};

/// `[sensors]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Mounts (lever arms and mount rotations), written to session.toml.
    pub mounts: Sensors,
    /// 1-σ white noise, written to session.toml `[noise]` and used exactly by the simulator.
    pub noise: Noise,
    /// Sample rates.
    pub rates: RateSpec,
    /// Errors that are not white noise (truth only unless stated).
    pub errors: ErrorSpec,
    /// Multibeam geometry.
    pub sonar: SonarSpec,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            mounts: Sensors::example_rov(),
            noise: Noise::default(),
            rates: RateSpec::default(),
            errors: ErrorSpec::default(),
            sonar: SonarSpec::default(),
        }
    }
}

/// `[sensors.rates]`, Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RateSpec {
    /// Attitude.
    pub attitude_hz: f64,
    /// DVL.
    pub dvl_hz: f64,
    /// Depth.
    pub depth_hz: f64,
    /// USBL.
    pub usbl_hz: f64,
    /// LBL interrogation cycles (one range per beacon per cycle).
    pub lbl_hz: f64,
    /// Tide and barometer records.
    pub env_hz: f64,
}

impl Default for RateSpec {
    fn default() -> Self {
        RateSpec {
            attitude_hz: 10.0,
            dvl_hz: 5.0,
            depth_hz: 2.0,
            usbl_hz: 0.1,
            lbl_hz: 0.2,
            env_hz: 1.0 / 60.0,
        }
    }
}

/// `[sensors.errors]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ErrorSpec {
    /// Constant heading bias of the attitude sensor, degrees (unmodelled).
    pub heading_bias_deg: f64,
    /// DVL scale error k (measured = (1 + k) · true); modelled by `noise.dvl_scale`.
    pub dvl_scale_error: f64,
    /// DVL yaw misalignment about its z axis, degrees (unmodelled).
    pub dvl_misalignment_deg: f64,
    /// Mean number of bottom-lock dropout episodes per hour.
    pub dvl_dropouts_per_hour: f64,
    /// Dropout duration range, s.
    pub dvl_dropout_s: [f64; 2],
    /// σ of the per-session depth-sensor bias, m (drawn per session; unmodelled).
    pub depth_bias_sigma_m: f64,
    /// σ per axis of the constant per-session USBL bias as a fraction of the site depth
    /// (drawn per session; session.toml gives no `usbl_bias_m`, so navigation uses its
    /// documented default, the same 0.2 % of slant range).
    pub usbl_bias_fraction: f64,
    /// Fraction of USBL fixes that are outliers.
    pub usbl_outlier_fraction: f64,
    /// σ of an outlier's extra horizontal error, m.
    pub usbl_outlier_m: f64,
    /// Fraction of LBL ranges that are multipath outliers (too long by 2–20 m).
    pub lbl_outlier_fraction: f64,
    /// σ of the error of the beacon positions given in session.toml (horizontal), m.
    pub beacon_position_error_m: f64,
    /// 1-σ written as `sigma_m` of each given beacon, m.
    pub beacon_sigma_m: f64,
    /// Fraction of soundings that are spikes (range replaced by a random value).
    pub range_spike_fraction: f64,
    /// Width of the swath edge band where beams drop out, degrees.
    pub edge_dropout_deg: f64,
    /// Dropout probability at the very edge (falls linearly to 0 across the band).
    pub edge_dropout_probability: f64,
    /// Random beam dropout probability everywhere.
    pub beam_dropout_probability: f64,
}

impl Default for ErrorSpec {
    fn default() -> Self {
        ErrorSpec {
            heading_bias_deg: 0.15,
            dvl_scale_error: 0.002,
            dvl_misalignment_deg: 0.2,
            dvl_dropouts_per_hour: 4.0,
            dvl_dropout_s: [2.0, 12.0],
            depth_bias_sigma_m: 0.03,
            usbl_bias_fraction: 0.002,
            usbl_outlier_fraction: 0.03,
            usbl_outlier_m: 40.0,
            lbl_outlier_fraction: 0.01,
            beacon_position_error_m: 3.0,
            beacon_sigma_m: 5.0,
            range_spike_fraction: 0.001,
            edge_dropout_deg: 6.0,
            edge_dropout_probability: 0.6,
            beam_dropout_probability: 0.01,
        }
    }
}

/// `[sensors.sonar]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarSpec {
    /// Beams per ping.
    pub beams: u32,
    /// Fan width, degrees.
    pub fov_deg: f64,
    /// Maximum slant range, m.
    pub max_range_m: f64,
    /// Centre frequency, Hz (informational).
    pub frequency_hz: f64,
}

impl Default for SonarSpec {
    fn default() -> Self {
        SonarSpec {
            beams: 256,
            fov_deg: 90.0,
            max_range_m: 15.0,
            frequency_hz: 1.35e6,
        }
    }
}

/// `[environment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentSpec {
    /// Tidal constituents.
    pub tide: Vec<TideConstituent>,
    /// Mean sea-level atmospheric pressure, hPa.
    pub barometer_hpa: f64,
    /// Amplitude of the slow barometric variation, hPa.
    pub barometer_amplitude_hpa: f64,
    /// Period of the barometric variation, h.
    pub barometer_period_h: f64,
    /// Current speed, m/s.
    pub current_mps: f64,
    /// Direction the current flows toward, degrees from north.
    pub current_toward_deg: f64,
}

impl Default for EnvironmentSpec {
    fn default() -> Self {
        EnvironmentSpec {
            tide: vec![
                TideConstituent {
                    name: "M2".into(),
                    amplitude_m: 0.22,
                    period_h: 12.4206,
                    phase_deg: 40.0,
                },
                TideConstituent {
                    name: "S2".into(),
                    amplitude_m: 0.07,
                    period_h: 12.0,
                    phase_deg: 110.0,
                },
                TideConstituent {
                    name: "K1".into(),
                    amplitude_m: 0.14,
                    period_h: 23.9345,
                    phase_deg: 200.0,
                },
                TideConstituent {
                    name: "O1".into(),
                    amplitude_m: 0.11,
                    period_h: 25.8193,
                    phase_deg: 300.0,
                },
            ],
            barometer_hpa: 1013.25,
            barometer_amplitude_hpa: 3.0,
            barometer_period_h: 40.0,
            current_mps: 0.03,
            current_toward_deg: 60.0,
        }
    }
}

/// `[[environment.tide]]`: h(t) = A cos(2π t / T − φ), t in UNIX seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TideConstituent {
    /// Name (informational).
    #[serde(default)]
    pub name: String,
    /// Amplitude, m.
    pub amplitude_m: f64,
    /// Period, h.
    pub period_h: f64,
    /// Phase, degrees.
    #[serde(default)]
    pub phase_deg: f64,
}

/// `[[beacons]]`: an LBL beacon's true position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconSpecTruth {
    /// Beacon id.
    pub id: String,
    /// North, m.
    pub north_m: f64,
    /// East, m.
    pub east_m: f64,
    /// Height of the transducer above the seafloor, m.
    #[serde(default = "d_beacon_h")]
    pub height_m: f64,
}

fn d_beacon_h() -> f64 {
    3.0
}
