//! `[[epochs]]`: what changes at the site between surveys (removed objects, pits, spoil
//! heaps, scour and deposit sheets) with their serde defaults.

use serde::{Deserialize, Serialize};

/// `[[epochs]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpochSpec {
    /// Epoch name (sessions refer to it).
    pub name: String,
    /// Test pits dug in this epoch.
    #[serde(default)]
    pub pits: Vec<PitSpec>,
    /// Spoil piles dumped in this epoch.
    #[serde(default)]
    pub spoil: Vec<SpoilSpec>,
    /// Ids of artifacts recovered (removed) in this epoch.
    #[serde(default)]
    pub removed: Vec<String>,
    /// Thin scour sheets (thruster wash, slumped walls) in this epoch.
    #[serde(default)]
    pub scour: Vec<SheetSpec>,
    /// Thin deposit sheets (plume fallout, infill) in this epoch.
    #[serde(default)]
    pub deposit: Vec<SheetSpec>,
}

/// `[[epochs.scour]]` / `[[epochs.deposit]]`: a thin elliptical layer removed or laid down,
/// flat over the middle and tapered at the rim (the subtle change of an excavation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SheetSpec {
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Long-axis direction, degrees from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Length (long axis), m.
    #[serde(default = "d_sheet_len")]
    pub length_m: f64,
    /// Width, m.
    #[serde(default = "d_sheet_width")]
    pub width_m: f64,
    /// Thickness removed or deposited, m.
    #[serde(default = "d_sheet_thickness")]
    pub thickness_m: f64,
    /// Width of the rim over which the thickness fades to 0, m.
    #[serde(default = "d_sheet_taper")]
    pub taper_m: f64,
}

fn d_sheet_len() -> f64 {
    3.0
}
fn d_sheet_width() -> f64 {
    2.0
}
fn d_sheet_thickness() -> f64 {
    0.03
}
fn d_sheet_taper() -> f64 {
    0.5
}

/// `[[epochs.pits]]`: a rectangular excavation with sloped walls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PitSpec {
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Long-side direction, degrees from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Length, m.
    #[serde(default = "d_pit_len")]
    pub length_m: f64,
    /// Width, m.
    #[serde(default = "d_pit_width")]
    pub width_m: f64,
    /// Depth below the pre-excavation surface, m.
    #[serde(default = "d_pit_depth")]
    pub depth_m: f64,
}

fn d_pit_len() -> f64 {
    2.0
}
fn d_pit_width() -> f64 {
    1.5
}
fn d_pit_depth() -> f64 {
    0.2
}

/// `[[epochs.spoil]]`: a Gaussian heap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpoilSpec {
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Radius (2 σ of the Gaussian), m.
    #[serde(default = "d_spoil_r")]
    pub radius_m: f64,
    /// Peak height, m.
    #[serde(default = "d_spoil_h")]
    pub height_m: f64,
}

fn d_spoil_r() -> f64 {
    1.2
}
fn d_spoil_h() -> f64 {
    0.25
}
