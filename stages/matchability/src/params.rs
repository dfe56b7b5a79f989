//! `[matchability]` parameters, their documentation and checks.
//!
//! The registration-model keys (`cell_m`, `levels`, `search_radius_m`,
//! `fine_ambiguity_radius_m`, `min_distinctiveness`, `max_sigma_m`, `relative_eigen_floor`,
//! `min_signal_to_noise`, `estimate_yaw`) default to `[slam]`'s and should follow them when
//! those are changed: the map predicts what that registration would do.

use crate::noise::NoiseModel;
use seachange_core::params::{Allowed, Bound, check_typed};
use seachange_core::stage::ParamDoc;
use seachange_slam::registration::RegistrationParams;
use seachange_slam::submaps::SubmapParams;
use serde::{Deserialize, Serialize};

/// Parameters of `[matchability]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchabilityParams {
    /// Navigation method of the session's bathymetry GeoTIFF the map is computed on.
    pub method: String,
    /// Side of the square window (a typical submap footprint), m.
    pub window_m: f64,
    /// Spacing of the window centres (the map's cell), m.
    pub step_m: f64,
    /// Windows with less than this fraction of their cells observed are left out (NaN).
    pub min_coverage: f64,
    /// Registration 1-σ of a height residual when the session's links give none, m.
    pub residual_sigma_m: f64,
    /// Use the median residual RMS of the session's accepted SLAM links when there are at
    /// least `min_links` of them.
    pub residual_sigma_from_links: bool,
    /// Accepted links needed to take the residual σ from links.csv.
    pub min_links: usize,
    /// Lag-one correlation of the residuals between neighbouring cells.
    pub residual_lag_one: f64,
    /// Finest cell of the registration height field, m (`[slam.submaps] cell_m`).
    pub cell_m: f64,
    /// Pyramid levels (`[slam.submaps] levels`).
    pub levels: usize,
    /// Coarse ambiguity search half-width, m (`[slam.registration] search_radius_m`).
    pub search_radius_m: f64,
    /// Finest-level ambiguity search half-width, m (0: off).
    pub fine_ambiguity_radius_m: f64,
    /// Ambiguous below this distinctiveness `(s₂ − s₁)/s₂`.
    pub min_distinctiveness: f64,
    /// Directions whose 1-σ exceeds this are unobserved, m.
    pub max_sigma_m: f64,
    /// Eigenvalues below this fraction of the largest are unobserved.
    pub relative_eigen_floor: f64,
    /// A direction is observed only above this many σ of the flat-floor information noise.
    pub min_signal_to_noise: f64,
    /// Include yaw in the information (then marginalised), as `[slam.registration]`.
    pub estimate_yaw: bool,
    /// A direction is observed only when the terrain's cost curvature exceeds this fraction of
    /// the lattice-lock stiffness.
    pub min_lock_ratio: f64,
    /// σ written for a direction the terrain does not constrain, m.
    pub unconstrained_sigma_m: f64,
    /// Refuse maps with more windows than this.
    pub max_windows: usize,
}

impl Default for MatchabilityParams {
    fn default() -> Self {
        let r = RegistrationParams::default();
        let s = SubmapParams::default();
        MatchabilityParams {
            method: "slam".to_string(),
            window_m: 4.0,
            step_m: 1.0,
            min_coverage: 0.6,
            residual_sigma_m: 0.015,
            residual_sigma_from_links: true,
            min_links: 5,
            residual_lag_one: crate::noise::MODEL_LAG_ONE,
            cell_m: s.cell_m,
            levels: s.levels,
            search_radius_m: r.search_radius_m,
            fine_ambiguity_radius_m: r.fine_ambiguity_radius_m,
            min_distinctiveness: r.min_distinctiveness,
            max_sigma_m: r.max_sigma_m,
            relative_eigen_floor: r.relative_eigen_floor,
            min_signal_to_noise: r.min_signal_to_noise,
            estimate_yaw: r.estimate_yaw,
            min_lock_ratio: 0.25,
            unconstrained_sigma_m: 10.0,
            max_windows: 4_000_000,
        }
    }
}

impl MatchabilityParams {
    /// Ranges of every key ([`PARAM_DOCS`]) and the cross-field rules.
    pub fn check(&self) -> Result<(), String> {
        check_typed(PARAM_DOCS, self)?;
        if self.unconstrained_sigma_m <= self.max_sigma_m {
            return Err(format!(
                "unconstrained_sigma_m = {} must exceed max_sigma_m = {}",
                self.unconstrained_sigma_m, self.max_sigma_m
            ));
        }
        let coarse_m = self.coarse_cell_m(self.cell_m);
        if self.window_m < 4.0 * coarse_m {
            return Err(format!(
                "window_m = {} must hold at least 4 coarsest cells ({coarse_m} m: cell_m × 2^(levels − 1))",
                self.window_m
            ));
        }
        Ok(())
    }

    /// The coarsest pyramid cell for a finest cell of `cell_m`, m.
    pub fn coarse_cell_m(&self, cell_m: f64) -> f64 {
        cell_m * f64::from(1u32 << self.levels.saturating_sub(1).min(20))
    }

    /// The residual noise model with the given σ.
    pub fn noise(&self, residual_sigma_m: f64) -> NoiseModel {
        NoiseModel {
            residual_sigma_m,
            lag_one: self.residual_lag_one,
        }
    }

    /// The registration parameters the model mirrors (the rest at their defaults).
    pub fn registration(&self) -> RegistrationParams {
        RegistrationParams {
            search_radius_m: self.search_radius_m,
            fine_ambiguity_radius_m: self.fine_ambiguity_radius_m,
            min_distinctiveness: self.min_distinctiveness,
            max_sigma_m: self.max_sigma_m,
            relative_eigen_floor: self.relative_eigen_floor,
            min_signal_to_noise: self.min_signal_to_noise,
            estimate_yaw: self.estimate_yaw,
            ..RegistrationParams::default()
        }
    }
}

/// Documentation and allowed range of every `[matchability]` key.
pub const PARAM_DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "method",
        unit: "",
        help: "Navigation method of the session's bathymetry_<method>.tif the map is computed on.",
        allowed: Allowed::OneOf(&["dr", "aided", "slam"]),
    },
    ParamDoc {
        key: "window_m",
        unit: "m",
        help: "Side of the square window scored around each map cell: a typical submap footprint (3 m of track × a 7 m swath at 3.5 m altitude ≈ 4.5 m square).",
        allowed: Allowed::closed(0.5, 200.0),
    },
    ParamDoc {
        key: "step_m",
        unit: "m",
        help: "Spacing of the window centres = the cell of matchability.tif.",
        allowed: Allowed::closed(0.05, 100.0),
    },
    ParamDoc {
        key: "min_coverage",
        unit: "",
        help: "Windows with a smaller fraction of observed cells are NaN in the map.",
        allowed: Allowed::Number {
            min: Bound::Open(0.0),
            max: Bound::Closed(1.0),
        },
    },
    ParamDoc {
        key: "residual_sigma_m",
        unit: "m",
        help: "1-sigma of a registration height residual (both submaps' cell noise and interpolation), used when links.csv gives none.",
        allowed: Allowed::closed(1e-4, 10.0),
    },
    ParamDoc {
        key: "residual_sigma_from_links",
        unit: "",
        help: "Take the residual sigma from the median residual_rms_m of the session's accepted SLAM links (the registration's own measure) when there are at least min_links.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "min_links",
        unit: "",
        help: "Accepted links needed before links.csv sets the residual sigma.",
        allowed: Allowed::count(1, 1_000_000),
    },
    ParamDoc {
        key: "residual_lag_one",
        unit: "",
        help: "Lag-one correlation of the residuals of neighbouring cells; sets the effective-sample factor ((1-rho)/(1+rho))^2. The default 9/104 is the model value for independent cell noise and bilinear interpolation (docs/matchability.md).",
        allowed: Allowed::Number {
            min: Bound::Closed(0.0),
            max: Bound::Open(1.0),
        },
    },
    ParamDoc {
        key: "cell_m",
        unit: "m",
        help: "Finest registration cell ([slam.submaps] cell_m); coarser rasters are used at their own cell.",
        allowed: Allowed::closed(0.005, 10.0),
    },
    ParamDoc {
        key: "levels",
        unit: "",
        help: "Pyramid levels ([slam.submaps] levels); the coarsest is searched over search_radius_m.",
        allowed: Allowed::count(1, 6),
    },
    ParamDoc {
        key: "search_radius_m",
        unit: "m",
        help: "Half-width of the coarse ambiguity search ([slam.registration] search_radius_m).",
        allowed: Allowed::closed(0.0, 50.0),
    },
    ParamDoc {
        key: "fine_ambiguity_radius_m",
        unit: "m",
        help: "Half-width of the finest-level ambiguity search ([slam.registration] fine_ambiguity_radius_m; 0 = off).",
        allowed: Allowed::closed(0.0, 20.0),
    },
    ParamDoc {
        key: "min_distinctiveness",
        unit: "",
        help: "A window is ambiguous when (s2 - s1)/s2 of its expected cost at zero offset and at its second local minimum is below this ([slam.registration] min_distinctiveness).",
        allowed: Allowed::Number {
            min: Bound::Closed(0.0),
            max: Bound::Open(1.0),
        },
    },
    ParamDoc {
        key: "max_sigma_m",
        unit: "m",
        help: "Directions whose predicted 1-sigma exceeds this are unobserved ([slam.registration] max_sigma_m).",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "relative_eigen_floor",
        unit: "",
        help: "Information eigenvalues below this fraction of the largest are unobserved ([slam.registration] relative_eigen_floor).",
        allowed: Allowed::open(0.0, 1.0),
    },
    ParamDoc {
        key: "min_signal_to_noise",
        unit: "",
        help: "A direction is observed only when its information exceeds this many standard deviations of the information gradient noise alone would give on a flat floor ([slam.registration] min_signal_to_noise).",
        allowed: Allowed::closed(0.0, 1000.0),
    },
    ParamDoc {
        key: "estimate_yaw",
        unit: "",
        help: "Include yaw in the information before marginalising it ([slam.registration] estimate_yaw).",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "min_lock_ratio",
        unit: "",
        help: "A direction is observed only when the terrain's cost curvature A exceeds this fraction of the lattice-lock stiffness L = n sigma_c^2/h^2 (A/L = squared ratio of the RMS height change across a cell to the cell noise); below 0.25 registrations erred by several cells in the validation (docs/matchability.md). 0 = off.",
        allowed: Allowed::closed(0.0, 100.0),
    },
    ParamDoc {
        key: "unconstrained_sigma_m",
        unit: "m",
        help: "The sigma written for a direction the terrain does not constrain (must exceed max_sigma_m).",
        allowed: Allowed::closed(0.01, 1e6),
    },
    ParamDoc {
        key: "max_windows",
        unit: "",
        help: "Refuse maps with more windows than this (memory and time guard).",
        allowed: Allowed::count(1, 1_000_000_000),
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_cross_field_rules_bite() {
        let p = MatchabilityParams::default();
        assert_eq!(p.check(), Ok(()));
        let cap = MatchabilityParams {
            unconstrained_sigma_m: 0.2,
            ..p.clone()
        };
        assert!(cap.check().unwrap_err().contains("unconstrained_sigma_m"));
        let small = MatchabilityParams {
            window_m: 1.0,
            ..p.clone()
        };
        assert!(small.check().unwrap_err().contains("4 coarsest cells"));
        let bad = MatchabilityParams { step_m: 0.0, ..p };
        assert!(bad.check().unwrap_err().contains("step_m"));
    }

    #[test]
    fn registration_model_follows_slam_defaults() {
        let r = MatchabilityParams::default().registration();
        assert_eq!(r, RegistrationParams::default());
    }
}
