//! # voi-solvers — exact Value of Information by backward induction
//!
//! Dynamic programming on the abstract event-triggering problem of
//! MODEL.md §5: matrices A, W, stage weights M_k, θ, K stages and η_0. The
//! crate knows nothing of LQG; [`voi::NcsProblem`] builds a plant's
//! instance, and [`Target`] says how its expected totals are reported (Ψ
//! per step of a plant, or per stage of an abstract problem).
//!
//! ## A guided tour
//!
//! - [`policies`]: every policy, each defined once ([`PolicyDef`]); a
//!   policy of your own is a [`PolicyId::Custom`].
//! - [`compare`](compare()) is where most users start: it values a set of
//!   policies, named by [`PolicyId`], on one problem at one θ — the optimum
//!   solved once on one grid, every other policy valued exactly on the same
//!   grids — and returns their figures ([`Comparison`]) and the built rules
//!   for a Monte Carlo of the same policies. [`best_period`] searches the
//!   periodic schedules.
//! - [`dp`]: the grid recursion itself, in the vocabulary of QuantEcon's
//!   DiscreteDP — [`dp::prepare`] (whitening, boxes, stencils),
//!   [`dp::solve`] (backward induction: the Bellman operator T applied from
//!   the last stage down; V_k, G_k, ρ_k, decisions: [`Solution`]) and
//!   [`dp::evaluate_prepared`] (policy evaluation: the operator T_σ of any
//!   (k, η)-feedback policy σ, the same recursion with σ's decisions in
//!   place of the min; [`Solution::evaluate`] for the optimum itself). Both
//!   operators live in one private module, `bellman`, and share their
//!   expectation half, so a proxy is valued by the same code as the optimum.
//! - [`age`]: schedule-only policies (AoI, periodic) valued exactly over
//!   the schedule, and the age-optimal policy.
//! - [`stationary`]: the average-cost optimum by relative value iteration
//!   (the same operator T).
//! - [`pool`]: table storage reused across solves.
//! - [`grid`]: whitening, box, blur kernel, interpolation stencil and the
//!   switching-surface projection (MODEL.md §7).
//! - [`evaluation`]: the expected totals an exact evaluation returns.
//!
//! ## Example
//!
//! The paper's example at θ = 0.3: the proxy's exact suboptimality gap.
//!
//! ```
//! use voi_solvers::{compare, PolicyId, SolveOptions, Target};
//!
//! let ncs = voi::NcsProblem::new(&voi::preset("paper")?)?;
//! let opts = SolveOptions::on_grid(33)?;
//! let cmp = compare(&Target::Plant(&ncs), 0.3, &[PolicyId::Optimal, PolicyId::Voip], &opts)?;
//! let optimal = cmp.metrics(PolicyId::Optimal).unwrap();
//! let proxy = cmp.metrics(PolicyId::Voip).unwrap();
//! // Both valued by the same recursion: the gap is exact (to the grid).
//! assert!(optimal.total_cost < proxy.total_cost);
//! let gap = (proxy.total_cost - optimal.total_cost) / optimal.total_cost;
//! assert!(gap > 0.1 && gap < 0.3, "gap {gap}");
//! # Ok::<(), voi_solvers::SolverError>(())
//! ```

pub mod age;
mod bellman;
pub mod certify;
pub mod compare;
pub mod control_variate;
pub mod dp;
pub mod equal_rate;
pub mod error;
pub mod evaluation;
pub mod fitted;
pub mod grid;
pub mod lagrange;
pub mod policies;
pub mod pool;
pub mod report;
pub mod simulate;
pub mod stationary;
pub mod tuned;
pub mod validate;

pub use compare::{
    below_optimum, best_period, build, compare, discretisation_error, evaluate, resolution_warning,
    Compared, Comparison, Discretisation, PolicyId, Rule, Target,
};
pub use dp::{solve, ExactVoi, Solution, SolveOptions, SolveParams};
pub use error::SolverError;
pub use evaluation::Evaluation;
pub use grid::Par;
pub use policies::{Built, Context, CustomRule, GridSizing, PolicyDef};
pub use pool::Workspace;
pub use report::{plan, report, Model, Plan, ReportOptions, ThetaReport, DEFAULT_MAX_PERIOD};
pub use validate::{validate, Validation};
