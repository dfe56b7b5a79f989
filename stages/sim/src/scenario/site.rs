//! `[site]` and the wreck's artefacts: the seafloor (depth, slope, texture, patches, ripples)
//! and the hull mound, cannons, anchors and ballast stones with their serde defaults.

use serde::{Deserialize, Serialize};

/// `[site]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteSpec {
    /// Local NED origin latitude, degrees (use the same origin in the pipeline config).
    pub origin_lat_deg: f64,
    /// Local NED origin longitude, degrees.
    pub origin_lon_deg: f64,
    /// Seafloor depth at the origin below the vertical datum, m.
    #[serde(default = "d_depth")]
    pub depth_m: f64,
    /// Regional slope: depth increase per metre north and per metre east.
    #[serde(default = "d_slope")]
    pub slope: [f64; 2],
    /// Terrain raster cell (the truth resolution), m.
    #[serde(default = "d_cell")]
    pub cell_m: f64,
    /// Seed of the terrain (same seafloor for every session and seed).
    #[serde(default = "d_terrain_seed")]
    pub terrain_seed: u64,
    /// Fractal sediment texture.
    #[serde(default)]
    pub texture: TextureSpec,
    /// Areas where the texture is damped (smooth, featureless sediment).
    #[serde(default)]
    pub low_texture: Vec<PatchSpec>,
    /// Sand-ripple fields.
    #[serde(default)]
    pub ripples: Vec<RippleSpec>,
}

fn d_depth() -> f64 {
    1300.0
}
fn d_slope() -> [f64; 2] {
    [0.01, -0.004]
}
fn d_cell() -> f64 {
    0.05
}
fn d_terrain_seed() -> u64 {
    7
}

/// `[site.texture]`: octave value noise with a power-law spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TextureSpec {
    /// Target RMS height of the texture, m.
    pub rms_m: f64,
    /// Longest wavelength (first octave lattice spacing), m.
    pub largest_m: f64,
    /// Shortest wavelength (last octave lattice spacing), m.
    pub smallest_m: f64,
    /// Hurst exponent: octave amplitude ∝ spacing^hurst.
    pub hurst: f64,
}

impl Default for TextureSpec {
    fn default() -> Self {
        TextureSpec {
            rms_m: 0.03,
            largest_m: 8.0,
            smallest_m: 0.1,
            hurst: 0.8,
        }
    }
}

/// `[[site.low_texture]]`: a disc where the texture is multiplied by `factor`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchSpec {
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Radius, m (the factor fades back to 1 over the outer 30 %).
    pub radius_m: f64,
    /// Texture multiplier inside.
    #[serde(default = "d_factor")]
    pub factor: f64,
}

fn d_factor() -> f64 {
    0.1
}

/// `[[site.ripples]]`: sinusoidal sand ripples inside a disc.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RippleSpec {
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Radius, m.
    pub radius_m: f64,
    /// Crest-to-crest wavelength, m.
    #[serde(default = "d_ripple_wl")]
    pub wavelength_m: f64,
    /// Amplitude (half crest-to-trough), m.
    #[serde(default = "d_ripple_amp")]
    pub amplitude_m: f64,
    /// Direction the crests run, degrees from north.
    #[serde(default)]
    pub crest_heading_deg: f64,
}

fn d_ripple_wl() -> f64 {
    0.6
}
fn d_ripple_amp() -> f64 {
    0.02
}

/// `[wreck]`: the hull mound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WreckSpec {
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Keel direction, degrees from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Mound length, m.
    #[serde(default = "d_hull_len")]
    pub length_m: f64,
    /// Mound width, m.
    #[serde(default = "d_hull_width")]
    pub width_m: f64,
    /// Mound height, m.
    #[serde(default = "d_hull_height")]
    pub height_m: f64,
    /// Spacing of the exposed frames (ribs), m.
    #[serde(default = "d_frame_spacing")]
    pub frame_spacing_m: f64,
    /// Frame width along the keel, m.
    #[serde(default = "d_frame_width")]
    pub frame_width_m: f64,
    /// Frame height above the mound, m.
    #[serde(default = "d_frame_height")]
    pub frame_height_m: f64,
}

fn d_hull_len() -> f64 {
    18.0
}
fn d_hull_width() -> f64 {
    5.0
}
fn d_hull_height() -> f64 {
    0.8
}
fn d_frame_spacing() -> f64 {
    0.6
}
fn d_frame_width() -> f64 {
    0.15
}
fn d_frame_height() -> f64 {
    0.12
}

/// `[[cannons]]`: a tapered cylinder lying on the seafloor, partly buried.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CannonSpec {
    /// Identifier (used by `removed` in an epoch).
    pub id: String,
    /// Centre north, m.
    pub north_m: f64,
    /// Centre east, m.
    pub east_m: f64,
    /// Muzzle direction, degrees from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Length, m.
    #[serde(default = "d_cannon_len")]
    pub length_m: f64,
    /// Breech diameter, m.
    #[serde(default = "d_cannon_dia")]
    pub diameter_m: f64,
    /// Buried fraction of the diameter (0 = lying on top, 0.5 = half buried).
    #[serde(default = "d_burial")]
    pub burial: f64,
}

fn d_cannon_len() -> f64 {
    2.4
}
fn d_cannon_dia() -> f64 {
    0.45
}
fn d_burial() -> f64 {
    0.3
}

/// `[[anchors]]`: shank, two arms and a stock, as capsules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnchorSpec {
    /// Identifier.
    pub id: String,
    /// Crown north, m.
    pub north_m: f64,
    /// Crown east, m.
    pub east_m: f64,
    /// Direction from crown to ring, degrees from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Shank length, m.
    #[serde(default = "d_shank")]
    pub shank_length_m: f64,
    /// Shank diameter, m.
    #[serde(default = "d_shank_dia")]
    pub diameter_m: f64,
}

fn d_shank() -> f64 {
    3.0
}
fn d_shank_dia() -> f64 {
    0.2
}

/// `[ballast]`: stones scattered in an ellipse over the hull.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallastSpec {
    /// Number of stones (ids `ballast-0` ...).
    pub count: usize,
    /// Ellipse semi-axis along the keel, m.
    #[serde(default = "d_ballast_along")]
    pub along_m: f64,
    /// Ellipse semi-axis across the keel, m.
    #[serde(default = "d_ballast_across")]
    pub across_m: f64,
    /// Stone size range (diameter), m.
    #[serde(default = "d_stone")]
    pub size_m: [f64; 2],
}

fn d_ballast_along() -> f64 {
    6.0
}
fn d_ballast_across() -> f64 {
    1.8
}
fn d_stone() -> [f64; 2] {
    [0.15, 0.4]
}
