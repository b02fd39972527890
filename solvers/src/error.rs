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
    #[error("state dimension {dim} is above {max}: the grid solver stores nodes^n values per stage, which is out of reach beyond n = {max} (use the proxy or a Monte Carlo study instead)")]
    DimensionTooLarge { dim: usize, max: usize },
    /// Some direction of the error is seen by no stage weight within n
    /// steps ((A, M) unobservable): the grid cannot be sized along it.
    #[error("no stage weight sees some direction of the error ((A, M) is unobservable; smallest eigenvalue of the n-step window of the average weight {min_eigenvalue:e}, first singular weight M_{stage}): the value is constant along it while the error may grow without bound there, and the exact reduction to fewer dimensions (MODEL.md §5b) is not implemented")]
    UnseenDirection { stage: usize, min_eigenvalue: f64 },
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
    /// A boundary node is a no-send node: the box is too small.
    #[error("stage {stage}: the grid box is too small (boundary node at whitened coordinates {point:?} is a no-send node); raise margin")]
    BoxTooSmall { stage: usize, point: Vec<f64> },
    /// There is nothing to decide.
    #[error(
        "the problem has no decision stages (delay exceeds the horizon): no policy can matter"
    )]
    NoStages,
    /// Relative value iteration did not converge.
    #[error("relative value iteration did not converge in {iterations} iterations (span {span:e} > {tolerance:e})")]
    NotConverged {
        iterations: usize,
        span: f64,
        tolerance: f64,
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
            SolverError::NotConverged { .. } | SolverError::Interrupted => false,
            _ => true,
        }
    }
}

/// Result alias of the solver crate.
pub type Result<T, E = SolverError> = std::result::Result<T, E>;
