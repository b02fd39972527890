//! # voi — Value-of-Information scheduling in networked control with delay
//!
//! The core library of the toolkit: the delayed LTI loop of Wang, Liu,
//! Ugo Abara, Baras, Hirche ("Value of Information in Networked Control
//! Systems Subject to Delay"), with the conventions of `MODEL.md`.
//!
//! ## A guided tour, in the order the maths goes
//!
//! - [`model`]: the plant, its weights, the delay, presets (§1–2);
//! - [`config`]: TOML config files (`[system]` or `[trigger]`);
//! - [`lqg`]: finite-horizon Riccati recursion and the DARE (§3);
//! - [`trigger`]: the abstract event-triggering problem (§5), what the
//!   solver crate consumes;
//! - [`problem`]: a plant's reduction to it, and back to Ψ, rate, mse (§4);
//! - [`policy`]: the triggering policies behind one trait (§6);
//! - [`channel`]: the network (delay pmf, loss, acknowledgements), one type
//!   for the simulator and the DP;
//! - [`montecarlo`]: reproducible, parallel Monte Carlo with common random
//!   numbers;
//! - [`multiloop`]: many heterogeneous loops sharing one channel of
//!   capacity c packets per step (schedulers, price calibration).
//!
//! The exact optimum and the exact values of every policy live in the
//! `voi-solvers` crate, built on these types.
//!
//! ## Example
//!
//! The paper's example, the VoI proxy at θ = 0.3, by Monte Carlo:
//!
//! ```
//! use voi::montecarlo::{run, Entry, McConfig};
//! use voi::policy::Voip;
//!
//! let ncs = voi::NcsProblem::new(&voi::preset("paper")?)?;
//! let voip = Voip::new(&ncs.trigger, 0.3)?;
//! let cfg = McConfig { trials: 200, seed: 1, trace_trial: None };
//! let res = run(&ncs, &[Entry { policy: &voip, theta: 0.3 }], &cfg)?;
//! let r = &res.reports[0];
//! // Ψ = lqg cost + θ · rate (MODEL.md §2), trial by trial.
//! let psi = r.lqg_cost.mean + 0.3 * r.rate.mean;
//! assert!((r.total_cost.mean - psi).abs() < 1e-12);
//! assert!(r.rate.mean > 0.0 && r.rate.mean < 1.0);
//! # Ok::<(), voi::Error>(())
//! ```

pub mod channel;
pub mod config;
pub mod continuous;
pub mod error;
pub mod fixed;
pub mod linalg;
pub mod lqg;
pub mod memory;
pub mod model;
pub mod montecarlo;
pub mod multiloop;
pub mod policy;
pub mod problem;
pub mod trigger;

pub use error::{Error, Result};
pub use model::{preset, System};
pub use problem::{Metrics, NcsProblem, TriggerProblem};

/// Version of the toolkit, recorded in every output.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
