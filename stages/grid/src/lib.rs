//! # seachange-grid
//!
//! Bathymetric gridding, the self-consistency metric and GeoTIFF export for the `grid` stage
//! (see `docs/gridding.md` for the user-facing description).
//!
//! ## Frames
//! Soundings ([`Soundings`]) are in the site's local NED frame (exact WGS84, the origin from
//! `[site]`). Grids are in the site's projected CRS (`[site] crs`, e.g. EPSG:32615). The map
//! NED → (easting, northing) is an affine transform fitted by least squares to a 5 × 5 lattice of
//! control points transformed exactly (NED → φ, λ through ECEF → PROJ via GDAL OSR, traditional
//! GIS axis order), checked on a 9 × 9 lattice and refused above 1 mm misfit
//! ([`projection`]). It carries the meridian convergence (grid north ≠ true north) and the
//! scale factor.
//!
//! ## Cells
//! Cell (row, col) covers northing ∈ [N0 + row·h, N0 + (row+1)·h), easting ∈ [E0 + col·h, …),
//! with N0, E0 multiples of the cell size h; row 0 is the south edge (GeoTIFFs are written
//! north-up). A sounding's cell is `trunc((x − E0)/h)`, `trunc((y − N0)/h)` after a range check.
//!
//! ## Per-cell statistics ([`bathy`])
//! With zᵢ the depths of the n soundings in a cell and z_ref a global reference depth:
//! mean = z_ref + Σ(zᵢ − z_ref)/n; sample std s = √((Σ(zᵢ − z_ref)² − n·(mean − z_ref)²)/(n − 1))
//! (NaN for n < 2); min, max; median (mean of the two middle values for even n).
//! Uncertainty (1-σ) is the "greater of" rule used by CARIS BASE surfaces and familiar to CUBE
//! users:
//!
//! ```text
//! u = max( √(Σ σᵢ² / n), s )
//! ```
//!
//! σᵢ is each sounding's total propagated vertical uncertainty ([`sounding_sigma`]). We do not
//! divide the TPU term by n: the navigation part of σᵢ (vehicle depth, attitude) is common to
//! all soundings of one pass over a cell and does not average down; s covers the spread
//! (noise, outliers, disagreement between passes).
//!
//! ## Self-consistency ([`consistency`])
//! After Roman & Singh (2006): per cell, the worst-case mean distance between soundings of
//! one submap and the nearest soundings of another (3 × 3 cell neighbourhood), averaged over
//! random draws. See the module docs for the exact procedure.
//!
//! ## Speed
//! The mean/std/count pass is one scan: a branch-free block loop computes cell keys, a
//! second loop scatters into 32-byte accumulators; rows are split into bands, one per thread,
//! each scanning all soundings (no per-thread partial grids). The median is a counting sort by
//! cell plus `select_nth_unstable`. `examples/bench_grid.rs` measures both against GMT.

mod bands;
pub mod bathy;
pub mod consistency;
pub mod error;
pub mod geotiff;
pub mod projection;
pub mod sounding_sigma;
pub mod soundings;
pub mod stage;
pub mod stats;
pub mod submaps;

pub use bathy::{BathyGrid, GridParams, grid_soundings, grid_soundings_on, grid_spec_for};
pub use consistency::{ConsistencyParams, Distance, consistency};
pub use error::GridError;
pub use geotiff::{Band, write_bathymetry_geotiff, write_consistency_geotiff, write_geotiff};
pub use projection::ProjectedFrame;
pub use soundings::Soundings;
pub use stage::{GridStage, GridStageParams};
pub use stats::{GridStats, stats, stats_of};
