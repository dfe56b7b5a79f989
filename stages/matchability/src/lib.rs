//! # seachange-matchability
//!
//! How well will the seafloor register? For a window of a typical submap footprint centred on
//! every cell of a regular lattice (or on each SLAM submap), the metrics of terrain
//! matchability, with the registration cost and noise model of `seachange-slam`, so that the
//! map predicts what SLAM's links will achieve.
//!
//! ## Window
//! A `window_m` square of registration cells (`cell_m`, or the raster's cell if coarser) in
//! the level frame at its centre (x north, y east, z down): each cell holds the mean of the
//! raster cells (or soundings) inside it, as `seachange_slam::heightfield::HeightField` does
//! for a submap, with the same pyramid ([`window`]). The window also keeps two *halves* with
//! disjoint data (raster cells in a checkerboard, soundings alternately): two independent
//! surveys of the same ground. Per observed cell `k` the metrics use its point `p_k` and the
//! central-difference gradient `g_k` of the cell-centre heights, of all data and of each half
//! (`g_k⁰`, `g_k¹`; [`gradients`]).
//!
//! ## Autoregistration information ([`information`])
//! The registration minimises `Σ w ρ(r)` with `r = z_b + t_z − h_a(R p_b + t)` and reports
//! `Λ = η Σ w ½(J_a J_bᵀ + J_b J_aᵀ)/σ̂²` from independent gradient estimates of its two
//! surfaces. Registering the window's halves against each other at zero offset (`w = 1`) gives
//! the Fisher information
//!
//! ```text
//! Λ = (η/σ_r²) Σ_k ½(J_k⁰ J_k¹ᵀ + J_k¹ J_k⁰ᵀ),   J = [−g_x, −g_y, 1, −(g_x·(−y_k) + g_y·x_k)]   ([x, y, z, yaw])
//! ```
//!
//! (noise-free in expectation: the window's own gradient noise does not pose as information),
//! with the yaw column zero unless `estimate_yaw` (as in SLAM, 3-DoF links by default),
//! `σ_r` the registration's residual 1-σ (the median residual of the session's accepted
//! links) and `η = ((1−ρ)/(1+ρ))²` the effective-sample factor of residuals with lag-one
//! correlation ρ ([`noise`]: independent cell noise of 1-σ `σ_c` in both surveys and bilinear
//! interpolation give `σ_r² = (13/9)σ_c²`, `ρ = 9/104`). `Λ` is truncated as the registration
//! truncates a link's information (`seachange_slam::registration::Spectrum`): eigen-directions
//! with `1/√λ > max_sigma_m`, below `relative_eigen_floor·λ_max`, or below
//! `min_signal_to_noise` times the flat-floor noise `√n·v_g·η/σ_r²` (`v_g = (4/3)σ_c²/h²`,
//! the per-axis variance of a bilinear gradient on cells `h`) are unobserved; `min_sigma_m`'s
//! floor for unmodelled errors is *not* applied, so that textured ground and a wreck stay
//! apart. z and yaw are marginalised (`seachange_slam::registration::horizontal_information`,
//! the Schur complement) to the 2 × 2 horizontal information `Λ_h` with eigenvalues
//! `λ_w ≤ λ_s`.
//!
//! ## Predicted 1-σ ([`lattice`])
//! Bilinear interpolation of a noisy surface makes the registration prefer offsets where one
//! submap's cells fall midway between the other's: with the lock stiffness `L = nσ_c²/h²` and
//! the terrain's cost curvature `A_u = λ_u σ_r²/η` along a principal axis, the error gains
//! `σ_lattice,u = L/(A_u + L)·h/√12`. The predicted 1-σ is
//!
//! ```text
//! σ_u = √(1/λ_u + σ²_lattice,u)
//! ```
//!
//! for an observed axis (`λ_u > 1/max_sigma_m²` and `A_u > min_lock_ratio·L`) and
//! `unconstrained_sigma_m` otherwise; `sigma_weak_m`/`sigma_strong_m` are those of `λ_w`/`λ_s`
//! and the weak direction is `λ_w`'s eigenvector, degrees clockwise from north in [0, 180).

//! ## Other metrics
//! * z-variance ([`zvariance`]): `mean (z_k − P(p_k))²` about the least-squares plane `P`.
//! * normal projection ([`normals`]): `N = mean (n_h − n̄_h)(n_h − n̄_h)ᵀ`, `n_h =
//!   (−g_x, −g_y)/√(1 + |g|²)` the horizontal part of the unit normal, with its eigenvalues and
//!   weak axis (centred: a uniform slope constrains no horizontal direction on its own).
//! * rugosity ([`rugosity`]): `mean √(1 + |g_k|²) / √(1 + |∇P|²)`, surface over planar area.
//!
//! ## Ambiguity ([`ambiguity`])
//! The registration's own searches (`seachange_slam::registration::search`, the variance of
//! the height difference over integer-cell offsets) of one half against the other, at the
//! coarsest level over `±search_radius_m` and at the finest over `±fine_ambiguity_radius_m`,
//! give the terrain's structure function `D(o) = S(o) − S(0)`; two surveys would score
//! `s(o) = D(o) + σ_r²/4^L` at level `L`. Ambiguous when `(s₂ − s₁)/s₂ < min_distinctiveness`
//! for the lowest other local minimum `s₂` separated along an observed direction
//! (`seachange_slam::registration::second_minimum`).
//!
//! ## Map, stage, CLI, online form
//! [`map`] scores every window in parallel (deterministic for any thread count); [`output`]
//! writes `matchability.tif`; [`stage`] is the `matchability` stage (per session, on the
//! session's bathymetry GeoTIFF, residual σ from its SLAM links) with [`submaps`]' per-submap
//! table; [`cli`] is `seachange matchability GRID.tif --out DIR`; [`online`] takes pings as
//! they arrive and emits each window's metrics once the swath has left it, with bounded memory.
//! [`synthetic`] and [`validation`] are the experiment of `docs/matchability.md`: registrations
//! of simulated window pairs from random initial offsets against the predicted σ.

pub mod ambiguity;
pub mod chain_graph;
pub mod cli;
pub mod error;
pub mod gradients;
pub mod information;
pub mod information_view;
pub mod lattice;
pub mod links;
pub mod map;
pub mod metrics;
pub mod noise;
pub mod normals;
pub mod online;
pub mod output;
pub mod params;
pub mod principal;
pub mod rugosity;
pub mod source;
pub mod stage;
pub mod submaps;
pub mod summary;
pub mod synthetic;
pub mod validation;
pub mod validation_table;
pub mod window;
pub mod zvariance;

pub use error::MatchabilityError;
pub use map::{MatchabilityMap, matchability_map};
pub use metrics::{Model, WindowMetrics, evaluate_window};
pub use params::MatchabilityParams;
pub use stage::MatchabilityStage;
