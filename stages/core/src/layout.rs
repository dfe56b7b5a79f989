//! One definition of each CSV artifact that a stage writes and other crates read: its file
//! name and its column names, in header order (an output contract, docs/outputs.md). The
//! writer builds its header from [`HEADER`](slam_links::HEADER); readers ask for columns by
//! these constants, never by a copy of the name.

/// Declare one artifact: `FILE`, a constant per column, `COLS` (header order) and `HEADER`
/// (the columns joined by commas, the exact first line of the file).
macro_rules! layout {
    ($file:literal; $first:ident = $first_col:literal $(, $name:ident = $col:literal)* $(,)?) => {
        /// The file name inside the stage's artifact directory.
        pub const FILE: &str = $file;
        #[doc = concat!("Column `", $first_col, "`.")]
        pub const $first: &str = $first_col;
        $(
            #[doc = concat!("Column `", $col, "`.")]
            pub const $name: &str = $col;
        )*
        /// Every column, in header order.
        pub const COLS: &[&str] = &[$first $(, $name)*];
        /// The header line (without its newline).
        pub const HEADER: &str = concat!($first_col $(, ",", $col)*);
    };
}

/// The slam stage's `submaps.csv`: one row per submap (its ping span, why it ended, and its origin
/// pose before and after the solve).
pub mod slam_submaps {
    layout! {
        "submaps.csv";
        ID = "id",
        FIRST_PING_TIME = "first_ping_time",
        LAST_PING_TIME = "last_ping_time",
        FIRST_PING = "first_ping",
        PINGS = "pings",
        SOUNDINGS = "soundings",
        END_REASON = "end_reason",
        REGISTRABLE = "registrable",
        NORTH_BEFORE_M = "north_before_m",
        EAST_BEFORE_M = "east_before_m",
        DOWN_BEFORE_M = "down_before_m",
        ROLL_BEFORE_DEG = "roll_before_deg",
        PITCH_BEFORE_DEG = "pitch_before_deg",
        HEADING_BEFORE_DEG = "heading_before_deg",
        NORTH_AFTER_M = "north_after_m",
        EAST_AFTER_M = "east_after_m",
        DOWN_AFTER_M = "down_after_m",
        ROLL_AFTER_DEG = "roll_after_deg",
        PITCH_AFTER_DEG = "pitch_after_deg",
        HEADING_AFTER_DEG = "heading_after_deg",
    }
}

/// The slam stage's `links.csv`: one row per tried submap-pair registration (`a_from_b`, level
/// frames of the two submap origins).
pub mod slam_links {
    layout! {
        "links.csv";
        A = "a",
        B = "b",
        ACCEPTED = "accepted",
        REASON = "reason",
        ROUND = "round",
        X_M = "x_m",
        Y_M = "y_m",
        Z_M = "z_m",
        YAW_DEG = "yaw_deg",
        SIGMA_X_M = "sigma_x_m",
        SIGMA_Y_M = "sigma_y_m",
        SIGMA_Z_M = "sigma_z_m",
        SIGMA_YAW_DEG = "sigma_yaw_deg",
        RANK = "rank",
        RESIDUAL_RMS_M = "residual_rms_m",
        OVERLAP_FRACTION = "overlap_fraction",
        OVERLAP_CELLS = "overlap_cells",
        CANDIDATE_OVERLAP = "candidate_overlap",
        DISTINCTIVENESS = "distinctiveness",
        MAHALANOBIS2 = "mahalanobis2",
        SOLVER_WEIGHT = "solver_weight",
        MISALIGNMENT_JACOBIAN_X = "misalignment_jacobian_x_m_per_rad",
        MISALIGNMENT_JACOBIAN_Y = "misalignment_jacobian_y_m_per_rad",
    }
}

/// The slam stage's `beacons.csv`: one row per LBL beacon of the session (given and solved
/// position, σ, relative covariance).
pub mod slam_beacons {
    layout! {
        "beacons.csv";
        ID = "id",
        GIVEN_NORTH_M = "given_north_m",
        GIVEN_EAST_M = "given_east_m",
        GIVEN_DOWN_M = "given_down_m",
        NORTH_M = "north_m",
        EAST_M = "east_m",
        DOWN_M = "down_m",
        SIGMA_NORTH_M = "sigma_north_m",
        SIGMA_EAST_M = "sigma_east_m",
        SIGMA_DOWN_M = "sigma_down_m",
        RANGES = "ranges",
        RELATIVE_COV_NN_M2 = "relative_cov_nn_m2",
        RELATIVE_COV_NE_M2 = "relative_cov_ne_m2",
        RELATIVE_COV_ND_M2 = "relative_cov_nd_m2",
        RELATIVE_COV_EE_M2 = "relative_cov_ee_m2",
        RELATIVE_COV_ED_M2 = "relative_cov_ed_m2",
        RELATIVE_COV_DD_M2 = "relative_cov_dd_m2",
    }
}

/// The merge stage's `anchors.csv`: one row per session, its `session_from_common` anchor and 1-σ.
pub mod merge_anchors {
    layout! {
        "anchors.csv";
        SESSION = "session",
        MODE = "mode",
        NORTH_M = "north_m",
        EAST_M = "east_m",
        DOWN_M = "down_m",
        HEADING_DEG = "heading_deg",
        SIGMA_NORTH_M = "sigma_north_m",
        SIGMA_EAST_M = "sigma_east_m",
        SIGMA_DOWN_M = "sigma_down_m",
        SIGMA_HEADING_DEG = "sigma_heading_deg",
    }
}

/// The merge stage's `links.csv`: one row per session pair registration (`a_from_b`, NED axes).
pub mod merge_links {
    layout! {
        "links.csv";
        SESSION_A = "session_a",
        SESSION_B = "session_b",
        STATUS = "status",
        REASON = "reason",
        ROUNDS = "rounds",
        MASK_STABLE = "mask_stable",
        NORTH_M = "north_m",
        EAST_M = "east_m",
        DOWN_M = "down_m",
        YAW_DEG = "yaw_deg",
        SIGMA_NORTH_M = "sigma_north_m",
        SIGMA_EAST_M = "sigma_east_m",
        SIGMA_DOWN_M = "sigma_down_m",
        SIGMA_YAW_DEG = "sigma_yaw_deg",
        OVERLAP_CELLS = "overlap_cells",
        COMPARED_CELLS = "compared_cells",
        MASKED_CELLS = "masked_cells",
        MASKED_AREA_M2 = "masked_area_m2",
        RESIDUAL_RMS_M = "residual_rms_m",
        RESIDUAL_SIGMA_M = "residual_sigma_m",
        DISTINCTIVENESS = "distinctiveness",
        CHI2 = "chi2",
        USER_MASKED_CELLS = "user_masked_cells",
    }
}

/// The merge stage's `beacons.csv`: one row per (shared beacon, session that ranged it).
pub mod merge_beacons {
    layout! {
        "beacons.csv";
        ID = "id",
        SESSION = "session",
        STATUS = "status",
        NORTH_M = "north_m",
        EAST_M = "east_m",
        DOWN_M = "down_m",
        RESIDUAL_NORTH_M = "residual_north_m",
        RESIDUAL_EAST_M = "residual_east_m",
        RESIDUAL_DOWN_M = "residual_down_m",
        CHI2 = "chi2",
    }
}

/// The merge stage's `submap_links.csv`: one row per inter-session submap registration of the joint
/// solve.
pub mod merge_submap_links {
    layout! {
        "submap_links.csv";
        SESSION_A = "session_a",
        SUBMAP_A = "submap_a",
        SESSION_B = "session_b",
        SUBMAP_B = "submap_b",
        STATUS = "status",
        NORTH_M = "north_m",
        EAST_M = "east_m",
        INFO_NN = "info_nn",
        INFO_NE = "info_ne",
        INFO_EE = "info_ee",
        RESIDUAL_NORTH_M = "residual_north_m",
        RESIDUAL_EAST_M = "residual_east_m",
        CHI2 = "chi2",
        OVERLAP_CELLS = "overlap_cells",
        MASKED_CELLS = "masked_cells",
        OVERLAP_NORTH_MIN_M = "overlap_north_min_m",
        OVERLAP_EAST_MIN_M = "overlap_east_min_m",
        OVERLAP_NORTH_MAX_M = "overlap_north_max_m",
        OVERLAP_EAST_MAX_M = "overlap_east_max_m",
    }
}

/// The merge stage's `relative.csv`: one row per session pair, the σ of their relative placement.
pub mod merge_relative {
    layout! {
        "relative.csv";
        SESSION_A = "session_a",
        SESSION_B = "session_b",
        SIGMA_NORTH_M = "sigma_north_m",
        SIGMA_EAST_M = "sigma_east_m",
        COV_NORTH_EAST_M2 = "cov_north_east_m2",
        SIGMA_DOWN_M = "sigma_down_m",
        SIGMA_HEADING_DEG = "sigma_heading_deg",
    }
}

/// The per-method products of the grid, change and matchability stages: one function per file
/// name (method = `dr`, `aided`, `slam`, `merged`), used by the writers and every reader.
pub mod products {
    /// `bathymetry_<method>.tif` (grid: elevation, std, count, uncertainty).
    pub const BATHYMETRY_PREFIX: &str = "bathymetry_";
    /// `consistency_<method>.tif` (grid: self-consistency).
    pub const CONSISTENCY_PREFIX: &str = "consistency_";
    /// `surface_<method>.tif` (grid: the gap-filled surface).
    pub const SURFACE_PREFIX: &str = "surface_";
    /// `difference_<method>.tif` (change: Δ, σ, significance, probability).
    pub const DIFFERENCE_PREFIX: &str = "difference_";
    /// `changes/<pair>/statistics.csv` (change: one row per method).
    pub const STATISTICS_CSV: &str = "statistics.csv";
    /// `changes/series.csv` (change: the monitoring series).
    pub const SERIES_CSV: &str = "series.csv";
    /// `sessions/<s>/matchability.tif` (matchability: the planning map).
    pub const MATCHABILITY_TIF: &str = "matchability.tif";
    /// `merge/mask.tif` (merge: cells excluded as changed).
    pub const MERGE_MASK_TIF: &str = "mask.tif";

    /// `bathymetry_<method>.tif`.
    pub fn bathymetry_tif(method: &str) -> String {
        format!("{BATHYMETRY_PREFIX}{method}.tif")
    }
    /// `consistency_<method>.tif`.
    pub fn consistency_tif(method: &str) -> String {
        format!("{CONSISTENCY_PREFIX}{method}.tif")
    }
    /// `surface_<method>.tif`.
    pub fn surface_tif(method: &str) -> String {
        format!("{SURFACE_PREFIX}{method}.tif")
    }
    /// `difference_<method>.tif`.
    pub fn difference_tif(method: &str) -> String {
        format!("{DIFFERENCE_PREFIX}{method}.tif")
    }
    /// `budget_<method>.json` (change: alignment, error model, budgets, multiscale).
    pub fn budget_json(method: &str) -> String {
        format!("budget_{method}.json")
    }
    /// `histogram_<method>.csv` (change: elevation-change distribution).
    pub fn histogram_csv(method: &str) -> String {
        format!("histogram_{method}.csv")
    }
    /// `occupancy_<method>.tif` (change: the vehicle's time over each cell, both sessions).
    pub fn occupancy_tif(method: &str) -> String {
        format!("occupancy_{method}.tif")
    }
    /// `mdc_<method>.tif` (change: minimum detectable change per scale).
    pub fn mdc_tif(method: &str) -> String {
        format!("mdc_{method}.tif")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_are_the_columns_joined() {
        for (header, cols) in [
            (slam_submaps::HEADER, slam_submaps::COLS),
            (slam_links::HEADER, slam_links::COLS),
            (slam_beacons::HEADER, slam_beacons::COLS),
            (merge_anchors::HEADER, merge_anchors::COLS),
            (merge_links::HEADER, merge_links::COLS),
            (merge_beacons::HEADER, merge_beacons::COLS),
            (merge_submap_links::HEADER, merge_submap_links::COLS),
            (merge_relative::HEADER, merge_relative::COLS),
        ] {
            assert_eq!(header, cols.join(","));
        }
    }

    #[test]
    fn names_pin_the_contract() {
        assert_eq!(slam_links::FILE, "links.csv");
        assert_eq!(slam_submaps::FILE, "submaps.csv");
        assert_eq!(merge_submap_links::FILE, "submap_links.csv");
        assert!(slam_links::HEADER.starts_with("a,b,accepted,reason,round,x_m,"));
        assert!(slam_submaps::HEADER.starts_with("id,first_ping_time,last_ping_time,first_ping,"));
    }

    #[test]
    fn product_names_pin_the_contract() {
        use products::*;
        assert_eq!(bathymetry_tif("merged"), "bathymetry_merged.tif");
        assert_eq!(consistency_tif("dr"), "consistency_dr.tif");
        assert_eq!(surface_tif("slam"), "surface_slam.tif");
        assert_eq!(difference_tif("aided"), "difference_aided.tif");
        assert_eq!(budget_json("dr"), "budget_dr.json");
        assert_eq!(histogram_csv("dr"), "histogram_dr.csv");
        assert_eq!(mdc_tif("merged"), "mdc_merged.tif");
        assert_eq!(occupancy_tif("dr"), "occupancy_dr.tif");
        assert_eq!(MERGE_MASK_TIF, "mask.tif");
        assert_eq!(
            (STATISTICS_CSV, SERIES_CSV, MATCHABILITY_TIF),
            ("statistics.csv", "series.csv", "matchability.tif")
        );
    }
}
