//! What a navigation run returns: the solution at ping times and the counts of what the
//! filter used and rejected.

use crate::Mode;
use crate::depth::DepthSolution;
use crate::model::Mat12;
use seachange_core::stage::Warning;
use seachange_core::state::DIM;
use serde::Serialize;

/// Counts of what the filter used and rejected.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct NavStats {
    /// Attitude samples used.
    pub attitude_used: u64,
    /// Attitude samples dropped (non-finite).
    pub attitude_dropped: u64,
    /// DVL samples used.
    pub dvl_used: u64,
    /// DVL samples without bottom lock (or NaN).
    pub dvl_no_bottom_lock: u64,
    /// DVL samples above `dvl_max_speed_mps`.
    pub dvl_too_fast: u64,
    /// Depth samples used.
    pub depth_used: u64,
    /// USBL fixes used.
    pub usbl_used: u64,
    /// USBL fixes rejected by the gate.
    pub usbl_rejected: u64,
    /// LBL ranges used.
    pub lbl_used: u64,
    /// LBL ranges rejected by the gate.
    pub lbl_rejected: u64,
    /// LBL ranges to beacons missing from session.toml.
    pub lbl_unknown_beacon: u64,
    /// Measurement updates skipped because S was not positive definite.
    pub singular_updates: u64,
    /// Longest interval without a DVL velocity, s.
    pub longest_dvl_gap_s: f64,
    /// USBL fixes used to initialise the horizontal position.
    pub init_usbl_fixes: u64,
}

/// The navigation solution at ping times.
#[derive(Debug, Clone)]
pub struct NavSolution {
    /// Which mode produced it.
    pub mode: Mode,
    /// Ping times, s.
    pub time_s: Vec<f64>,
    /// State at each ping time (layout of `seachange_core::state`).
    pub state: Vec<[f64; DIM]>,
    /// Covariance at each ping time.
    pub covariance: Vec<Mat12>,
    /// Counts.
    pub stats: NavStats,
    /// The depth series used (with its corrections).
    pub depth: DepthSolution,
    /// Warnings (fallbacks, dropouts, rejections).
    pub warnings: Vec<Warning>,
}
