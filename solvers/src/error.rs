//! Errors of the solver crate.

use thiserror::Error;

/// Everything the solvers can refuse or fail at.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum SolverError {
    /// A core-library error (validation, linear algebra).
    #[error(transparent)]
    Core(#[from] voi::Error),
    /// The grid solver handles n ≤ `max` (`grid::MAX_DIM`).
    #[error("state dimension {dim} is above {max}: the grid solver stores nodes^n values per stage, which is out of reach beyond n = {max}: bracket its optimum with certify (the certify binary, or voi.certify) and value a policy by Monte Carlo with simulate (voi.simulate)")]
    DimensionTooLarge { dim: usize, max: usize },
    /// A direction seen by no stage weight survived the exact reduction
    /// (numerically borderline observability).
    #[error("no stage weight sees some direction of the error (smallest eigenvalue of the n-step window of the average weight {min_eigenvalue:e}, first singular weight M_{stage}) although the exact reduction of MODEL.md §5b kept it: (A, M) is nearly unobservable; scale the problem or drop the nearly unseen state")]
    UnseenDirection { stage: usize, min_eigenvalue: f64 },
    /// Every stage weight is zero.
    #[error("every stage weight M_k is zero: no stage charges the error, so the optimum never sends and every policy costs θ per send; there is nothing to solve")]
    NothingSeen,
    /// Too few nodes.
    #[error("grid = {grid}: needs at least {min} nodes per axis")]
    GridTooSmall { grid: usize, min: usize },
    /// Even node counts have no node at 0.
    #[error("grid = {0}: the number of nodes per axis must be odd (a node at η = 0 keeps V exactly even)")]
    GridEven(usize),
    /// The tables would not fit the memory limit.
    #[error("the value tables need {needed} bytes ({needed_gib:.2} GiB) but max_memory is {limit} bytes; lower grid or raise max_memory")]
    MemoryLimit {
        needed: u64,
        needed_gib: f64,
        limit: u64,
    },
    /// The tables would not fit the memory the process can allocate now
    /// ([`voi::memory::available_memory`]), although within max_memory.
    #[error("the value tables need {needed} bytes ({needed_gib:.2} GiB) but this process has only {available} bytes ({available_gib:.2} GiB) of memory available (the least of the machine's, its address-space limit's and its cgroup's); lower grid (or free memory)")]
    MemoryUnavailable {
        needed: u64,
        needed_gib: f64,
        available: u64,
        available_gib: f64,
    },
    /// The allocator refused a table (a limit such as `ulimit -v`, or
    /// memory taken since the check).
    #[error("could not allocate {bytes} bytes ({gib:.2} GiB) for {what}: the system refused the memory; lower grid (or free memory, or raise the process's memory limit)")]
    OutOfMemory {
        bytes: u64,
        gib: f64,
        what: &'static str,
    },
    /// θ so large that the no-send region's box overflows the grid's
    /// arithmetic.
    #[error("θ = {theta:e}: beyond what this problem's scale resolves: its no-send region reaches beyond {max_half:e} noise standard deviations, where the grid's quadratic forms overflow{}; θ is a price per send on the scale of the stage costs η'M_kη", theta_max.map(|t| format!(" (the largest θ it resolves is about {t:.3e})")).unwrap_or_default())]
    ThetaBeyondScale {
        theta: f64,
        max_half: f64,
        theta_max: Option<f64>,
    },
    /// A boundary node is a no-send node: the box is too small.
    #[error("stage {stage}: the grid box is too small (boundary node at whitened coordinates {point:?} is a no-send node); raise margin")]
    BoxTooSmall { stage: usize, point: Vec<f64> },
    /// There is nothing to decide.
    #[error(
        "the problem has no decision stages (delay exceeds the horizon): no policy can matter"
    )]
    NoStages,
    /// The Lagrangian bound's search found no maximum: LB(λ) still rose
    /// after 60 doublings of λ, or the search ended below LB(0) (the mean
    /// of the loops' constants, itself a bound). The grid does not resolve
    /// the relaxed problem at such prices.
    #[error("the Lagrangian bound's price search failed on grid {grid} (LB = {value:e} at λ = {lambda:e}; LB still rising or below LB(0) = {floor:e}): the grid does not resolve the relaxed problem at these prices; refine the bound's grid")]
    PriceUnresolved {
        grid: usize,
        lambda: f64,
        value: f64,
        floor: f64,
    },
    /// Relative value iteration did not converge.
    #[error("relative value iteration did not converge in {iterations} iterations (span {span:e} > {tolerance:e})")]
    NotConverged {
        iterations: usize,
        span: f64,
        tolerance: f64,
    },
    /// The grid's optimal cost came out below its least possible value
    /// K·min(θ, 0) (or not a number): the grid's operator is not stable on
    /// this grid (a graded grid too coarse for the boxes of a singular
    /// weight).
    #[error("θ = {theta}: the grid's optimal cost came out {cost:e}, below the least possible cost (the error's costs are non-negative, at most one send a stage): the grid ({grid} nodes per axis, grade {grade}) is too coarse for this problem's boxes; raise --grid (or use --grade 0)")]
    Unstable {
        theta: f64,
        cost: f64,
        grid: usize,
        grade: f64,
    },
    /// A plant whose delay exceeds its horizon.
    #[error("delay {delay} exceeds horizon {horizon}: no packet arrives within the horizon, so no policy can matter")]
    DelayExceedsHorizon { delay: usize, horizon: usize },
    /// The boxes move the optimal cost by more than the caller's tolerance
    /// (`--box-tolerance`, a share of the cost).
    #[error("θ = {theta}: the box moves the optimal cost by up to {worst:.3e}, more than --box-tolerance {tolerance} of it ({limit:.3e}): raise --margin or --grid")]
    BoxTolerance {
        theta: f64,
        worst: f64,
        tolerance: f64,
        limit: f64,
    },
    /// The run was interrupted.
    #[error("interrupted")]
    Interrupted,
}

impl SolverError {
    /// True for bad input (exit status 2), false for numerical failures.
    pub fn is_input_error(&self) -> bool {
        match self {
            SolverError::Core(e) => e.is_input_error(),
            SolverError::NotConverged { .. }
            | SolverError::Unstable { .. }
            | SolverError::MemoryUnavailable { .. }
            | SolverError::OutOfMemory { .. }
            | SolverError::Interrupted => false,
            _ => true,
        }
    }
    /// True when memory ran short (the machine's, not a limit the caller
    /// set): Python raises `MemoryError` for these.
    pub fn is_out_of_memory(&self) -> bool {
        matches!(
            self,
            SolverError::MemoryUnavailable { .. } | SolverError::OutOfMemory { .. }
        )
    }
    /// [`SolverError::OutOfMemory`] for `len` values of `elem` bytes.
    pub fn out_of_memory(len: usize, elem: usize, what: &'static str) -> SolverError {
        let bytes = (len as u64).saturating_mul(elem as u64);
        SolverError::OutOfMemory {
            bytes,
            gib: bytes as f64 / (1u64 << 30) as f64,
            what,
        }
    }
}

/// Result alias of the solver crate.
pub type Result<T, E = SolverError> = std::result::Result<T, E>;
