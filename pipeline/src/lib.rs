//! # seachange-pipeline
//!
//! The declarative pipeline engine. It knows nothing about specific stages: a binary hands it a
//! list of [`seachange_core::stage::Stage`] implementations, and the engine
//!
//! 1. parses the config ([`plan`]): common sections, each stage's typed section (unknown keys
//!    are errors with `line:column` and a suggestion), and every stage's instances;
//! 2. builds the DAG (per-session chains and cross-session nodes), rejecting dangling inputs
//!    and cycles, in a stable topological order;
//! 3. computes a cache key per node ([`cache`]):
//!    `BLAKE3("seachange-cache-v2" ‖ stage ‖ version ‖ code ‖ canonical(params) ‖
//!    canonical(context) ‖ sorted(input node keys) ‖ sorted(input file content hashes))`, where
//!    `code` is the stage crate's code fingerprint ([`code_fingerprint`]: the sources of it and
//!    of every workspace crate it depends on, and their locked dependencies, computed at build
//!    time) and file hashes come from a stat cache (size, mtime_ns, inode → hash) so unchanged
//!    large files are not reread;
//! 4. runs what is not cached ([`engine`]) on a rayon pool of `--jobs` threads (stages' own
//!    rayon work shares that pool, so nothing is oversubscribed), each into a temporary folder
//!    renamed into place only on success — a failed, panicking or killed stage leaves nothing
//!    that looks like a valid artifact;
//! 5. publishes requested files into the output tree atomically and writes `summary.json` and
//!    `provenance.json` with deterministic key order.

pub mod artifact;
pub mod cache;
pub mod code_fingerprint;
pub mod engine;
pub mod error;
pub mod evaluate;
pub mod evaluate_change;
pub mod evaluate_link_ground;
pub mod evaluate_links;
pub mod evaluate_mask;
pub mod evaluate_overlap;
pub mod evaluate_relative;
pub mod execute;
pub mod explain;
pub mod init;
pub mod interrupt;
pub mod plan;
pub mod progress;
pub mod provenance;
pub mod registry;
pub mod resources;
pub mod schedule;
pub mod verify;

pub use error::PipelineError;
