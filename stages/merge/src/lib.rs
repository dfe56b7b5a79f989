//! # seachange-merge
//!
//! All sessions of a site in one frame. Each session was solved on its own by `slam`, and
//! keeps its own absolute error: its USBL georeferencing (a constant per-session bias of
//! metres at depth), its depth sensor's bias (centimetres) and a heading error that rotates
//! the whole map. Differences of such maps show the misalignment, not the change. This crate
//! estimates, per session `s`, an **anchor** `θ_s = (x, y, z, ψ)` — the transform from the
//! common frame to the session's frame — and moves every session's navigation into the
//! common frame.
//!
//! ## Method (rigid alignment of whole session maps)
//! 1. **Session maps** ([`session_map`]): each session's soundings georeferenced with its
//!    `navigation_slam.csv`, relative to a site centre `c` shared by all sessions (the mean
//!    of the reference session's track), gridded into a height-field pyramid (finest
//!    `cell_m`, `levels` levels).
//! 2. **Session-pair links** ([`pair`]): for every pair of sessions whose extents come within
//!    `search_radius_m`, map `b` is registered to map `a` with the slam crate's terrain
//!    registration — an exhaustive search of the horizontal offset over `±search_radius_m`
//!    at the coarsest level (blind to vertical offset), so sessions metres apart need no
//!    initial guess, then coarse-to-fine robust Gauss–Newton on `[x, y, z, ψ]`, the
//!    information `Λ` from the terrain gradients (with the effective-sample factor of
//!    correlated residuals) and the usual validation (overlap, ambiguity, residual). Changed
//!    ground must not pull the alignment: an **iterative change mask** excludes cells whose
//!    residual after alignment is beyond `max(k·σ̂, min_change_m)`, dilated, and re-registers
//!    until the mask is stable (bounded rounds, the mask only grows). Huber weights already
//!    limit what changed cells do in each round.
//! 3. **Anchors** ([`anchors`]): one joint least-squares solve over all links and a prior per
//!    session (its absolute σ: horizontal from its SLAM navigation, `depth_bias_sigma_m`,
//!    `heading_sigma_deg`). The common frame is the information-weighted mean of the
//!    sessions' absolute frames — independent USBL biases and depth-sensor biases average —
//!    and every anchor's σ comes from the inverse information. Links inconsistent around
//!    loops are gated out.
//! 4. **Merged navigation** ([`apply`]): `p_c = c + Rz(−ψ)(p_s − c − t)`, heading `ψ_s − ψ`,
//!    with 1-σ from the anchor's covariance plus the ping's within-session σ.
//!
//! 5. **Non-rigid alignment with anchor nodes** ([`nonrigid`], `nonrigid = true`): after the
//!    rigid merge, one joint least-squares problem over every session's submaps (a horizontal
//!    correction each, tied by the session's dead-reckoning chain and its accepted slam
//!    links) and every session's anchor, with inter-session submap registrations (changed
//!    ground of `mask.tif` left out, χ²-gated after the solve); the merged navigation then
//!    follows each submap's correction. User zones (`exclude`) join the mask
//!    ([`merge::merge_sessions`], [`mask_raster`]).
//!
//! 6. **Shared LBL beacons** ([`beacons`]): a beacon ranged by several sessions is one
//!    unknown of the anchor solve (and of the non-rigid one), tied to each session by its
//!    estimate relative to the session's own map (slam's `relative_cov_*`).

pub mod anchors;
pub mod apply;
pub mod beacons;
pub mod dense_llt;
pub mod global_search;
pub mod link_information;
pub mod link_overlap;
pub mod mask_raster;
pub mod merge;
pub mod nonrigid;
pub mod nonrigid_inputs;
mod nonrigid_links;
pub mod output;
pub mod pair;
pub mod params;
pub mod relative;
pub mod session_map;
pub mod stage;
mod summary;

pub use params::MergeParams;
pub use stage::MergeStage;

/// Errors of the merge.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// An upstream artifact is missing or unreadable.
    #[error("merge: {0}")]
    Input(String),
    /// Parameters that do not fit the sessions (e.g. an unknown reference).
    #[error("merge: {0}")]
    Params(String),
    /// Writing an output failed.
    #[error(transparent)]
    Core(#[from] seachange_core::CoreError),
    /// A session map would need more memory than the budget.
    #[error(transparent)]
    Memory(#[from] seachange_core::memory::MemoryError),
}
