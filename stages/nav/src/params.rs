//! Typed parameters of the `[navigation]` config section.

use crate::NavError;
use seachange_core::params::{Allowed, check_values};
use seachange_core::stage::ParamDoc;
use serde::{Deserialize, Serialize};

/// Which measurements the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Dead reckoning: attitude, DVL and depth (initial position from the first USBL fixes).
    Dr,
    /// Dead reckoning plus USBL and LBL (beacons as given), with chi-square gating, then an
    /// RTS smoother.
    Aided,
}

/// `[navigation]` parameters. Process noise is the spectral density of a white acceleration
/// (per axis) driving the constant-velocity model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavParams {
    /// White-acceleration noise on north and east, m/s²/√Hz.
    pub accel_noise_horizontal_mps2: f64,
    /// White-acceleration noise on down, m/s²/√Hz.
    pub accel_noise_vertical_mps2: f64,
    /// White angular-acceleration noise on roll and pitch, rad/s²/√Hz.
    pub angular_accel_noise_roll_pitch_radps2: f64,
    /// White angular-acceleration noise on heading, rad/s²/√Hz.
    pub angular_accel_noise_heading_radps2: f64,
    /// Correlation time of the DVL scale and heading-bias errors, s. The DVL's slowly varying
    /// errors (scale `noise.dvl_scale`, heading bias ≈ `noise.heading_deg`) are modelled as a
    /// first-order Gauss–Markov process of this correlation time, entered as the equivalent
    /// white measurement noise `2 σ² τ / Δt`.
    pub dvl_bias_correlation_s: f64,
    /// Correlation time of LBL beacon-position errors (beacon `sigma_m`), s, entered like the
    /// DVL bias but capped at the constant-error limit: the inflation `2τ/Δt` never exceeds
    /// the number of ranges to that beacon in the dive, so a beacon's ranges together carry
    /// at most `1/sigma_m²` of absolute information. The default (a day) is that limit: a
    /// beacon surveyed in once has the same position error for the whole dive.
    pub lbl_bias_correlation_s: f64,
    /// Chi-square gate for USBL fixes (3 dof); 16.27 is the 99.9 % point.
    pub gate_chi2_usbl: f64,
    /// Chi-square gate for LBL ranges (1 dof); 10.83 is the 99.9 % point.
    pub gate_chi2_lbl: f64,
    /// Window from the first USBL fix whose fixes georeference the dead-reckoning track
    /// (median offset), s; the default (a day) uses every fix of the dive.
    pub init_window_s: f64,
    /// 1-σ of the initial horizontal position when no USBL fix is available (starts at the
    /// site origin), m.
    pub initial_position_sigma_m: f64,
    /// 1-σ of the initial velocity, m/s.
    pub initial_velocity_sigma_mps: f64,
    /// 1-σ of the initial Euler rates, rad/s.
    pub initial_rate_sigma_radps: f64,
    /// DVL samples with any |velocity component| above this are dropped, m/s.
    pub dvl_max_speed_mps: f64,
    /// SLAM-interval lengths for the Φ-diagonal table written by the stage, s.
    pub phi_table_intervals_s: Vec<f64>,
}

impl Default for NavParams {
    fn default() -> Self {
        NavParams {
            accel_noise_horizontal_mps2: 0.01,
            accel_noise_vertical_mps2: 0.005,
            angular_accel_noise_roll_pitch_radps2: 0.02,
            angular_accel_noise_heading_radps2: 0.01,
            dvl_bias_correlation_s: 20.0,
            lbl_bias_correlation_s: 86_400.0,
            gate_chi2_usbl: 16.27,
            gate_chi2_lbl: 10.83,
            init_window_s: 86_400.0,
            initial_position_sigma_m: 100.0,
            initial_velocity_sigma_mps: 0.5,
            initial_rate_sigma_radps: 0.1,
            dvl_max_speed_mps: 5.0,
            phi_table_intervals_s: vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0],
        }
    }
}

/// Documentation of every `[navigation]` key.
pub const PARAM_DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "accel_noise_horizontal_mps2",
        unit: "m/s²/√Hz",
        help: "white-acceleration process noise on north and east (constant-velocity model)",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "accel_noise_vertical_mps2",
        unit: "m/s²/√Hz",
        help: "white-acceleration process noise on down",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "angular_accel_noise_roll_pitch_radps2",
        unit: "rad/s²/√Hz",
        help: "white angular-acceleration process noise on roll and pitch",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "angular_accel_noise_heading_radps2",
        unit: "rad/s²/√Hz",
        help: "white angular-acceleration process noise on heading",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "dvl_bias_correlation_s",
        unit: "s",
        help: "correlation time of DVL scale / heading-bias errors (equivalent white noise 2σ²τ/Δt)",
        allowed: Allowed::closed(0.0, 31_536_000.0),
    },
    ParamDoc {
        key: "lbl_bias_correlation_s",
        unit: "s",
        help: "correlation time of LBL beacon-position errors (equivalent white noise 2σ²τ/Δt, capped at the number of ranges to the beacon = a constant error; the default, a day, is that cap)",
        allowed: Allowed::closed(0.0, 31_536_000.0),
    },
    ParamDoc {
        key: "gate_chi2_usbl",
        unit: "",
        help: "chi-square innovation gate for USBL fixes, 3 dof (16.27 = 99.9 %)",
        allowed: Allowed::positive(10_000.0),
    },
    ParamDoc {
        key: "gate_chi2_lbl",
        unit: "",
        help: "chi-square innovation gate for LBL ranges, 1 dof (10.83 = 99.9 %)",
        allowed: Allowed::positive(10_000.0),
    },
    ParamDoc {
        key: "init_window_s",
        unit: "s",
        help: "USBL fixes within this time of the first one georeference the DR track (median offset; default: all)",
        allowed: Allowed::positive(31_536_000.0),
    },
    ParamDoc {
        key: "initial_position_sigma_m",
        unit: "m",
        help: "initial horizontal 1-σ when no USBL fix exists (start at the site origin)",
        allowed: Allowed::positive(100_000.0),
    },
    ParamDoc {
        key: "initial_velocity_sigma_mps",
        unit: "m/s",
        help: "initial velocity 1-σ",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "initial_rate_sigma_radps",
        unit: "rad/s",
        help: "initial Euler-rate 1-σ",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "dvl_max_speed_mps",
        unit: "m/s",
        help: "DVL samples with a larger velocity component are dropped",
        allowed: Allowed::positive(50.0),
    },
    ParamDoc {
        key: "phi_table_intervals_s",
        unit: "s",
        help: "SLAM-interval lengths of the Φ-diagonal table (phi_diagonal.csv)",
        allowed: Allowed::positive(86_400.0),
    },
];

impl NavParams {
    /// Check every value against its declared range ([`PARAM_DOCS`]); errors name the key.
    pub fn validate(&self) -> Result<(), NavError> {
        let v = serde_json::to_value(self).map_err(|e| NavError::Param {
            key: "(all)",
            value: String::new(),
            message: e.to_string(),
        })?;
        check_values(PARAM_DOCS, &v).map_err(|e| NavError::Param {
            key: e.key,
            message: e.allowed.to_string(),
            value: e.value,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_documented_and_defaults_valid() {
        let v = serde_json::to_value(NavParams::default()).unwrap();
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert_eq!(keys.len(), PARAM_DOCS.len());
        for k in keys {
            assert!(PARAM_DOCS.iter().any(|d| d.key == k), "{k} undocumented");
        }
        NavParams::default().validate().unwrap();
        let bad = NavParams {
            gate_chi2_lbl: -1.0,
            ..NavParams::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("gate_chi2_lbl")
        );
    }

    #[test]
    fn unknown_keys_rejected() {
        let r: Result<NavParams, _> = serde_json::from_str(r#"{"gate_chi2_usb": 3.0}"#);
        assert!(r.is_err());
    }
}
