//! `[change]`: the defaults every `[[changes]]` pair uses.

use seachange_core::methods::{METHOD_NAMES, NAV_METHODS, NavMethod};
use seachange_core::params::{Allowed, Bound, check_typed};
use seachange_core::stage::ParamDoc;
use serde::{Deserialize, Serialize};

/// Parameters of `[change]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChangeParams {
    /// Confidence of the significance test and of the posterior threshold (0.5–0.9999).
    pub confidence: f64,
    /// Navigation methods to difference.
    pub methods: Vec<String>,
    /// Side of the spatial-coherence window, cells (odd, ≥ 3).
    pub coherence_window_cells: usize,
    /// Same-sign neighbour fraction at or below which the coherence likelihood is lowest.
    pub coherence_low: f64,
    /// Same-sign neighbour fraction at or above which the coherence likelihood is highest.
    pub coherence_high: f64,
    /// Smallest area of a connected patch of significant change, m².
    pub min_area_m2: f64,
    /// Family-wise false-alarm probability of the strong-cell test that keeps a patch smaller
    /// than `min_area_m2` (0: off).
    pub strong_cell_alpha: f64,
    /// Independent looks a cell's soundings count as at most (beams of one ping share attitude
    /// error; a cell's median does not average down beyond a few passes).
    pub independent_looks: u32,
    /// Time-varying tide-model residual within a session (1-σ), m.
    pub tide_residual_m: f64,
    /// Time-varying barometric residual within a session (1-σ), hPa.
    pub barometer_residual_hpa: f64,
    /// Scale σ_Δ per slope class so that |Δ|/σ_Δ on stable ground has unit NMAD (xDEM-style
    /// heteroscedastic calibration); false publishes the error model alone.
    pub calibrate_sigma: bool,
    /// Quantile of |Δ|/σ_Δ on stable ground the calibration matches to a unit normal's
    /// (0.5 = xDEM's NMAD; higher = nearer the tail the test works in; default 0.8).
    pub calibration_quantile: f64,
    /// Global search radius of the rigid alignment of dr/aided/slam maps, m.
    pub search_radius_m: f64,
    /// IHO S-44 TVU constant a, m.
    pub tvu_a_m: f64,
    /// IHO S-44 TVU depth coefficient b.
    pub tvu_b: f64,
    /// Width of the elevation-change histogram bins, m.
    pub histogram_bin_m: f64,
    /// Histogram range ±, m (changes beyond go into the end bins).
    pub histogram_range_m: f64,
    /// Optional GeoJSON file of budget zones (polygons in the site CRS), relative to the config.
    pub zones: String,
    /// Radius of the vehicle's footprint in the occupancy map, m.
    pub occupancy_radius_m: f64,
    /// Largest altitude above the seabed counted in the occupancy map, m.
    pub occupancy_max_altitude_m: f64,
    /// Block sides of the multi-scale significance test, m (empty: per-cell test only).
    pub block_scales_m: Vec<f64>,
    /// Family-wise false-alarm probability of all block tests of one pair and method.
    pub multiscale_alpha: f64,
    /// Detection probability the minimum detectable change is defined at.
    pub mdc_power: f64,
    /// Keep every block test's threshold at or above 3·Φ⁻¹(`mdc_power`) (4.93 at 0.95) and
    /// calibrate each block scale at the upper `mdc_power` confidence bound of its quantile, so
    /// a change at the MDC is detected at least `mdc_power` of the time and one of half of it
    /// at most 1 − `mdc_power`.
    pub sharp_mdc: bool,
    /// Block side of the local horizontal co-registration, m (0: off).
    pub local_shift_block_m: f64,
    /// Prior 1-σ of the local horizontal shift, m.
    pub local_shift_sigma_m: f64,
    /// Monitoring series: compare every consecutive epoch pair and the first with the last
    /// (the pairs are added to `[[changes]]` by the site config, see `change_pairs`).
    pub series: bool,
    /// Also compare the gap-filled cells of each side's `surface_<method>.tif` (counted and
    /// published as `interpolated_cells`); false compares observed cells only.
    pub use_interpolated: bool,
}

impl Default for ChangeParams {
    fn default() -> Self {
        ChangeParams {
            confidence: 0.95,
            methods: NAV_METHODS.iter().map(|m| m.name.to_string()).collect(),
            coherence_window_cells: 5,
            coherence_low: 0.5,
            coherence_high: 0.85,
            min_area_m2: 0.05,
            strong_cell_alpha: 0.05,
            independent_looks: 4,
            tide_residual_m: 0.005,
            barometer_residual_hpa: 0.2,
            calibrate_sigma: true,
            calibration_quantile: 0.8,
            search_radius_m: 12.0,
            tvu_a_m: 0.15,
            tvu_b: 0.0075,
            histogram_bin_m: 0.01,
            histogram_range_m: 1.0,
            zones: String::new(),
            occupancy_radius_m: 1.0,
            occupancy_max_altitude_m: 5.0,
            block_scales_m: vec![0.25, 0.5, 1.0, 2.0],
            multiscale_alpha: 0.05,
            mdc_power: 0.95,
            sharp_mdc: true,
            local_shift_block_m: 2.0,
            local_shift_sigma_m: 0.02,
            series: false,
            use_interpolated: false,
        }
    }
}

impl ChangeParams {
    /// Check every value against its declared range ([`PARAM_DOCS`]), then the rules that
    /// involve several values or more than a range; a message naming the key on failure.
    pub fn check(&self) -> Result<(), String> {
        check_typed(PARAM_DOCS, self)?;
        NavMethod::check_list(&self.methods)?;
        let w = self.coherence_window_cells;
        if w.is_multiple_of(2) {
            return Err(format!("coherence_window_cells = {w}: must be odd"));
        }
        if self.coherence_high <= self.coherence_low {
            return Err(format!(
                "coherence_low = {}, coherence_high = {}: need low < high",
                self.coherence_low, self.coherence_high
            ));
        }
        let s = &self.block_scales_m;
        if s.len() > 8 || !s.windows(2).all(|w| w[0] < w[1]) {
            return Err(format!(
                "block_scales_m = {s:?}: at most 8 increasing sides (e.g. [0.25, 0.5, 1.0, 2.0])"
            ));
        }
        if self.local_shift_block_m != 0.0 && self.local_shift_block_m < 0.25 {
            return Err(format!(
                "local_shift_block_m = {}: 0 (off) or in [0.25, 50] m",
                self.local_shift_block_m
            ));
        }
        if self.histogram_range_m / self.histogram_bin_m > 100_000.0 {
            return Err(
                "histogram_range_m / histogram_bin_m: more than 100 000 bins per side".into(),
            );
        }
        Ok(())
    }

    /// The methods as [`NavMethod`]s (after [`check`](Self::check)).
    pub fn nav_methods(&self) -> Vec<NavMethod> {
        self.methods
            .iter()
            .filter_map(|m| NavMethod::by_name(m))
            .collect()
    }
}

/// Documentation of every key of `[change]`.
pub const PARAM_DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "confidence",
        unit: "",
        help: "confidence of the per-cell test and of the posterior probability a cell must reach to count as changed (0.95)",
        allowed: Allowed::closed(0.5, 0.9999),
    },
    ParamDoc {
        key: "methods",
        unit: "",
        help: "navigation methods to difference: any of \"dr\", \"aided\", \"slam\", \"merged\"",
        allowed: Allowed::OneOf(&METHOD_NAMES),
    },
    ParamDoc {
        key: "coherence_window_cells",
        unit: "cells",
        help: "side of the Bayesian spatial-coherence window (odd; 5 = the GCD default 5 × 5)",
        allowed: Allowed::count(3, 51),
    },
    ParamDoc {
        key: "coherence_low",
        unit: "",
        help: "fraction of same-sign neighbours at or below which coherence gives the least support (0.5 = what noise gives)",
        allowed: Allowed::Number {
            min: Bound::Closed(0.0),
            max: Bound::Open(1.0),
        },
    },
    ParamDoc {
        key: "coherence_high",
        unit: "",
        help: "fraction of same-sign neighbours at or above which coherence gives the most support",
        allowed: Allowed::positive(1.0),
    },
    ParamDoc {
        key: "min_area_m2",
        unit: "m²",
        help: "smallest connected patch of significant change kept (smaller patches are cleared)",
        allowed: Allowed::closed(0.0, 1_000_000.0),
    },
    ParamDoc {
        key: "strong_cell_alpha",
        unit: "",
        help: "a patch smaller than min_area_m2 is kept when it holds at least two cells with |Δ|/σ_Δ ≥ Φ⁻¹(1 − α/(2N)), N the compared cells: by Bonferroni such a cell appears on stable ground with probability ≤ α per pair and method, so a small object (a dropped stone, a recovered artefact) counts as change however small; 0 = off",
        allowed: Allowed::closed(0.0, 0.5),
    },
    ParamDoc {
        key: "independent_looks",
        unit: "",
        help: "most independent looks a cell's soundings count as in the sounding term of σ",
        allowed: Allowed::count(1, 10_000),
    },
    ParamDoc {
        key: "tide_residual_m",
        unit: "m",
        help: "1-σ of the tide model's residual varying within a session (the constant part is aligned away)",
        allowed: Allowed::closed(0.0, 10.0),
    },
    ParamDoc {
        key: "barometer_residual_hpa",
        unit: "hPa",
        help: "1-σ of the barometric correction's residual varying within a session (1 hPa ≈ 1 cm)",
        allowed: Allowed::closed(0.0, 100.0),
    },
    ParamDoc {
        key: "calibrate_sigma",
        unit: "",
        help: "scale σ_Δ per slope class so |Δ|/σ_Δ has unit NMAD on stable ground (false: the error model alone)",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "calibration_quantile",
        unit: "",
        help: "quantile of |Δ|/σ_Δ on stable ground the calibration matches to a unit normal's: 0.5 = xDEM's NMAD; higher values calibrate nearer the tail the significance test works in but are more sensitive to undetected change (0.8)",
        allowed: Allowed::closed(0.5, 0.99),
    },
    ParamDoc {
        key: "search_radius_m",
        unit: "m",
        help: "global search radius of the rigid alignment of dr, aided and slam maps (merged is used as merged)",
        allowed: Allowed::closed(0.0, 100.0),
    },
    ParamDoc {
        key: "tvu_a_m",
        unit: "m",
        help: "IHO S-44 total vertical uncertainty constant a (0.15 = Exclusive Order)",
        allowed: Allowed::closed(0.0, 10.0),
    },
    ParamDoc {
        key: "tvu_b",
        unit: "",
        help: "IHO S-44 depth-dependent coefficient b (0.0075 = Exclusive Order)",
        allowed: Allowed::closed(0.0, 1.0),
    },
    ParamDoc {
        key: "histogram_bin_m",
        unit: "m",
        help: "width of the elevation-change distribution's bins",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "histogram_range_m",
        unit: "m",
        help: "the histogram covers ± this; larger changes fall into the end bins",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "zones",
        unit: "",
        help: "GeoJSON file of budget zones (Polygon/MultiPolygon features in the site CRS or in EPSG:4326 longitude/latitude, `name` property), relative to the config; \"\" for none",
        allowed: Allowed::Text,
    },
    ParamDoc {
        key: "occupancy_radius_m",
        unit: "m",
        help: "radius of the vehicle's footprint in the occupancy map (about half a work-class ROV's width)",
        allowed: Allowed::closed(0.05, 20.0),
    },
    ParamDoc {
        key: "occupancy_max_altitude_m",
        unit: "m",
        help: "time is counted in the occupancy map only while the vehicle is at most this high above the seabed",
        allowed: Allowed::positive(1000.0),
    },
    ParamDoc {
        key: "block_scales_m",
        unit: "m",
        help: "block sides of the multi-scale significance test (mean change over blocks with a spatially correlated σ; half-overlapping lattice); [] for the per-cell test only",
        allowed: Allowed::closed(0.05, 20.0),
    },
    ParamDoc {
        key: "multiscale_alpha",
        unit: "",
        help: "family-wise false-alarm probability of all block tests of one pair and method (Bonferroni over scales and blocks)",
        allowed: Allowed::positive(0.5),
    },
    ParamDoc {
        key: "mdc_power",
        unit: "",
        help: "detection probability at the minimum detectable change (mdc_<method>.tif)",
        allowed: Allowed::closed(0.5, 0.999),
    },
    ParamDoc {
        key: "sharp_mdc",
        unit: "",
        help: "every block test's z at least 3·Φ⁻¹(mdc_power) (4.93) and each scale's calibration factor at its upper mdc_power confidence bound, so a change at the MDC is detected at least mdc_power of the time and one of half of it at most 1 − mdc_power (false: Bonferroni's z and the point estimate alone)",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "local_shift_block_m",
        unit: "m",
        help: "block side of the local horizontal co-registration (a shift per block fitted on stable ground removes shifted-edge artifacts); 0 = off",
        allowed: Allowed::closed(0.0, 50.0),
    },
    ParamDoc {
        key: "local_shift_sigma_m",
        unit: "m",
        help: "prior 1-σ of the local horizontal shift (ridge towards 0; shifts are capped at 3×)",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "series",
        unit: "",
        help: "monitoring series: also compare every consecutive pair of epochs (in order of first appearance in [[sessions]], which must be the order of their first pings) and the first epoch with the last, and write changes/series.csv with cumulative volumes",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "use_interpolated",
        unit: "",
        help: "also compare the gap-filled cells of each side's surface_<method>.tif (band 3 interpolated = 1, where the bathymetry has no observed cell; their σ is at least the fill σ of band 2); the compared cells resting on an interpolated elevation are counted as interpolated_cells in budget_<method>.json, statistics.csv, summary.json and the report. false (default): observed cells only, outputs unchanged",
        allowed: Allowed::Bool,
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    type Edit = Box<dyn FnOnce(&mut ChangeParams)>;

    fn with(f: impl FnOnce(&mut ChangeParams)) -> Result<(), String> {
        let mut p = ChangeParams::default();
        f(&mut p);
        p.check()
    }

    #[test]
    fn defaults_pass_and_bad_multiscale_keys_name_themselves() {
        assert_eq!(with(|_| {}), Ok(()));
        assert_eq!(with(|p| p.block_scales_m.clear()), Ok(()));
        assert_eq!(with(|p| p.local_shift_block_m = 0.0), Ok(()));
        let cases: [(&str, Edit); 6] = [
            (
                "block_scales_m",
                Box::new(|p| p.block_scales_m = vec![1.0, 0.5]),
            ),
            (
                "block_scales_m",
                Box::new(|p| p.block_scales_m = vec![0.01]),
            ),
            ("multiscale_alpha", Box::new(|p| p.multiscale_alpha = 0.0)),
            ("mdc_power", Box::new(|p| p.mdc_power = 0.2)),
            (
                "local_shift_block_m",
                Box::new(|p| p.local_shift_block_m = 0.1),
            ),
            (
                "local_shift_sigma_m",
                Box::new(|p| p.local_shift_sigma_m = -1.0),
            ),
        ];
        for (key, f) in cases {
            let e = with(f).expect_err(key);
            assert!(e.starts_with(key), "{key}: {e}");
        }
    }
}
