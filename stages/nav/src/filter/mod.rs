//! The navigation run: measurement events from a bundle, initialisation, the forward EKF,
//! the RTS smoother and the solution at ping times.
//!
//! * [`events`]: the merged, time-sorted measurement stream ([`Obs`], [`build_events`]);
//! * [`setup`]: sensor geometry and noise ([`SensorSetup`]), process noise;
//! * [`measure`]: one measurement's linearisation and update ([`apply`]);
//! * [`start`]: start time, initial state, USBL georeferencing and the pre-screen
//!   ([`prepare`]);
//! * [`forward`](mod@forward), [`smoother`]: the forward pass and the RTS smoother;
//! * [`run`]: the run sampled at ping times ([`run_navigation`]), [`usbl_bias`]: the
//!   session's USBL bias in its covariance; [`solution`]: what it returns.

pub mod events;
pub mod forward;
pub mod measure;
pub mod run;
pub mod setup;
pub mod smoother;
pub mod solution;
pub mod start;
pub mod usbl_bias;

use crate::engine::{CondAcc, Engine};
pub use events::{Event, Obs, UsblInput, build_events, sort_events};
pub use forward::{Node, forward};
pub use measure::{apply, update_both};
pub use run::{run_filter, run_navigation};
pub use setup::{SensorSetup, process_noise, sensor_setup};
pub use smoother::rts_smooth;
pub use solution::{NavSolution, NavStats};
pub use start::{Prepared, georef_offset, initial_engine, prepare, shift_horizontal};
pub use usbl_bias::add_usbl_bias;
