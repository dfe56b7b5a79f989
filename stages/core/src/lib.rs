//! # seachange-core
//!
//! The pieces every seachange stage shares, and nothing stage-specific:
//!
//! * [`frames`] — rotations in the project's conventions. The world frame is local NED at the
//!   site origin; the body frame is x forward, y starboard, z down. Attitude is ZYX Euler:
//!   `world_from_body = Rz(heading) · Ry(pitch) · Rx(roll)`.
//! * [`geodesy`] — exact WGS84 geodetic ↔ ECEF ↔ local NED conversion (no map projection: the
//!   UTM grid is rotated from true north by the meridian convergence, heading is true).
//! * [`state`] — the layout of the 12-D vehicle state shared by navigation and the graph solver.
//! * [`series`] — time-series lookup and interpolation (linear and angle-aware).
//! * [`columns`] — a small deterministic binary columnar file used for artifacts between stages.
//! * [`grid`] — a north/east raster with metre cells.
//! * [`summed_area`] — summed-area tables: rectangle sums of a raster in four lookups.
//! * [`navtable`] — the navigation CSV of the output contract.
//! * [`layout`] — the file and column names of the slam and merge CSVs other crates read,
//!   defined once for the writer and every reader.
//! * [`robust`] — quantiles, median, NMAD and the standard normal distribution.
//! * [`chi2`] — the χ² CDF and its exact quantile for any degrees of freedom.
//! * [`params`] — declared allowed ranges of parameters and the one checker applying them.
//! * [`memory`] — the memory budget large allocations are checked against.
//! * [`methods`] — the navigation methods (`dr`, `aided`, `slam`, `merged`), defined once.
//! * [`config`] — the site configuration common to all stages, and span-aware section parsing
//!   that reports `file:line:column` and the closest valid key.
//! * [`stage`] — the uniform stage interface the pipeline engine drives.
//! * [`atomic`] — write-to-temp-then-rename helpers so nothing half-written looks valid.

pub mod atomic;
pub mod change_pairs;
pub mod chi2;
pub mod columns;
pub mod config;
pub mod cputime;
pub mod csv_columns;
pub mod error;
pub mod frames;
pub mod geodesy;
pub mod grid;
pub mod layout;
pub mod memory;
pub mod methods;
pub mod navtable;
pub mod params;
pub mod robust;
pub mod series;
pub mod stage;
pub mod state;
pub mod summed_area;
pub mod zones;

pub use error::CoreError;
