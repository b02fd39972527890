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
//! - [`compare`](compare()) is where most users start: it values a set of
//!   policies, named by [`PolicyId`], on one problem at one θ — the optimum
//!   solved once on one grid, every other policy valued exactly on the same
//!   grids — and returns their figures ([`Comparison`]) and the built rules
//!   for a Monte Carlo of the same policies. [`best_period`] searches the
//!   periodic schedules.
//! - [`dp`]: the grid recursion itself — [`dp::prepare`] (whitening, boxes,
//!   stencils), [`dp::solve`] (V_k, G_k, ρ_k, decisions: [`Solution`]) and
//!   [`dp::evaluate_prepared`] (any (k, η)-feedback policy, by the same
//!   recursion with the policy's decisions in place of the min).
//! - [`age`]: schedule-only policies (AoI, periodic) valued exactly over
//!   the schedule, and the age-optimal policy.
//! - [`stationary`]: the average-cost optimum by relative value iteration.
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
pub mod compare;
pub mod dp;
pub mod error;
pub mod evaluation;
pub mod grid;
pub mod stationary;

pub use compare::{
    best_period, build, compare, evaluate, Compared, Comparison, PolicyId, Rule, Target,
};
pub use dp::{solve, ExactVoi, Solution, SolveOptions, SolveParams};
pub use error::SolverError;
pub use evaluation::Evaluation;

/// Asks the C allocator to keep freed memory for reuse instead of giving
/// it back to the kernel (glibc: `M_MMAP_THRESHOLD` raised to its maximum, 32 MiB,
/// and `M_TRIM_THRESHOLD` to 1 GiB; elsewhere a no-op).
///
/// A solve allocates one table per stage (528 KB at 257² nodes) and frees
/// them all when its [`Solution`] is dropped; by default glibc maps each
/// table afresh and unmaps it on free, so every stage of the next solve
/// pays for page faults and kernel page clearing (measured: about 30 % of
/// a 257² stage on this machine). The binaries and benchmarks call this
/// once at start; a library user running many solves may do the same. It
/// changes no result.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called before any
    // concurrent allocation matters (a racing allocation just sees either
    // setting).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}
