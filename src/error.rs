//! Errors of the core library.
//!
//! One enum for the crate, one variant per validation rule. Every variant
//! names the field (or parameter) that failed and, where it helps, how to fix
//! it, so that a binary can print `error: {e}` and nothing else.

use thiserror::Error;

/// Tolerance used for the symmetry and semidefiniteness checks, relative to
/// `max(1, max |entry|)`.
pub const MATRIX_TOL: f64 = 1e-9;

/// Everything that can go wrong in the core library.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// The TOML text could not be parsed or does not match the schema.
    #[error("config: {message} (line {line}, column {column})")]
    Toml {
        message: String,
        line: usize,
        column: usize,
    },
    /// A config needs exactly one of the tables it may hold.
    #[error("config: {0}")]
    ConfigStructure(String),
    /// A run whose memory, sized from its input before it starts, exceeds
    /// what the process can allocate ([`crate::memory::check_available`]).
    #[error("{what} need about {needed_gib:.2} GiB, but this process can allocate only {available_gib:.2} GiB ({limit}); {fix}")]
    TooLarge {
        what: String,
        needed_gib: f64,
        available_gib: f64,
        limit: String,
        fix: String,
    },
    /// An unknown preset name.
    #[error("unknown preset `{name}`; allowed: {allowed}")]
    UnknownPreset { name: String, allowed: String },
    /// A matrix with no rows or no columns.
    #[error("{field}: matrix is empty; give at least one row and one column")]
    EmptyMatrix { field: String },
    /// Rows of different lengths.
    #[error("{field}: row {row} has {found} entries but row 0 has {expected}; every row must have the same length")]
    Ragged {
        field: String,
        row: usize,
        expected: usize,
        found: usize,
    },
    /// A matrix of the wrong shape.
    #[error("{field}: expected a {expected_rows}x{expected_cols} matrix, found {rows}x{cols}")]
    Shape {
        field: String,
        expected_rows: usize,
        expected_cols: usize,
        rows: usize,
        cols: usize,
    },
    /// NaN or ±inf in a matrix.
    #[error("{field}[{row}][{col}] = {value}: every entry must be finite")]
    NonFinite {
        field: String,
        row: usize,
        col: usize,
        value: f64,
    },
    /// A matrix that must be symmetric is not.
    #[error("{field} must be symmetric: |{field}[{row}][{col}] - {field}[{col}][{row}]| = {asymmetry:e} exceeds the tolerance {tolerance:e}")]
    NotSymmetric {
        field: String,
        row: usize,
        col: usize,
        asymmetry: f64,
        tolerance: f64,
    },
    /// A covariance or weight that must be positive semidefinite is not.
    #[error("{field} must be positive semidefinite: its smallest eigenvalue is {min_eigenvalue:e} (tolerance {tolerance:e})")]
    NotPsd {
        field: String,
        min_eigenvalue: f64,
        tolerance: f64,
    },
    /// A matrix that must be positive definite is not.
    #[error("{field} must be positive definite: its smallest eigenvalue is {min_eigenvalue:e}")]
    NotPositiveDefinite { field: String, min_eigenvalue: f64 },
    /// Horizon T = 0.
    #[error("horizon must be at least 1 (steps k = 0..T), got {0}")]
    BadHorizon(i64),
    /// Delay τ < 0.
    #[error("delay must be a non-negative number of steps, got {0}")]
    NegativeDelay(i64),
    /// (A, B) has an uncontrollable mode on or outside the unit circle.
    #[error("(A, B) is not stabilisable: the eigenvalue {re} + {im}i of A (|λ| = {modulus}) is not reachable from B, so no stationary LQG controller exists")]
    NotStabilisable { re: f64, im: f64, modulus: f64 },
    /// The DARE iteration did not converge.
    #[error("DARE: the doubling iteration did not converge in {iterations} iterations (last relative change {change:e}); check that (A, B) is stabilisable and (A, Q) detectable")]
    DareNotConverged { iterations: usize, change: f64 },
    /// The DARE answer fails its residual check.
    #[error("DARE: the solution has relative residual {residual:e} > {tolerance:e}; the problem is too ill-conditioned to trust the answer")]
    DareResidual { residual: f64, tolerance: f64 },
    /// A recursion left the floating-point range.
    #[error("{what} overflowed at stage {stage}: entries are no longer finite (is A too unstable for this horizon?)")]
    Overflow { what: String, stage: usize },
    /// An eigen-decomposition failed.
    #[error("{field}: eigen-decomposition did not converge")]
    Eigen { field: String },
    /// A run parameter (θ, period, trials, ...) breaks its rule.
    #[error("{name} = {value}: {rule}")]
    InvalidParameter {
        name: String,
        value: String,
        rule: String,
    },
    /// A config file that cannot be read.
    #[error("cannot read config {path}: {message}")]
    ReadConfig { path: String, message: String },
    /// An I/O failure, with the path.
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// The run was stopped by its cancel flag (SIGINT in the binaries).
    #[error("interrupted")]
    Interrupted,
}

/// Result alias of the core library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn param(name: &str, value: impl ToString, rule: &str) -> Self {
        Error::InvalidParameter {
            name: name.to_string(),
            value: value.to_string(),
            rule: rule.to_string(),
        }
    }

    /// True when the error is the user's input (exit status 2), false when
    /// it is a numerical or internal failure (exit status 1).
    pub fn is_input_error(&self) -> bool {
        !matches!(
            self,
            Error::DareNotConverged { .. }
                | Error::DareResidual { .. }
                | Error::Eigen { .. }
                | Error::Io { .. }
                | Error::Interrupted
        )
    }
}
