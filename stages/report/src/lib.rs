//! HTML report and figures.
