//! `[[sessions]]`: one survey dive (epoch, start time, ping rate, aiding) and its lawn-mower
//! pattern, with their serde defaults.

use serde::{Deserialize, Serialize};

/// `[[sessions]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionSpec {
    /// Session name.
    pub name: String,
    /// Epoch surveyed.
    pub epoch: String,
    /// Start, UTC seconds since the UNIX epoch.
    pub start_time_s: f64,
    /// Survey pattern.
    pub pattern: PatternSpec,
    /// Multibeam ping rate, Hz.
    #[serde(default = "d_ping_rate")]
    pub ping_rate_hz: f64,
    /// Whether USBL fixes are recorded.
    #[serde(default = "d_true")]
    pub usbl: bool,
    /// Whether LBL ranges are recorded (needs `[[beacons]]`).
    #[serde(default = "d_true")]
    pub lbl: bool,
}

fn d_ping_rate() -> f64 {
    3.0
}
fn d_true() -> bool {
    true
}

/// `[sessions.pattern]`: lawnmower lines plus perpendicular cross lines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatternSpec {
    /// Pattern centre north, m.
    pub center_north_m: f64,
    /// Pattern centre east, m.
    pub center_east_m: f64,
    /// Direction of the main lines, degrees from north.
    #[serde(default)]
    pub line_heading_deg: f64,
    /// Length of each main line, m.
    pub line_length_m: f64,
    /// Spacing between main lines, m.
    #[serde(default = "d_spacing")]
    pub line_spacing_m: f64,
    /// Number of main lines.
    pub lines: usize,
    /// Number of cross lines.
    #[serde(default = "d_cross")]
    pub cross_lines: usize,
    /// Altitude above the seafloor, m.
    #[serde(default = "d_altitude")]
    pub altitude_m: f64,
    /// Speed over ground on lines, m/s.
    #[serde(default = "d_speed")]
    pub speed_mps: f64,
}

fn d_spacing() -> f64 {
    1.5
}
fn d_cross() -> usize {
    2
}
fn d_altitude() -> f64 {
    4.0
}
fn d_speed() -> f64 {
    0.15
}
