//! File names and column names of the bundle format (docs/bundle-format.md).

/// session.toml.
pub const SESSION: &str = "session.toml";
/// nav/attitude.csv.
pub const ATTITUDE: &str = "nav/attitude.csv";
/// nav/dvl.csv.
pub const DVL: &str = "nav/dvl.csv";
/// nav/depth.csv.
pub const DEPTH: &str = "nav/depth.csv";
/// nav/usbl.csv.
pub const USBL: &str = "nav/usbl.csv";
/// nav/lbl.csv.
pub const LBL: &str = "nav/lbl.csv";
/// sonar/pings.parquet.
pub const PINGS_PARQUET: &str = "sonar/pings.parquet";
/// sonar/pings.csv.
pub const PINGS_CSV: &str = "sonar/pings.csv";
/// env/tide.csv.
pub const TIDE: &str = "env/tide.csv";
/// env/barometer.csv.
pub const BAROMETER: &str = "env/barometer.csv";
/// env/ctd.csv.
pub const CTD: &str = "env/ctd.csv";
/// truth/ (simulated bundles only; never read by ingest).
pub const TRUTH_DIR: &str = "truth";

/// Columns of nav/attitude.csv.
pub const ATTITUDE_COLS: [&str; 4] = ["time", "roll_deg", "pitch_deg", "heading_deg"];
/// Columns of nav/dvl.csv.
pub const DVL_COLS: [&str; 5] = ["time", "vx_mps", "vy_mps", "vz_mps", "bottom_lock"];
/// Columns of nav/depth.csv.
pub const DEPTH_COLS: [&str; 2] = ["time", "pressure_dbar"];
/// Columns of nav/usbl.csv.
pub const USBL_COLS: [&str; 4] = ["time", "lat_deg", "lon_deg", "depth_m"];
/// Columns of nav/lbl.csv (`beacon` is a text id).
pub const LBL_COLS: [&str; 3] = ["time", "beacon", "range_m"];
/// Columns of sonar/pings.{parquet,csv}.
pub const PINGS_COLS: [&str; 4] = ["time", "beam", "angle_deg", "range_m"];
/// Columns of env/tide.csv.
pub const TIDE_COLS: [&str; 2] = ["time", "height_m"];
/// Columns of env/barometer.csv.
pub const BAROMETER_COLS: [&str; 2] = ["time", "pressure_hpa"];
/// Columns of env/ctd.csv.
pub const CTD_COLS: [&str; 3] = ["pressure_dbar", "temperature_c", "salinity_psu"];
