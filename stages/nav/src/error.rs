//! Errors of the navigation stage.

/// What can go wrong in navigation; every variant says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    /// A required sensor series is empty.
    #[error("session `{session}`: {series} has no usable samples; navigation needs it ({hint})")]
    MissingSeries {
        /// Session name.
        session: String,
        /// Which series (e.g. `nav/attitude.csv`).
        series: &'static str,
        /// What to do.
        hint: &'static str,
    },
    /// A sensor value cannot be used.
    #[error("session `{session}`: {series} sample {index} (time {time_s}): {message}")]
    BadSample {
        /// Session name.
        session: String,
        /// Which series.
        series: &'static str,
        /// 0-based sample index.
        index: usize,
        /// Sample time, s.
        time_s: f64,
        /// What is wrong.
        message: String,
    },
    /// The SLAM times given to [`crate::conditional_factors`] are unusable.
    #[error("session `{session}`: SLAM times: {message}")]
    SlamTimes {
        /// Session name.
        session: String,
        /// What is wrong.
        message: String,
    },
    /// A parameter value is out of range.
    #[error("[navigation] {key} = {value}: {message}")]
    Param {
        /// Parameter key.
        key: &'static str,
        /// Given value.
        value: String,
        /// What is allowed.
        message: String,
    },
    /// TEOS-10 failed for an input (out of its validity range).
    #[error(
        "session `{session}`: TEOS-10 ({what}) failed at pressure {pressure_dbar} dbar: {message}"
    )]
    Teos10 {
        /// Session name.
        session: String,
        /// Which function.
        what: &'static str,
        /// Sea pressure, dbar.
        pressure_dbar: f64,
        /// Message from gsw.
        message: String,
    },
    /// The filter's covariance became unusable (numerically).
    #[error("session `{session}`: filter diverged at time {time_s}: {message}")]
    Numeric {
        /// Session name.
        session: String,
        /// Time, s.
        time_s: f64,
        /// What happened.
        message: String,
    },
}
