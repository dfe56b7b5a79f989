//! `[merge]` parameters, their checks and their documentation.

use seachange_core::params::{Allowed, Bound, check_typed};
use seachange_core::stage::ParamDoc;
use serde::{Deserialize, Serialize};

/// Parameters of `[merge]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MergeParams {
    /// Session whose map the others are registered against first ("" = the first session).
    pub reference: String,
    /// Finest cell of the session height fields, m.
    pub cell_m: f64,
    /// Pyramid levels (each twice coarser); the coarsest is searched exhaustively.
    pub levels: usize,
    /// Half-width of the exhaustive horizontal search for the offset between two sessions, m.
    pub search_radius_m: f64,
    /// Pyramid level of the global search (0 = finest).
    pub search_level: usize,
    /// A pair is ambiguous when `(s₂ − s₁)/s₂` of the global search's best and second local
    /// minima is below this.
    pub min_distinctiveness: f64,
    /// Estimate a relative yaw between sessions (else translation only).
    pub estimate_yaw: bool,
    /// Most register → mask changed ground → re-register rounds per session pair.
    pub max_rounds: usize,
    /// Cells whose height residual exceeds this many robust sigmas are masked as changed.
    pub change_threshold_sigma: f64,
    /// ... and never a residual below this, m.
    pub min_change_m: f64,
    /// Residuals are averaged over a box of this width before the test, m.
    pub change_window_m: f64,
    /// A second, smaller box for small objects (stones, artefacts) that the main box
    /// averages below the threshold, m (0: off).
    pub small_change_window_m: f64,
    /// Masked cells are dilated by this distance, m.
    pub mask_dilation_m: f64,
    /// Minimum overlapping finest cells for a session-pair link.
    pub min_overlap_cells: usize,
    /// Floor of a session-pair link's 1-σ per translation axis, m.
    pub min_sigma_m: f64,
    /// Prior 1-σ of each session's depth-sensor bias, m.
    pub depth_bias_sigma_m: f64,
    /// Prior 1-σ of each session map's heading error, degrees.
    pub heading_sigma_deg: f64,
    /// Session-pair links whose squared Mahalanobis residual after the joint solve exceeds
    /// this are rejected (one at a time, worst first) and the anchors re-solved.
    pub link_gate_chi2: f64,
    /// GeoJSON zones kept out of the alignment ("" = none), relative to the config.
    pub exclude: String,
    /// After the rigid merge, the non-rigid joint solve over every session's submaps.
    pub nonrigid: bool,
    /// LBL beacons with the same id in several sessions are one variable of the merge.
    pub shared_beacons: bool,
}

impl Default for MergeParams {
    fn default() -> Self {
        MergeParams {
            reference: String::new(),
            cell_m: 0.1,
            levels: 4,
            search_radius_m: 12.0,
            search_level: 1,
            min_distinctiveness: 0.1,
            estimate_yaw: true,
            max_rounds: 4,
            change_threshold_sigma: 3.0,
            min_change_m: 0.03,
            change_window_m: 0.5,
            small_change_window_m: 0.3,
            mask_dilation_m: 0.3,
            min_overlap_cells: 2000,
            min_sigma_m: 0.005,
            depth_bias_sigma_m: 0.05,
            heading_sigma_deg: 0.3,
            link_gate_chi2: 18.47,
            exclude: String::new(),
            nonrigid: true,
            shared_beacons: true,
        }
    }
}

impl MergeParams {
    /// Check every value against its declared range ([`PARAM_DOCS`]) and the size of the
    /// global search; the message names the key.
    pub fn check(&self) -> Result<(), String> {
        check_typed(PARAM_DOCS, self)?;
        let lvl = self.search_level.min(self.levels - 1) as u32;
        let coarse = self.cell_m * f64::from(1u32 << lvl);
        let offsets = (2.0 * self.search_radius_m / coarse + 1.0).powi(2);
        if offsets > 1.0e6 {
            return Err(format!(
                "search_radius_m = {}: {offsets:.0} search offsets at the search level ({coarse} m cells); \
                 raise search_level or reduce the radius (at most 1e6)",
                self.search_radius_m
            ));
        }
        Ok(())
    }
}

/// Documentation of every `[merge]` key.
pub const PARAM_DOCS: &[ParamDoc] = &[
    ParamDoc {
        key: "reference",
        unit: "",
        help: "Session the others are reported against (\"\" = the first session in the config).",
        allowed: Allowed::Text,
    },
    ParamDoc {
        key: "cell_m",
        unit: "m",
        help: "Finest cell of the session height fields used for session-to-session registration.",
        allowed: Allowed::closed(0.01, 10.0),
    },
    ParamDoc {
        key: "levels",
        unit: "",
        help: "Pyramid levels (each twice coarser); the coarsest is searched exhaustively.",
        allowed: Allowed::count(1, 8),
    },
    ParamDoc {
        key: "search_radius_m",
        unit: "m",
        help: "Half-width of the global horizontal search between two sessions' maps (USBL offsets of 5-10 m are normal).",
        allowed: Allowed::positive(500.0),
    },
    ParamDoc {
        key: "search_level",
        unit: "",
        help: "Pyramid level of the global offset search (0 = finest; 1 = 2 x cell_m). Coarser levels are faster but lose small sites' detail.",
        allowed: Allowed::count(0, 7),
    },
    ParamDoc {
        key: "min_distinctiveness",
        unit: "",
        help: "A session pair is rejected as ambiguous when (s2 - s1)/s2 of the global search's best and second local minima is below this.",
        allowed: Allowed::Number {
            min: Bound::Closed(0.0),
            max: Bound::Open(1.0),
        },
    },
    ParamDoc {
        key: "estimate_yaw",
        unit: "",
        help: "Estimate a relative heading between sessions' maps besides the 3-D offset.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "max_rounds",
        unit: "",
        help: "Most register -> mask changed ground -> re-register rounds per session pair (stops when the mask is stable).",
        allowed: Allowed::count(1, 20),
    },
    ParamDoc {
        key: "change_threshold_sigma",
        unit: "sigma",
        help: "Cells whose height residual after alignment exceeds this many robust sigmas are masked as changed ground.",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "min_change_m",
        unit: "m",
        help: "The change mask never flags a residual smaller than this.",
        allowed: Allowed::closed(0.0, 100.0),
    },
    ParamDoc {
        key: "change_window_m",
        unit: "m",
        help: "Height residuals are averaged over a box this wide before the change test (change is spatially coherent; noise is not).",
        allowed: Allowed::closed(0.0, 10.0),
    },
    ParamDoc {
        key: "small_change_window_m",
        unit: "m",
        help: "A second, smaller box for the change test, so small objects moved or removed between sessions (stones, artefacts) that the main box averages below its threshold are masked too: its own robust sigma, and the floor min_change_m raised by sqrt(cells of the main box / cells of this box); 0 = off.",
        allowed: Allowed::closed(0.0, 10.0),
    },
    ParamDoc {
        key: "mask_dilation_m",
        unit: "m",
        help: "Cells masked as changed are dilated by this distance.",
        allowed: Allowed::closed(0.0, 10.0),
    },
    ParamDoc {
        key: "min_overlap_cells",
        unit: "",
        help: "Session pairs with fewer overlapping finest cells give no link.",
        allowed: Allowed::count(1, 1_000_000_000),
    },
    ParamDoc {
        key: "min_sigma_m",
        unit: "m",
        help: "No session-pair link is reported more certain than this 1-sigma per axis (map distortion the rigid model cannot represent).",
        allowed: Allowed::positive(10.0),
    },
    ParamDoc {
        key: "depth_bias_sigma_m",
        unit: "m",
        help: "Prior 1-sigma of each session's depth-sensor bias; the common vertical datum is their weighted mean.",
        allowed: Allowed::positive(100.0),
    },
    ParamDoc {
        key: "heading_sigma_deg",
        unit: "deg",
        help: "Prior 1-sigma of each session map's heading error (heading bias + DVL misalignment).",
        allowed: Allowed::positive(180.0),
    },
    ParamDoc {
        key: "link_gate_chi2",
        unit: "",
        help: "Session-pair links with a squared Mahalanobis residual above this after the joint solve are rejected (18.47 = 99.9 %, 4 dof).",
        allowed: Allowed::positive(10_000.0),
    },
    ParamDoc {
        key: "exclude",
        unit: "",
        help: "GeoJSON file of zones kept out of every session-pair registration (Polygon/MultiPolygon in the site CRS or EPSG:4326), relative to the config; drawn on the merged maps (the common frame), applied after a first merge places the sessions; \"\" for none. The zones are band 2 of merge/mask.tif.",
        allowed: Allowed::Text,
    },
    ParamDoc {
        key: "nonrigid",
        unit: "",
        help: "After the rigid merge, solve one graph of every session's submaps (inter-session submap registrations, each session's dead-reckoning chain and slam links, one anchor per session) so sessions may bend into each other (docs/merge.md); false: rigid only.",
        allowed: Allowed::Bool,
    },
    ParamDoc {
        key: "shared_beacons",
        unit: "",
        help: "LBL beacons with the same id in several sessions' session.toml are one variable of the merge, tied to each session by its beacon estimate relative to its own map (slam's beacons.csv); false when a beacon was moved between sessions under the same id.",
        allowed: Allowed::Bool,
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_bad_values_name_their_key() {
        assert!(MergeParams::default().check().is_ok());
        let bad = MergeParams {
            cell_m: -1.0,
            ..MergeParams::default()
        };
        assert!(bad.check().unwrap_err().contains("cell_m"));
        let bad = MergeParams {
            search_radius_m: 5000.0,
            ..MergeParams::default()
        };
        assert!(bad.check().unwrap_err().contains("search_radius_m"));
        let bad = MergeParams {
            levels: 0,
            ..MergeParams::default()
        };
        assert!(bad.check().unwrap_err().contains("levels"));
    }
}
