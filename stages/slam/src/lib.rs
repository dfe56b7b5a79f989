//! # seachange-slam
//!
//! Submap SLAM for one dive session: consecutive pings become rigid submaps, overlapping
//! submaps are registered by aligning their seafloor surfaces, and a factor graph of
//! conditional dead-reckoning factors, registration links, USBL fixes and LBL ranges (beacons
//! as unknowns) is solved with `seachange-graph`.
//!
//! ## Frames
//! World = site NED. A submap's points are stored in the body frame of its *origin* (the DR
//! state at its first ping): `p_o = R_oᵀ (p_w − p_o)` with `p_w = p_i + R_i (l + R_m s)` the
//! georeferenced sounding ([`seachange_survey::georef`]). Registration works in the origin's *level frame*
//! `p_L = R_o p_o` (NED axes, origin at the submap origin) where the seafloor is a height
//! field `z(x, y)` ([`heightfield`]). Under an estimate `x'_o` of the origin the level frame
//! sits at `W = (p'_o, yaw = ψ'_o − ψ_o,DR)` ([`pose4::Pose4`]).
//!
//! ## Registration ([`registration`])
//! Global exhaustive search of the horizontal offset on the coarsest pyramid level (score =
//! variance of the height difference, blind to vertical offset), then coarse-to-fine robust
//! (Huber) Gauss–Newton on `r = z_b + t_z − h_a(R p_b + t)`. Links are 3-DoF translations
//! by default (`estimate_yaw = false`): roll, pitch and heading are absolute measurements
//! of the attitude sensor (0.01°/0.1°), common biases cancel between submaps, and on 3 m
//! (default) submaps yaw from terrain is weak and couples with translation. Information
//! `Λ = η·Σ w ½(J_a J_bᵀ + J_b J_aᵀ)/σ̂²` uses *independent* gradient estimates of both
//! surfaces (so gradient noise does not pose as information), `η` the effective-sample factor
//! of lag-one-correlated residuals; eigen-directions below a noise floor, below
//! `1/max_sigma_m²` or relatively tiny are zeroed (flat floor, ripple crests), and no
//! direction is reported more certain than `min_sigma_m`; with `alignment_uncertainty` the
//! link covariance also gets `σ_a² J Jᵀ`, the offset a DVL yaw misalignment of 1-σ `σ_a`
//! (= the heading sensor's σ) would cause ([`misalignment`]). Validation: overlap, featureless
//! (no horizontal direction after marginalising z and yaw), search-window edge, residual RMS,
//! ambiguity (second local minimum separated along an observed direction) and a χ² gate
//! against dead reckoning.
//!
//! ## Graph ([`slam`])
//! One 12-D state per submap origin; [`factors::dr_conditional`] /
//! [`factors::dr_information`] (the graph crate's `LinearConditional` / `LinearInformation`) carry the navigation stage's `x_{k+1} = Φx_k + u + w` and the
//! interval's information on `x_k` (exact delta form, heading-branch safe); USBL and LBL
//! attach to the submap state through the DR-relative sensor position inside the rigid
//! submap; a 3-DoF link (default) becomes [`factors::LinkTranslation`]
//! `e = (p_b − p_a) − t` on the NED offset of the origins (the clouds are NED-aligned, so the
//! offset does not depend on the origins' headings), a 4-DoF link `M4` becomes
//! `RelativePose(X_a⁻¹ M4 X_b)` with `X = (R_DR, 0)` and information
//! `Ω₆ = (G Ad_{X_b})ᵀ Ω₄ (G Ad_{X_b})`. Register → solve → re-detect pairs ([`pairs`])
//! until the accepted link set is unchanged. Corrected navigation at ping `i` of submap `k`:
//! 3-DoF `p_i = p'_k + (p_i,DR − p_k,DR)` with the DR attitude; 4-DoF
//! `T_i = T'_k ∘ T_k,DR⁻¹ ∘ T_i,DR`. 1-σ from the graph marginal of state `k` plus the DR
//! variance growth inside the submap. Every accepted link's covariance also gets the
//! submaps' internal DR drift (a third of each one's DR variance growth per axis: the variance
//! of a random walk's mean).
//!
//! ## DVL dropouts ([`dropouts`])
//! Submaps end where a DVL bottom-lock loss starts and where it ends; the dropout's pings form
//! one never-registered submap per dropout, and their navigation is bridged between the
//! corrected origins on both sides along a track with the body-frame velocity held
//! (`p_i = p'_a + q_i + w_i·(p'_b − (p'_a + q_b))`, `w` linear in time), σ² with the
//! Brownian-bridge term `ab/(a+b)` of the DR growth.
//!
//! ## Submap length and what terrain cannot observe
//! Inside a rigid submap the DR track departs from truth by ≈ (heading bias + DVL
//! misalignment) × distance, which a single origin state cannot represent: the default
//! `max_distance_m = 3` keeps that at the links' 1 cm floor for a 0.2°-class error. A
//! constant heading bias plus misalignment rotates the whole DR-built map *rigidly*; links
//! inside one session cannot observe that rotation (only USBL/LBL can), see docs/slam.md.

pub mod beacon_relative;
pub mod dropouts;
pub mod factors;
pub mod heightfield;
pub mod link_truth;
pub mod misalignment;
pub mod output;
pub mod pairs;
pub mod pose4;
pub mod registration;
pub mod slam;
pub mod stage;
pub mod submaps;

pub use stage::SlamStage;
