//! # voi-solvers — exact Value of Information by backward induction
//!
//! Dynamic programming on the abstract event-triggering problem of
//! MODEL.md §5: matrices A, W, stage weights M_k, θ, K stages and η_0. The
//! crate knows nothing of LQG; [`voi::NcsProblem`] builds the plant's
//! instance.
//!
//! - [`dp`]: the optimal policy (V_k, G_k, ρ_k, decisions) and the exact
//!   evaluation of any (k, η)-feedback policy by the same recursion;
//! - [`age`]: schedule-only policies (AoI, periodic) evaluated exactly, and
//!   the age-optimal policy;
//! - [`stationary`]: the average-cost optimum by relative value iteration;
//! - [`grid`]: whitening, box, blur kernel, interpolation stencil
//!   (MODEL.md §7).

pub mod age;
pub mod dp;
pub mod error;
pub mod grid;
pub mod stationary;

pub use dp::{evaluate, solve, Evaluation, ExactVoi, Solution, SolveOptions};
pub use error::SolverError;
