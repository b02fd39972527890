//! The settings of a grid solve: unchecked [`SolveParams`], checked
//! [`SolveOptions`], and the memory the tables need.

use crate::error::{Result, SolverError};
pub use crate::grid::Par;
pub use crate::pool::Workspace;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Smallest accepted number of nodes per axis.
pub const MIN_GRID: usize = 9;

/// Default nodes per axis.
pub const DEFAULT_GRID: usize = 65;

/// Default nodes per axis of a four-dimensional grid (21⁴ ≈ 1.9 · 10⁵
/// nodes a stage against 65⁴ ≈ 1.8 · 10⁷): what `dp_solve` uses when no
/// grid is given and the grid has four dimensions.
pub const DEFAULT_GRID_4D: usize = 21;

/// The default nodes per axis of a grid of `dim` dimensions (the state
/// dimension less the directions no stage weight sees):
/// [`DEFAULT_GRID_4D`] from four on, [`DEFAULT_GRID`] below.
pub fn default_grid(dim: usize) -> usize {
    if dim >= 4 {
        DEFAULT_GRID_4D
    } else {
        DEFAULT_GRID
    }
}

/// Default grade of a four-dimensional grid (docs/graded.md): on the 4-D
/// presets the uniform 21⁴ grid puts the optimum's send rate 8 % off
/// Monte Carlo (batch_reactor, θ = 0.5), the graded one 0.4 %.
pub const DEFAULT_GRADE_4D: f64 = 3.0;

/// Default grade of a two- or three-dimensional grid whose stage weights
/// are singular (docs/validation.md): on `double_integrator` the uniform
/// 65² grid values VoIP's Ψ 0.46 % low at θ = 0.05 (9 se), the graded one
/// within 0.1 % at every θ of the benchmark spec; on `dc_motor` the
/// 33³ grade-3 grid puts VoIP's rate 4.5 % off at θ = 0.03, 65³ graded
/// 0.5 %.
pub const DEFAULT_GRADE_SINGULAR: f64 = 3.0;

/// The default grade of a grid of `dim` dimensions: [`DEFAULT_GRADE_4D`]
/// from four on; below, [`DEFAULT_GRADE_SINGULAR`] when some stage weight
/// is singular (its no-send set a strip, `singular`), else 0 (uniform:
/// definite weights are resolved on uniform grids).
pub fn default_grade(dim: usize, singular: bool) -> f64 {
    if dim >= 4 {
        DEFAULT_GRADE_4D
    } else if singular && dim >= 2 {
        DEFAULT_GRADE_SINGULAR
    } else {
        0.0
    }
}

/// Default memory limit for the value tables (4 GiB).
pub const DEFAULT_MAX_MEMORY: u64 = 4 << 30;

/// The largest grid grade α (docs/graded.md).
pub const MAX_GRADE: f64 = 8.0;

/// Settings of a grid solve as given, unchecked (linfa's `Params`): set
/// the fields, then [`SolveParams::check`] makes the [`SolveOptions`] every
/// solver function takes.
#[derive(Debug, Clone)]
pub struct SolveParams {
    /// Nodes per axis (odd, at least [`MIN_GRID`]).
    pub grid: usize,
    /// Margin of the box beyond the no-send ellipsoid and its image under
    /// Ã, in noise standard deviations (positive, finite).
    pub margin: f64,
    /// Refuse tables larger than this many bytes.
    pub max_memory: u64,
    /// Every box's half-widths times this (≥ 1; 1 is the box rule itself):
    /// to check that a result has converged in box size.
    pub box_scale: f64,
    /// Grading of the axes the stage weight sees (0: uniform grids): the
    /// nodes are x_j = L sinh(α u_j)/sinh(α), about α/sinh α of the uniform
    /// spacing at the centre (docs/graded.md).
    pub grade: f64,
    /// Set to stop a long solve early (checked once per stage).
    pub cancel: Option<Arc<AtomicBool>>,
    /// Told of every stage of every backward pass of the optimum
    /// ([`crate::dp::solve_prepared`]): a [`StageEvent`].
    pub observer: Option<Observer>,
    /// How the loops over a stage's nodes run ([`Par`]; the default splits
    /// the long ones over the current rayon pool). The tables are the same
    /// to the bit whichever it is.
    pub par: Par,
    /// Where the solve's tables and work arrays come from and return to
    /// ([`Workspace`]; clones of these settings share it, so a sweep
    /// allocates its tables once). The default is a fresh workspace.
    pub workspace: Workspace,
}

/// What a backward pass tells its [`Observer`] after each stage: progress
/// and the stage's figures, as data.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct StageEvent {
    /// The stage k just solved (K − 1 first, 0 last).
    pub stage: usize,
    /// Stages done in this pass (1 first), of `total`.
    pub done: usize,
    pub total: usize,
    /// Nodes of the stage's grid.
    pub nodes: usize,
    /// The share of those nodes at which sending is optimal (VoI_k > 0):
    /// the mean of the stage's decision table.
    pub send_share: f64,
    /// Seconds since the pass began.
    pub elapsed: f64,
}

/// An observer of a solve: called with a [`StageEvent`] after each stage
/// of a backward pass, from the thread of the solve (the CLI's progress
/// bars, Python's `observer=` callback).
#[derive(Clone)]
pub struct Observer(pub Arc<dyn Fn(&StageEvent) + Send + Sync>);

impl Observer {
    /// The callback `f` as an [`Observer`].
    pub fn new(f: impl Fn(&StageEvent) + Send + Sync + 'static) -> Observer {
        Observer(Arc::new(f))
    }
    /// Tells the observer of a stage.
    pub fn stage(&self, event: &StageEvent) {
        (self.0)(event)
    }
}

impl std::fmt::Debug for Observer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Observer(..)")
    }
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            grid: DEFAULT_GRID,
            margin: 4.0,
            max_memory: DEFAULT_MAX_MEMORY,
            box_scale: 1.0,
            grade: 0.0,
            cancel: None,
            observer: None,
            par: Par::default(),
            workspace: Workspace::default(),
        }
    }
}

impl SolveParams {
    /// Checks every rule once; the error names the parameter.
    pub fn check(self) -> Result<SolveOptions> {
        if self.grid < MIN_GRID {
            return Err(SolverError::GridTooSmall {
                grid: self.grid,
                min: MIN_GRID,
            });
        }
        if self.grid.is_multiple_of(2) {
            return Err(SolverError::GridEven(self.grid));
        }
        if !(self.margin.is_finite() && self.margin > 0.0) {
            return Err(voi::Error::param(
                "margin",
                self.margin,
                "must be a positive finite number",
            )
            .into());
        }
        if !(self.box_scale.is_finite() && self.box_scale >= 1.0) {
            return Err(voi::Error::param(
                "box_scale",
                self.box_scale,
                "must be a finite number of at least 1",
            )
            .into());
        }
        if !(self.grade.is_finite() && (0.0..=MAX_GRADE).contains(&self.grade)) {
            return Err(voi::Error::param(
                "grade",
                self.grade,
                "must be a finite number from 0 (uniform) to 8",
            )
            .into());
        }
        Ok(SolveOptions { p: self })
    }
}

/// Checked settings of a grid solve (made by [`SolveParams::check`]; the
/// default is the checked default).
#[derive(Debug, Clone, Default)]
pub struct SolveOptions {
    p: SolveParams,
}

impl SolveOptions {
    /// Nodes per axis.
    pub fn grid(&self) -> usize {
        self.p.grid
    }
    /// Box margin in noise standard deviations.
    pub fn margin(&self) -> f64 {
        self.p.margin
    }
    /// Memory limit of the tables, bytes.
    pub fn max_memory(&self) -> u64 {
        self.p.max_memory
    }
    /// The factor on every box's half-widths.
    pub fn box_scale(&self) -> f64 {
        self.p.box_scale
    }
    /// Grading of the seen axes (0: uniform).
    pub fn grade(&self) -> f64 {
        self.p.grade
    }
    /// The same settings with boxes `scale` times as wide and about as many
    /// times the nodes per axis (odd), so that the spacing stays: the
    /// box-convergence check.
    pub fn with_larger_box(&self, scale: f64) -> Result<SolveOptions> {
        let nodes = (((self.p.grid - 1) as f64 * scale).ceil() as usize).div_ceil(2) * 2 + 1;
        SolveParams {
            grid: nodes,
            box_scale: self.p.box_scale * scale,
            ..self.params()
        }
        .check()
    }
    /// How the loops over nodes run.
    pub fn par(&self) -> Par {
        self.p.par
    }
    /// The workspace the solve's arrays come from.
    pub fn workspace(&self) -> &Workspace {
        &self.p.workspace
    }
    /// The same settings with the loops run as `par` says.
    pub fn with_par(&self, par: Par) -> SolveOptions {
        SolveOptions {
            p: SolveParams {
                par,
                ..self.params()
            },
        }
    }
    /// The cancellation flag, if any.
    pub fn cancel(&self) -> Option<&Arc<AtomicBool>> {
        self.p.cancel.as_ref()
    }
    /// The observer, if any.
    pub fn observer(&self) -> Option<&Observer> {
        self.p.observer.as_ref()
    }
    /// The same settings with the observer `observer` (`None`: without
    /// one).
    pub fn with_observer(&self, observer: Option<Observer>) -> SolveOptions {
        SolveOptions {
            p: SolveParams {
                observer,
                ..self.params()
            },
        }
    }
    /// The settings as parameters, to change and check again.
    pub fn params(&self) -> SolveParams {
        self.p.clone()
    }
    /// The same settings on another grid (checked).
    pub fn with_grid(&self, grid: usize) -> Result<SolveOptions> {
        SolveParams {
            grid,
            ..self.params()
        }
        .check()
    }
    /// Checked settings on `grid`, the rest default.
    pub fn on_grid(grid: usize) -> Result<SolveOptions> {
        SolveOptions::default().with_grid(grid)
    }
    pub(crate) fn check_cancel(&self) -> Result<()> {
        match &self.p.cancel {
            Some(c) if c.load(Ordering::Relaxed) => Err(SolverError::Interrupted),
            _ => Ok(()),
        }
    }
}

/// Refuses `needed` bytes of tables above the caller's limit
/// ([`SolveOptions::max_memory`], [`SolverError::MemoryLimit`]) or above
/// the memory this machine has available now
/// ([`SolverError::MemoryUnavailable`], where [`available_memory`] knows
/// it; the blocks the options' workspace holds for reuse count as
/// available).
pub fn check_memory(needed: u64, opts: &SolveOptions) -> Result<()> {
    let limit = opts.max_memory();
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    if needed > limit {
        return Err(SolverError::MemoryLimit {
            needed,
            needed_gib: gib(needed),
            limit,
        });
    }
    let pooled = opts.workspace().pooled_bytes() as u64;
    match available_memory().map(|a| a.saturating_add(pooled)) {
        Some(available) if needed > available => Err(SolverError::MemoryUnavailable {
            needed,
            needed_gib: gib(needed),
            available,
            available_gib: gib(available),
        }),
        _ => Ok(()),
    }
}

pub use voi::memory::available_memory;

/// Bytes the tables of one solve need: G_k for k = 0..=K (8 bytes a node
/// each), the interpolation stencil (a u32 base cell and n f64 local
/// coordinates, 4 + 8n bytes a node: [`crate::grid::Stencil`]) and the
/// working arrays (8(4 + n) bytes a node; docs/memory.md).
pub fn memory_needed(n: usize, grid: usize, stages: usize) -> u64 {
    let total = (grid as u64).pow(n as u32);
    let tables = (stages as u64 + 1) * total * 8;
    let stencil = total * (4 + 8 * n as u64);
    let work = total * 8 * (4 + n as u64);
    tables + stencil + work
}
