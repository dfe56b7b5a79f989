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
//! With zᵢ the depths of the n soundings in a cell and K = min zᵢ (f32) the cell's shift:
//! S = Σ(zᵢ − K), Q = Σ(zᵢ − K)² (f32 accumulators, kept exact under a change of K:
//! S += n·δ, Q += 2δ·S + n·δ² when the minimum drops by δ); mean = K + S/n; sample std
//! s = √((Q − S²/n)/(n − 1)) (NaN for n < 2); min, max (the depths rounded to f32); median
//! (mean of the two middle values for even n). Shifting by the cell's own minimum keeps
//! |zᵢ − K| at the size of the spread within the cell, so Q − S²/n does not cancel whatever the
//! absolute depth (tested at 11 km depth with a 0.1 mm spread against a two-pass oracle).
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
//! ## Self-consistency ([`consistency`](mod@consistency))
//! After Roman & Singh (2006): per cell, the worst-case mean distance between soundings of
//! one submap and the nearest soundings of another (3 × 3 cell neighbourhood), averaged over
//! random draws. See the module docs for the exact procedure.
//!
//! ## Gap-filled surfaces ([`gapfill`])
//! Small gaps between observed cells (no wider than `fill_max_gap_m` along a row, column or
//! diagonal, bracketed by data on both sides) are filled by natural-neighbour interpolation
//! (`spade`) in `surface_<method>.tif`, with σ² = Σwᵢuᵢ² + (k·d)², k calibrated by leave-out
//! cross-validation on the grid itself. The bathymetry grid is unchanged.
//!
//! ## Speed
//! The mean/std/count pass uses the six output arrays (24 bytes per cell) as its accumulators.
//! A branch-free block loop computes cell keys, in parallel over input chunks, and each chunk
//! bucket-sorts its soundings (16-byte records, stable) by tile of 2¹⁴ consecutive cells;
//! then, in parallel over tiles, each tile takes its soundings from every chunk in input order,
//! accumulates them into its cache-resident 384 KiB slice of the outputs and finishes them in
//! place (NaN for empty cells). Scattering straight into a 2.5 cm grid of millions of cells
//! missed the cache on nearly every update. The robust elevation, in the same tile visit, is a
//! counting sort of the tile's depths by cell plus `select_nth_unstable` for the median, then
//! the mean of the cell's soundings within `trim_sigma` of their 1-σ from it. Outputs are bit-identical for
//! any thread count. `examples/bench_grid.rs` measures both against GMT.

pub mod bathy;
pub mod consistency;
pub mod epoch;
pub mod error;
pub mod fill_calibration;
pub mod gapfill;
pub mod geotiff;
pub mod grid_method;
pub mod overviews;
pub mod point_cloud;
pub mod projection;
pub mod site_zones;
pub mod sounding_sigma;
pub mod soundings;
pub mod stage;
pub mod stats;
pub mod submaps;

pub use bathy::{BathyGrid, GridParams, grid_soundings, grid_soundings_on, grid_spec_for};
pub use consistency::{ConsistencyParams, Distance, consistency};
pub use error::GridError;
pub use gapfill::{Calibration, FillParams, Surface, fill_surface};
pub use geotiff::{
    Band, Encoding, RasterBands, mem_dataset, read_geotiff, read_geotiff_first,
    write_bathymetry_geotiff, write_consistency_geotiff, write_geotiff, write_geotiff_with,
    write_surface_geotiff,
};
pub use point_cloud::{CloudMeta, SoundingsFormat, write_soundings_cloud};
pub use projection::ProjectedFrame;
pub use soundings::Soundings;
pub use stage::{GridStage, GridStageParams};
pub use stats::{GridStats, stats, stats_of};
