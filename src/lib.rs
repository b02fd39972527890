//! # voi — Value-of-Information scheduling in networked control with delay
//!
//! The core library of the toolkit: the delayed LTI loop of Wang, Liu,
//! Ugo Abara, Baras, Hirche ("Value of Information in Networked Control
//! Systems Subject to Delay"), with the conventions of `MODEL.md`.
//!
//! - [`model`]: the plant, its weights, the delay, config parsing (§1–2);
//! - [`lqg`]: finite-horizon Riccati recursion and the DARE (§3);
//! - [`problem`]: the reduction to an event-triggered problem (§4);
//! - [`policy`]: the triggering policies behind one trait (§6);
//! - [`montecarlo`]: reproducible, parallel Monte Carlo with common random
//!   numbers;
//! - [`multiloop`]: many heterogeneous loops sharing one channel of
//!   capacity c packets per step (schedulers, price calibration).

pub mod error;
pub mod linalg;
pub mod lqg;
pub mod model;
pub mod montecarlo;
pub mod multiloop;
pub mod policy;
pub mod problem;

pub use error::{Error, Result};
pub use model::{preset, System};
pub use problem::{Metrics, NcsProblem, TriggerProblem};

/// Version of the toolkit, recorded in every output.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
