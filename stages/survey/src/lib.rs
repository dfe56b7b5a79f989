//! # seachange-survey
//!
//! The survey bundle format (normative spec: `docs/bundle-format.md`), the in-memory data
//! model ([`types`], the contract other crates code against), validated fast ingest, and
//! georeferencing of soundings.
//!
//! * [`write_bundle`] writes a [`Bundle`] as a bundle folder (CSV with shortest round-trip
//!   float formatting, pings as CSV or Parquet), so a written bundle reads back bit-for-bit.
//! * [`read_bundle`] / [`read_bundle_with`] read and validate a folder. Every file passes
//!   the same steps: parse (a tight byte-level CSV parser with `fast-float2`, or the Parquet
//!   low-level column API, decoded in parallel per row group and column) into raw `f64`
//!   columns with their source line/row; drop rows with missing values; check value rules
//!   (errors name file, line/row and column); stable-sort by time and drop repeated times;
//!   list gaps longer than a per-sensor threshold. Repairs become [`Warning`]s with a count
//!   and the first five line numbers.
//! * [`georef::georeference`] places soundings in the world frame. A beam at angle `a`
//!   (sonar +z toward +y) with slant range `r` is `s = (0, r sin a, r cos a)` in the sonar
//!   frame; with `body_from_sonar = Rz(ψm)·Ry(θm)·Rx(φm)` (mount), lever arm `l`, pose
//!   `world_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` and body-origin position `p`:
//!   `x_world = p + world_from_body · (body_from_sonar · s + l)`.
//! * [`artifact`] stores a validated bundle as `seachange_core::columns` files for later
//!   stages, and [`stage::IngestStage`] is the `ingest` pipeline stage.
//!
//! [`Warning`]: seachange_core::stage::Warning

pub mod artifact;
pub mod error;
pub mod georef;
pub mod layout;
pub mod read;
pub mod sample;
pub mod session;
pub mod stage;
pub mod types;
pub mod write;

mod csv_read;
mod parquet_io;
mod repair;
mod table;

pub use error::SurveyError;
pub use parquet_io::write_pings_parquet;
pub use read::{IngestOptions, read_bundle, read_bundle_with, read_pings};
pub use types::*;
pub use write::{PingFormat, write_bundle, write_pings_csv};
