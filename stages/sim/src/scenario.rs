//! Scenario files: the site, its epochs, the survey sessions, and the sensors with their errors.
//!
//! Every table is `deny_unknown_fields` with defaults, so a scenario can be as short as a site
//! origin, one epoch and one session. The shipped scenarios are `configs/scenarios/demo.toml`
//! and `configs/scenarios/monterrey.toml`, compiled in so `Scenario::builtin("demo")` works
//! without the files. See `docs/simulator.md` for every key.

use crate::error::SimError;
use seachange_survey::{Noise, Sensors};
use serde::{Deserialize, Serialize};
use std::path::Path;

const DEMO_TOML: &str = include_str!("../../../configs/scenarios/demo.toml");
const MONTERREY_TOML: &str = include_str!("../../../configs/scenarios/monterrey.toml");

/// Names of the compiled-in scenarios.
pub const BUILTIN_SCENARIOS: [&str; 2] = ["demo", "monterrey"];

/// A complete simulation scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The seafloor away from the wreck.
    pub site: SiteSpec,
    /// The hull mound with frames.
    #[serde(default)]
    pub wreck: Option<WreckSpec>,
    /// Cannons lying on the seafloor.
    #[serde(default)]
    pub cannons: Vec<CannonSpec>,
    /// Anchors.
    #[serde(default)]
    pub anchors: Vec<AnchorSpec>,
    /// Ballast stones scattered over the hull.
    #[serde(default)]
    pub ballast: Option<BallastSpec>,
    /// Epochs in time order; changes are cumulative (epoch k has the pits, spoil and removals
    /// of epochs 0..=k).
    pub epochs: Vec<EpochSpec>,
    /// Survey sessions.
    pub sessions: Vec<SessionSpec>,
    /// Sensor placement, noise, rates and unmodelled errors.
    #[serde(default)]
    pub sensors: SensorSpec,
    /// Tide, barometer and current.
    #[serde(default)]
    pub environment: EnvironmentSpec,
    /// LBL beacons (true positions).
    #[serde(default)]
    pub beacons: Vec<BeaconSpecTruth>,
}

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

/// The TOML text of a compiled-in scenario.
pub fn builtin_text(name: &str) -> Option<&'static str> {
    match name {
        "demo" => Some(DEMO_TOML),
        "monterrey" => Some(MONTERREY_TOML),
        _ => None,
    }
}

impl Scenario {
    /// A compiled-in scenario by name (`demo`, `monterrey`).
    pub fn builtin(name: &str) -> Result<Scenario, SimError> {
        let text = builtin_text(name).ok_or_else(|| SimError::UnknownScenario {
            name: name.to_string(),
            available: BUILTIN_SCENARIOS.join(", "),
        })?;
        Scenario::from_str_named(text, &format!("builtin:{name}"))
    }

    /// Load a scenario TOML file.
    pub fn from_file(path: &Path) -> Result<Scenario, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.to_path_buf(),
            action: "reading the scenario",
            source,
        })?;
        Scenario::from_str_named(&text, &path.display().to_string())
    }

    /// A built-in name or, when `name_or_path` names an existing file (or ends in `.toml`), that file.
    pub fn load(name_or_path: &str) -> Result<Scenario, SimError> {
        let p = Path::new(name_or_path);
        if p.is_file() || name_or_path.ends_with(".toml") {
            Scenario::from_file(p)
        } else {
            Scenario::builtin(name_or_path)
        }
    }

    /// Parse scenario text; `origin` names it in errors.
    pub fn from_str_named(text: &str, origin: &str) -> Result<Scenario, SimError> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            let message = match e.span() {
                Some(span) => {
                    let before = &text.as_bytes()[..span.start.min(text.len())];
                    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
                    let col = span.start
                        - before
                            .iter()
                            .rposition(|&b| b == b'\n')
                            .map_or(0, |p| p + 1)
                        + 1;
                    format!("line {line}, column {col}: {}", e.message().trim_end())
                }
                None => e.message().trim_end().to_string(),
            };
            SimError::Scenario {
                file: origin.to_string(),
                message,
            }
        })?;
        s.check(origin)?;
        Ok(s)
    }

    /// The session spec by name.
    pub fn session(&self, name: &str) -> Result<&SessionSpec, SimError> {
        self.sessions
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| SimError::UnknownSession {
                scenario: self.name.clone(),
                session: name.to_string(),
                available: self
                    .sessions
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Index of an epoch by name.
    pub fn epoch_index(&self, name: &str) -> Option<usize> {
        self.epochs.iter().position(|e| e.name == name)
    }

    fn check(&self, origin: &str) -> Result<(), SimError> {
        let err = |m: String| SimError::Scenario {
            file: origin.to_string(),
            message: m,
        };
        let site = &self.site;
        if !(-89.0..=89.0).contains(&site.origin_lat_deg)
            || !(-180.0..=360.0).contains(&site.origin_lon_deg)
        {
            return Err(err(
                "[site] origin_lat_deg must be in [-89, 89] and origin_lon_deg in [-180, 360]"
                    .into(),
            ));
        }
        if !(site.depth_m > 10.0 && site.depth_m < 11000.0) {
            return Err(err(format!(
                "[site] depth_m = {} must be between 10 and 11000 m",
                site.depth_m
            )));
        }
        if !(site.cell_m >= 0.005 && site.cell_m <= 1.0) {
            return Err(err(format!(
                "[site] cell_m = {} must be between 0.005 and 1 m",
                site.cell_m
            )));
        }
        let t = &site.texture;
        if !(t.rms_m >= 0.0
            && t.smallest_m > 0.0
            && t.largest_m >= t.smallest_m
            && t.largest_m <= 1000.0)
        {
            return Err(err(
                "[site.texture] needs rms_m >= 0 and 0 < smallest_m <= largest_m <= 1000".into(),
            ));
        }
        if self.epochs.is_empty() {
            return Err(err("needs at least one [[epochs]] entry".into()));
        }
        let mut ids: Vec<&str> = self.cannons.iter().map(|c| c.id.as_str()).collect();
        ids.extend(self.anchors.iter().map(|a| a.id.as_str()));
        let safe = |n: &str| {
            !n.is_empty()
                && !n.starts_with('.')
                && n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        };
        for (i, e) in self.epochs.iter().enumerate() {
            if !safe(&e.name) {
                return Err(err(format!(
                    "epoch name `{}` must use only letters, digits, '-', '_' and '.'",
                    e.name
                )));
            }
            if self.epochs[..i].iter().any(|p| p.name == e.name) {
                return Err(err(format!("epoch `{}` is defined twice", e.name)));
            }
            for r in &e.removed {
                let ballast = r
                    .strip_prefix("ballast-")
                    .and_then(|k| k.parse::<usize>().ok())
                    .is_some_and(|k| self.ballast.is_some_and(|b| k < b.count));
                if !ballast && !ids.contains(&r.as_str()) {
                    return Err(err(format!(
                        "epoch `{}` removes `{r}`, which is not a cannon, anchor or ballast stone id (ids: {})",
                        e.name,
                        ids.join(", ")
                    )));
                }
            }
            for p in &e.pits {
                if !(p.depth_m > 0.0 && p.length_m > 0.0 && p.width_m > 0.0) {
                    return Err(err(format!(
                        "epoch `{}`: pits need positive length_m, width_m and depth_m",
                        e.name
                    )));
                }
            }
            for (kind, sheets) in [("scour", &e.scour), ("deposit", &e.deposit)] {
                for t in sheets {
                    let ok = [t.length_m, t.width_m, t.thickness_m, t.taper_m]
                        .iter()
                        .all(|v| v.is_finite() && *v > 0.0);
                    if !ok {
                        return Err(err(format!(
                            "epoch `{}`: {kind} needs positive length_m, width_m, thickness_m and taper_m",
                            e.name
                        )));
                    }
                }
            }
        }
        if self.sessions.is_empty() {
            return Err(err("needs at least one [[sessions]] entry".into()));
        }
        for (i, s) in self.sessions.iter().enumerate() {
            if !safe(&s.name) {
                return Err(err(format!(
                    "session name `{}` must use only letters, digits, '-', '_' and '.'",
                    s.name
                )));
            }
            if self.sessions[..i].iter().any(|p| p.name == s.name) {
                return Err(err(format!("session `{}` is defined twice", s.name)));
            }
            if self.epoch_index(&s.epoch).is_none() {
                return Err(err(format!(
                    "session `{}` surveys epoch `{}`, which is not in [[epochs]]",
                    s.name, s.epoch
                )));
            }
            let p = &s.pattern;
            if p.lines == 0 || !(p.line_length_m > 0.0) || !(p.line_spacing_m > 0.0) {
                return Err(err(format!(
                    "session `{}`: pattern needs lines >= 1, line_length_m > 0, line_spacing_m > 0",
                    s.name
                )));
            }
            let speed_ok = p.speed_mps > 0.01 && p.speed_mps < 3.0;
            let altitude_ok = p.altitude_m > 0.5 && p.altitude_m < 50.0;
            if !(speed_ok && altitude_ok) {
                return Err(err(format!(
                    "session `{}`: speed_mps must be in (0.01, 3) and altitude_m in (0.5, 50)",
                    s.name
                )));
            }
            if !(s.ping_rate_hz > 0.0 && s.ping_rate_hz <= 50.0) {
                return Err(err(format!(
                    "session `{}`: ping_rate_hz must be in (0, 50]",
                    s.name
                )));
            }
            if !s.start_time_s.is_finite() {
                return Err(err(format!(
                    "session `{}`: start_time_s must be finite",
                    s.name
                )));
            }
            if s.lbl && self.beacons.is_empty() {
                return Err(err(format!(
                    "session `{}` has lbl = true but the scenario has no [[beacons]]",
                    s.name
                )));
            }
        }
        let r = &self.sensors.rates;
        for (name, v) in [
            ("attitude_hz", r.attitude_hz),
            ("dvl_hz", r.dvl_hz),
            ("depth_hz", r.depth_hz),
            ("usbl_hz", r.usbl_hz),
            ("lbl_hz", r.lbl_hz),
            ("env_hz", r.env_hz),
        ] {
            if !(v > 0.0 && v <= 100.0) {
                return Err(err(format!(
                    "[sensors.rates] {name} = {v} must be in (0, 100]"
                )));
            }
        }
        let so = &self.sensors.sonar;
        if so.beams == 0
            || so.beams > 4096
            || !(so.fov_deg > 0.0 && so.fov_deg < 170.0)
            || !(so.max_range_m > 0.0)
        {
            return Err(err(
                "[sensors.sonar] needs 1..=4096 beams, 0 < fov_deg < 170 and max_range_m > 0"
                    .into(),
            ));
        }
        if let Some((name, v)) = self.sensors.noise.first_invalid() {
            return Err(err(format!(
                "[sensors.noise] {name} = {v} must be finite and >= 0"
            )));
        }
        if self.environment.tide.iter().any(|c| !(c.period_h > 0.0)) {
            return Err(err("[[environment.tide]] period_h must be > 0".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse() {
        for name in BUILTIN_SCENARIOS {
            let s = Scenario::builtin(name).unwrap();
            assert_eq!(s.name, name);
            assert!(!s.sessions.is_empty());
        }
        let d = Scenario::builtin("demo").unwrap();
        let names: Vec<&str> = d.sessions.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["pre-large", "pre-small", "post"]);
    }

    #[test]
    fn unknown_key_and_bad_reference_are_reported() {
        let text = DEMO_TOML.replace("[site]", "[site]\nbogus_key = 1");
        let e = Scenario::from_str_named(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.toml") && e.contains("bogus_key") && e.contains("line"),
            "{e}"
        );
        let text = DEMO_TOML.replacen("epoch = \"post\"", "epoch = \"later\"", 1);
        let e = Scenario::from_str_named(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("later"), "{e}");
        let e = Scenario::builtin("nope").unwrap_err().to_string();
        assert!(e.contains("demo"), "{e}");
        let d = Scenario::builtin("demo").unwrap();
        assert!(
            d.session("zzz")
                .unwrap_err()
                .to_string()
                .contains("pre-large")
        );
    }
}
