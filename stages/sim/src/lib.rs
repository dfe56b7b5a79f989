//! # seachange-sim
//!
//! Survey simulator with ground truth — terrain, trajectory, sensors, multibeam ray casting —
//! and the evaluation of navigation and bathymetry against that truth. User docs:
//! `docs/simulator.md` (scenario keys, `truth/` files) and `docs/evaluation.md` (metrics).
//!
//! Pipeline of one session ([`simulate_session`]):
//!
//! 1. [`scenario`]: the TOML scenario (site, wreck, epochs, sessions, sensors, environment).
//! 2. [`terrain`]: depth d(n, e) = d₀ + s·(n, e) − f·T − R − M − max O + pits − spoil
//!    ([`texture`] fractal T, [`features`] mound M and objects O), rasterised at `cell_m` on the
//!    session footprint for every epoch (the truth grids), bilinear between cell centres.
//! 3. [`trajectory`]: filleted lawnmower + cross lines, 50 Hz states with altitude following,
//!    crab into the current, roll/pitch oscillation; velocities and Euler rates by central
//!    differences, cubic-Hermite position between samples.
//! 4. [`sensors`]: attitude, DVL `v = (1+k) Rz(δ) Mᵀ (Rᵀ ṗ + ω × r)`, TEOS-10 absolute
//!    pressure (exact inverse of `gsw::conversions::z_from_p`) with tide, barometer and bias,
//!    USBL with outliers, LBL to true beacons while session.toml gets perturbed positions,
//!    tide and barometer records.
//! 5. [`multibeam`]: ray casting against the truth raster (step-bounded march + Illinois
//!    regula falsi), range noise, spikes, swath-edge and random dropouts; rayon over pings with
//!    one RNG stream per ping (deterministic for any thread count).
//! 6. [`truth`]: [`Truth`] — pose at ping times, terrains, change grids, beacons, biases —
//!    written to / read from `truth/`.
//!
//! [`stage::SimulateStage`] is the pipeline stage `simulate`; [`stage::simulate_cli`] backs
//! `seachange simulate`. [`evaluate`] computes [`evaluate::NavMetrics`] and
//! [`evaluate::BathyMetrics`].

// `!(x > 0.0)` is deliberate throughout: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod error;
pub mod evaluate;
pub mod features;
pub mod scenario;
pub mod terrain;
pub mod texture;

pub use error::SimError;
pub use scenario::Scenario;
pub mod multibeam;
mod sensor_records;
pub mod sensors;
pub mod simulate;
pub mod stage;
pub mod trajectory;
pub mod truth;

pub use simulate::{SimSummary, simulate_session, simulate_to_dir};
pub use stage::{SimulateStage, simulate_cli};
pub use truth::{Truth, TruthData};
