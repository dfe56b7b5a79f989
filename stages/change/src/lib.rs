//! # seachange-change
//!
//! Change detection between two sessions of a site, per navigation method: `to − from` on one
//! lattice with a relative, calibrated uncertainty, a significance test with Bayesian spatial
//! coherence and a minimum patch area, budgets of lowering and raising with a spatially
//! correlated error term, stable-ground statistics and elevation-change distributions.
//! The user-facing description is docs/change.md; the maths is in each module:
//!
//! * [`surfaces`] — the grids read back and put on one lattice (bilinear resampling of `to`);
//! * [`interpolated`] — gap-filled cells, when allowed (`use_interpolated`), and their count;
//! * [`align`] — rigid 3-D alignment of dr/aided/slam maps on stable ground;
//! * [`local_shift`] — a horizontal shift per block fitted on stable ground, so shifted edges
//!   do not read as change;
//! * [`sigma`] — σ_Δ: sounding, intra-session, relative navigation × slope, vertical,
//!   environmental terms, and the per-slope-class calibration;
//! * [`significance`] — z-test, GCD-style Bayesian coherence, minimum area;
//! * [`multiscale`] — block-mean tests at several scales with a spatially correlated σ,
//!   family-wise false-alarm control, and the minimum detectable change;
//! * [`variogram`] — the stable-ground variogram and the mean correlation over an area;
//! * [`budget`] — areas and volumes with per-cell and correlated uncertainty;
//! * [`stats`] — stable-ground statistics, the IHO check, histograms;
//! * [`zones`] — GeoJSON budget zones;
//! * [`occupancy`] — time the vehicle spent over each cell near the seabed (Fig. 36);
//! * [`difference`] — one method's whole computation; [`method_run`] — one method from its
//!   grid folders to its files; [`stage`] — the pipeline stage (session pairs and epoch pairs,
//!   whose sides are the epochs' surfaces of all their sessions);
//! * [`series`] — the monitoring series over epochs: cumulative volumes with uncertainty.

pub mod align;
pub mod budget;
pub mod difference;
pub mod error;
pub mod interpolated;
pub mod local_shift;
pub mod method_run;
pub mod multiscale;
pub mod occupancy;
pub mod output;
pub mod params;
pub mod series;
pub mod sigma;
pub mod significance;
pub mod stage;
pub mod stats;
pub mod surfaces;
pub mod variogram;
pub mod zones;

pub use error::ChangeError;
pub use params::ChangeParams;
pub use stage::ChangeStage;
