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
pub mod compare;
pub mod dp;
pub mod error;
pub mod evaluation;
pub mod grid;
pub mod stationary;

pub use compare::{best_period, compare, evaluate, Compared, Comparison, PolicyId, Rule, Target};
pub use dp::{solve, ExactVoi, Solution, SolveOptions};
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
