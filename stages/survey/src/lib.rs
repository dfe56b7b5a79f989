//! # seachange-survey
//!
//! The survey bundle format (see `docs/bundle-format.md`), the in-memory data model
//! ([`types`]), and validated ingest.

pub mod types;

pub use types::*;
