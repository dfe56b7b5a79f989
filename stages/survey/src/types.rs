//! The in-memory survey data model: one [`Bundle`] per dive session, struct-of-arrays time
//! series per sensor with `time_s` in UTC seconds since the UNIX epoch, sorted ascending.
//!
//! This is the contract between ingest (which fills it from a bundle folder), the simulator
//! (which produces it and writes it as a bundle folder) and navigation/SLAM (which read it).
//! Angles are kept in degrees exactly as in the files; consumers convert.

use seachange_core::stage::Warning;
use serde::{Deserialize, Serialize};

/// Attitude: nav/attitude.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Attitude {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Roll, degrees.
    pub roll_deg: Vec<f64>,
    /// Pitch, degrees.
    pub pitch_deg: Vec<f64>,
    /// Heading (true, clockwise from north), degrees in [0, 360].
    pub heading_deg: Vec<f64>,
}

/// DVL bottom-track velocity in the DVL frame: nav/dvl.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Dvl {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Velocity along DVL x, m/s (NaN without bottom lock).
    pub vx_mps: Vec<f64>,
    /// Velocity along DVL y, m/s (NaN without bottom lock).
    pub vy_mps: Vec<f64>,
    /// Velocity along DVL z, m/s (NaN without bottom lock).
    pub vz_mps: Vec<f64>,
    /// Bottom lock flag.
    pub bottom_lock: Vec<bool>,
}

/// Absolute pressure at the depth sensor: nav/depth.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Depth {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Absolute pressure (including atmosphere), dbar.
    pub pressure_dbar: Vec<f64>,
}

/// USBL fixes of the vehicle's transponder: nav/usbl.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Usbl {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// WGS84 latitude, degrees.
    pub lat_deg: Vec<f64>,
    /// WGS84 longitude, degrees.
    pub lon_deg: Vec<f64>,
    /// Depth below the vertical datum, m.
    pub depth_m: Vec<f64>,
}

/// LBL slant ranges: nav/lbl.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lbl {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Index into `beacon_ids` for each row.
    pub beacon: Vec<u32>,
    /// Slant range from the vehicle's LBL transducer to the beacon, m.
    pub range_m: Vec<f64>,
    /// Beacon ids as written in the file, sorted; `beacon[i]` indexes this.
    pub beacon_ids: Vec<String>,
}

/// Multibeam soundings grouped by ping: sonar/pings.parquet or sonar/pings.csv.
///
/// Ping `p` owns soundings `ping_start[p] .. ping_start[p + 1]`, sorted by beam.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Pings {
    /// Ping times, s, strictly increasing.
    pub ping_time_s: Vec<f64>,
    /// Offsets into the sounding arrays; length `pings + 1`.
    pub ping_start: Vec<u32>,
    /// Beam number of each sounding.
    pub beam: Vec<u32>,
    /// Beam angle in the sonar frame from +z toward +y (starboard), degrees.
    pub angle_deg: Vec<f32>,
    /// Slant range from the acoustic centre, m.
    pub range_m: Vec<f32>,
}

impl Pings {
    /// Number of pings.
    pub fn len(&self) -> usize {
        self.ping_time_s.len()
    }

    /// True when there are no pings.
    pub fn is_empty(&self) -> bool {
        self.ping_time_s.is_empty()
    }

    /// Number of soundings.
    pub fn soundings(&self) -> usize {
        self.beam.len()
    }

    /// Sounding index range of ping `p`.
    pub fn range_of(&self, p: usize) -> std::ops::Range<usize> {
        self.ping_start[p] as usize..self.ping_start[p + 1] as usize
    }

    /// Check that offsets and arrays fit together: all sounding arrays have the same length,
    /// `ping_start` has `pings + 1` non-decreasing entries from 0 to the sounding count (an
    /// empty `ping_start` is accepted when there are neither pings nor soundings). After this
    /// returns `Ok`, [`Pings::range_of`] cannot go out of bounds for `p < len()`.
    pub fn check_layout(&self) -> Result<(), String> {
        let n = self.beam.len();
        if self.angle_deg.len() != n || self.range_m.len() != n {
            return Err(format!(
                "beam, angle_deg and range_m have {}, {} and {} values; they must be equal",
                n,
                self.angle_deg.len(),
                self.range_m.len()
            ));
        }
        if self.ping_start.is_empty() && self.ping_time_s.is_empty() && n == 0 {
            return Ok(());
        }
        if self.ping_start.len() != self.ping_time_s.len() + 1 {
            return Err(format!(
                "ping_start has {} entries for {} pings; it needs pings + 1",
                self.ping_start.len(),
                self.ping_time_s.len()
            ));
        }
        if self.ping_start.first() != Some(&0)
            || self.ping_start.last().map(|&l| l as usize) != Some(n)
        {
            return Err(format!(
                "ping_start must run from 0 to the sounding count {n}"
            ));
        }
        if self.ping_start.windows(2).any(|w| w[1] < w[0]) {
            return Err("ping_start must be non-decreasing".into());
        }
        Ok(())
    }
}

/// Tide: env/tide.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tide {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Sea-surface height above the vertical datum, m.
    pub height_m: Vec<f64>,
}

/// Barometric pressure at the sea surface: env/barometer.csv.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Barometer {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Atmospheric pressure, hPa.
    pub pressure_hpa: Vec<f64>,
}

/// A CTD profile: env/ctd.csv (sorted by pressure).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ctd {
    /// Sea pressure, dbar.
    pub pressure_dbar: Vec<f64>,
    /// In-situ temperature, °C.
    pub temperature_c: Vec<f64>,
    /// Practical salinity, PSU.
    pub salinity_psu: Vec<f64>,
}

/// A sensor's placement on the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorMount {
    /// Position of the sensor in the body frame (x fwd, y stbd, z down), m.
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// body_from_sensor as ZYX [roll, pitch, yaw], degrees.
    #[serde(default)]
    pub mount_rpy_deg: [f64; 3],
}

impl Default for SensorMount {
    fn default() -> Self {
        SensorMount {
            lever_arm_m: [0.0; 3],
            mount_rpy_deg: [0.0; 3],
        }
    }
}

/// `[sensors]` of session.toml.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// DVL.
    #[serde(default)]
    pub dvl: SensorMount,
    /// Multibeam sonar.
    #[serde(default)]
    pub sonar: SensorMount,
    /// Pressure depth sensor.
    #[serde(default)]
    pub depth: SensorMount,
    /// USBL transponder.
    #[serde(default)]
    pub usbl: SensorMount,
    /// LBL transducer.
    #[serde(default)]
    pub lbl: SensorMount,
}

impl Sensors {
    /// The mounts of the example work-class ROV used throughout the project: the
    /// `session.toml` of docs/bundle-format.md §6, the simulator's default `[sensors.mounts]`
    /// (docs/simulator.md), the sample bundle and the navigation stage's synthetic sessions.
    /// Lever arms in the body frame (x forward, y starboard, z down), m:
    ///
    /// | sensor | lever_arm_m | mount_rpy_deg |
    /// | --- | --- | --- |
    /// | dvl | [0.35, 0.0, 0.55] | [0, 0, 45] (yawed 45°) |
    /// | sonar | [0.9, 0.05, 0.6] | [0, 2, 0] (pitched 2°) |
    /// | depth | [-0.2, 0.1, -0.25] | [0, 0, 0] |
    /// | usbl | [-0.5, 0.0, -0.9] | [0, 0, 0] |
    /// | lbl | [-0.4, -0.1, -0.85] | [0, 0, 0] |
    pub fn example_rov() -> Self {
        Sensors {
            dvl: SensorMount {
                lever_arm_m: [0.35, 0.0, 0.55],
                mount_rpy_deg: [0.0, 0.0, 45.0],
            },
            sonar: SensorMount {
                lever_arm_m: [0.9, 0.05, 0.6],
                mount_rpy_deg: [0.0, 2.0, 0.0],
            },
            depth: SensorMount {
                lever_arm_m: [-0.2, 0.1, -0.25],
                mount_rpy_deg: [0.0; 3],
            },
            usbl: SensorMount {
                lever_arm_m: [-0.5, 0.0, -0.9],
                mount_rpy_deg: [0.0; 3],
            },
            lbl: SensorMount {
                lever_arm_m: [-0.4, -0.1, -0.85],
                mount_rpy_deg: [0.0; 3],
            },
        }
    }
}

/// `[sonar]` of session.toml (informational).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SonarInfo {
    /// Beams per ping.
    #[serde(default = "default_beams")]
    pub beams: u32,
    /// Fan width, degrees.
    #[serde(default = "default_fov")]
    pub fov_deg: f64,
}

fn default_beams() -> u32 {
    256
}
fn default_fov() -> f64 {
    90.0
}

impl Default for SonarInfo {
    fn default() -> Self {
        SonarInfo {
            beams: default_beams(),
            fov_deg: default_fov(),
        }
    }
}

/// Default 1-σ of a USBL's constant per-session bias as a fraction of slant range: the
/// systematic residual of a calibrated ship-mounted USBL, about 0.1° of mounting misalignment
/// (0.17 %) and 0.1 % of sound-speed error, combined (≈ 0.2 %). Per-fix noise specifications
/// of such systems are 0.2–1 % of slant range (Kongsberg HiPAP, Sonardyne Ranger, LinkQuest
/// Tracklink data sheets); the bias is the part averaging many fixes does not remove.
pub const USBL_BIAS_FRACTION_OF_SLANT_RANGE: f64 = 0.002;

/// `[noise]` of session.toml: 1-σ sensor noise. Defaults follow the ROV Hercules suite
/// (Octans attitude, RDI DVL, Paroscientific depth, Tracklink USBL, BlueView MB1350).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Roll and pitch, degrees.
    pub roll_pitch_deg: f64,
    /// Heading, degrees.
    pub heading_deg: f64,
    /// DVL per-axis white velocity noise, m/s.
    pub dvl_mps: f64,
    /// DVL scale-factor uncertainty (fraction).
    pub dvl_scale: f64,
    /// Depth, m.
    pub depth_m: f64,
    /// USBL horizontal and vertical position, m (the white noise of each fix).
    pub usbl_m: f64,
    /// 1-σ per axis of the USBL's constant per-session bias, m (residual mounting
    /// misalignment and sound-speed error, common to every fix of a dive). Absent: the
    /// default [`USBL_BIAS_FRACTION_OF_SLANT_RANGE`] × the median transponder depth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub usbl_bias_m: Option<f64>,
    /// LBL range, m.
    pub lbl_m: f64,
    /// Multibeam range, m.
    pub range_m: f64,
}

impl Default for Noise {
    fn default() -> Self {
        Noise {
            roll_pitch_deg: 0.01,
            heading_deg: 0.1,
            dvl_mps: 0.003,
            dvl_scale: 0.003,
            depth_m: 0.02,
            usbl_m: 10.0,
            usbl_bias_m: None,
            lbl_m: 0.2,
            range_m: 0.02,
        }
    }
}

impl Noise {
    /// Every 1-σ with its session.toml key, in declaration order.
    pub fn entries(&self) -> [(&'static str, f64); 8] {
        [
            ("roll_pitch_deg", self.roll_pitch_deg),
            ("heading_deg", self.heading_deg),
            ("dvl_mps", self.dvl_mps),
            ("dvl_scale", self.dvl_scale),
            ("depth_m", self.depth_m),
            ("usbl_m", self.usbl_m),
            ("lbl_m", self.lbl_m),
            ("range_m", self.range_m),
        ]
    }

    /// The first 1-σ (key, value) that is not a finite number ≥ 0, if any.
    pub fn first_invalid(&self) -> Option<(&'static str, f64)> {
        self.entries()
            .into_iter()
            .chain(self.usbl_bias_m.map(|v| ("usbl_bias_m", v)))
            .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
    }

    /// 1-σ per axis of the session's constant USBL bias, m: `usbl_bias_m` when given, else
    /// [`USBL_BIAS_FRACTION_OF_SLANT_RANGE`] × `slant_range_m` (the median transponder depth
    /// is the slant range's lower bound, reached with the ship overhead).
    pub fn usbl_bias_sigma_m(&self, slant_range_m: f64) -> f64 {
        self.usbl_bias_m
            .unwrap_or(USBL_BIAS_FRACTION_OF_SLANT_RANGE * slant_range_m.abs())
    }
}

/// One `[[lbl.beacons]]` entry: the approximate (uncalibrated) beacon position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconSpec {
    /// Beacon id as used in nav/lbl.csv.
    pub id: String,
    /// WGS84 latitude, degrees.
    pub lat_deg: f64,
    /// WGS84 longitude, degrees.
    pub lon_deg: f64,
    /// Depth below the vertical datum, m.
    pub depth_m: f64,
    /// 1-σ uncertainty of the given position, m (horizontal, and vertical unless
    /// `depth_sigma_m` is given).
    #[serde(default = "default_beacon_sigma")]
    pub sigma_m: f64,
    /// 1-σ uncertainty of the given depth, m (beacons usually know their depth from their
    /// own pressure sensor much better than their horizontal position); `sigma_m` if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_sigma_m: Option<f64>,
}

impl BeaconSpec {
    /// 1-σ of the given depth, m: `depth_sigma_m`, else `sigma_m`.
    pub fn depth_sigma(&self) -> f64 {
        self.depth_sigma_m.unwrap_or(self.sigma_m)
    }
}

fn default_beacon_sigma() -> f64 {
    5.0
}

/// `[lbl]` of session.toml.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LblSection {
    /// Beacons.
    #[serde(default)]
    pub beacons: Vec<BeaconSpec>,
}

/// session.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionMeta {
    /// Session name.
    pub name: String,
    /// Vehicle (informational).
    #[serde(default)]
    pub vehicle: Option<String>,
    /// Sensor mounts.
    #[serde(default)]
    pub sensors: Sensors,
    /// Sonar description.
    #[serde(default)]
    pub sonar: SonarInfo,
    /// Noise overrides.
    #[serde(default)]
    pub noise: Noise,
    /// LBL beacons.
    #[serde(default)]
    pub lbl: LblSection,
}

/// Everything one dive session holds, validated and repaired.
#[derive(Debug, Clone, PartialEq)]
pub struct Bundle {
    /// session.toml.
    pub meta: SessionMeta,
    /// Attitude series.
    pub attitude: Attitude,
    /// DVL series.
    pub dvl: Dvl,
    /// Depth (pressure) series.
    pub depth: Depth,
    /// USBL fixes, when present.
    pub usbl: Option<Usbl>,
    /// LBL ranges, when present.
    pub lbl: Option<Lbl>,
    /// Multibeam pings.
    pub pings: Pings,
    /// Tide, when present.
    pub tide: Option<Tide>,
    /// Barometric pressure, when present.
    pub barometer: Option<Barometer>,
    /// CTD profile, when present.
    pub ctd: Option<Ctd>,
    /// Non-fatal problems found and repaired while reading.
    pub warnings: Vec<Warning>,
}

impl Bundle {
    /// 1-σ per axis of this session's constant USBL bias, m ([`Noise::usbl_bias_sigma_m`]
    /// with the median finite transponder depth of nav/usbl.csv); `None` without USBL fixes.
    pub fn usbl_bias_sigma_m(&self) -> Option<f64> {
        let u = self.usbl.as_ref()?;
        let median = seachange_core::robust::median(u.depth_m.iter().copied());
        if !median.is_finite() {
            return None;
        }
        Some(self.meta.noise.usbl_bias_sigma_m(median))
    }
}
