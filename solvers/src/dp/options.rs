//! The settings of a grid solve: unchecked [`SolveParams`], checked
//! [`SolveOptions`], and the memory the tables need.

use crate::error::{Result, SolverError};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Smallest accepted number of nodes per axis.
pub const MIN_GRID: usize = 9;

/// Default nodes per axis.
pub const DEFAULT_GRID: usize = 65;

/// Default memory limit for the value tables (4 GiB).
pub const DEFAULT_MAX_MEMORY: u64 = 4 << 30;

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
    /// Set to stop a long solve early (checked once per stage).
    pub cancel: Option<Arc<AtomicBool>>,
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            grid: DEFAULT_GRID,
            margin: 4.0,
            max_memory: DEFAULT_MAX_MEMORY,
            box_scale: 1.0,
            cancel: None,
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
    /// The cancellation flag, if any.
    pub fn cancel(&self) -> Option<&Arc<AtomicBool>> {
        self.p.cancel.as_ref()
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
    pub(super) fn check_cancel(&self) -> Result<()> {
        match &self.p.cancel {
            Some(c) if c.load(Ordering::Relaxed) => Err(SolverError::Interrupted),
            _ => Ok(()),
        }
    }
}

/// Bytes the tables of one solve need: G_k for k = 0..=K plus the stencil
/// and working arrays.
pub fn memory_needed(n: usize, grid: usize, stages: usize) -> u64 {
    let total = (grid as u64).pow(n as u32);
    let tables = (stages as u64 + 1) * total * 8;
    let stencil = total * (4 + 8 * (1u64 << n));
    let work = total * 8 * (4 + n as u64);
    tables + stencil + work
}
