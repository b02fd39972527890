//! The boxes of singular stages, sized by where the error goes
//! (docs/singular.md).
//!
//! A singular stage weight has an unbounded no-send strip (MODEL.md §5b),
//! so no box holds the no-send set; what a grid must hold is the error's
//! distribution. The box rule's first boxes (one standard deviation of the
//! never-sent error at the age at which its stage cost reaches θ, plus the
//! margin) are solved; while the optimal policy's forward pass loses more
//! than [`REACH_TAIL`] of the mass, they are doubled (at most five times);
//! then they are cut to the reach of the error along each axis plus the
//! margin.

use super::options::SolveOptions;
use super::prepare::{build, ladder, pilot_stages, plan, prepare_plan, Prepared};
use super::solve::{solve_prepared, Solution};
use crate::error::Result;
use std::sync::Arc;
use voi::problem::TriggerProblem;

/// The mass beyond the reach a box is cut to.
pub const REACH_TAIL: f64 = 1e-9;

/// Validates ([`super::check`]) and builds the grids of one (problem, θ):
/// per stage a box from the no-send ellipsoid of M̃_k plus the margin when
/// M̃_k is definite (MODEL.md §7), and from the reach of the error under
/// the optimal policy when it is singular (one extra solve; MODEL.md §5b).
pub fn prepare(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Prepared> {
    match super::reduce::reduce(problem)? {
        None => prepare_observable(problem, theta, opts),
        Some(red) => {
            let mut prep = prepare_observable(&red.problem, theta, opts)?;
            red.lift(&mut prep)?;
            Ok(prep)
        }
    }
}

/// [`prepare`] of a problem whose every direction some stage sees.
fn prepare_observable(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
) -> Result<Prepared> {
    let (mut prep, mut plan) = prepare_plan(problem, theta, opts)?;
    if theta <= 0.0 || plan.piloted || !plan.singular.iter().any(|&s| s) {
        return Ok(prep);
    }
    // A one-stage problem with a constant weight is the stationary
    // problem of relative value iteration: where its error goes is seen
    // over a long horizon of the same weight (`pilot_stages`).
    let stages = pilot_stages(problem);
    let probe = if stages == problem.stages() {
        problem.clone()
    } else {
        let long = problem.with_stages(stages)?;
        prep = build(&long, &plan, opts)?;
        long
    };
    let mut tries = 0;
    let reach = loop {
        let sol = solve_prepared(Arc::new(prep), theta, opts)?;
        let (reach, mass) = sol.extent(REACH_TAIL)?;
        tries += 1;
        if mass.total <= REACH_TAIL || tries == 6 {
            break reach;
        }
        for (half, &s) in plan.halves.iter_mut().zip(&plan.singular) {
            if s {
                half.iter_mut().for_each(|h| *h *= 2.0);
            }
        }
        prep = build(&probe, &plan, opts)?;
    };
    for (half, &s) in plan.halves.iter_mut().zip(&plan.singular) {
        if s {
            for (h, &r) in half.iter_mut().zip(&reach) {
                *h = (ladder(r) + opts.margin()) * opts.box_scale();
            }
        }
    }
    build(problem, &plan, opts)
}

/// Solves the optimal triggering problem for one θ by backward induction.
#[doc(alias = "backward_induction")]
pub fn solve(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Solution> {
    let prep = Arc::new(prepare(problem, theta, opts)?);
    solve_prepared(prep, theta, opts)
}

/// Every rule [`prepare`](crate::dp::prepare) checks (θ, loss, dimension, stages, memory, the
/// noise's whitening, definite stage weights for θ > 0, the loss tails),
/// without building a grid and without the pilot Monte Carlo of a graded
/// singular problem (docs/graded.md; [`prepare`] runs it): for a caller
/// that must refuse bad input before it writes anything.
pub fn check(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Checked> {
    let reduction = super::reduce::reduce(problem)?;
    let p = plan(
        reduction.as_ref().map_or(problem, |r| &r.problem),
        theta,
        opts,
        false,
    )?;
    Ok(Checked {
        singular: p.singular.iter().any(|&s| s),
        reduced_to: reduction.map(|r| r.problem.n()),
    })
}

/// The nodes per axis and the grade of a solve of `problem` at θ, each
/// as given or else dp_solve's default for the grids' dimension (the state
/// dimension less the directions no stage weight sees) and whether a
/// stage weight is singular:
/// [`default_grid`](super::default_grid) and
/// [`default_grade`](super::default_grade). The dimension needs no grid
/// to find: [`check`] on the smallest grid, without a memory limit, with
/// the other settings of `params` (so a bad margin is refused here too);
/// with both given nothing is checked.
pub fn grid_and_grade_for(
    problem: &TriggerProblem,
    theta: f64,
    params: &super::options::SolveParams,
    grid: Option<usize>,
    grade: Option<f64>,
) -> Result<(usize, f64)> {
    if let (Some(g), Some(a)) = (grid, grade) {
        return Ok((g, a));
    }
    let probe = super::options::SolveParams {
        grid: super::options::MIN_GRID,
        grade: grade.unwrap_or(0.0),
        max_memory: u64::MAX,
        ..params.clone()
    }
    .check()?;
    let checked = check(problem, theta, &probe)?;
    let dim = checked.reduced_to.unwrap_or(problem.n());
    Ok((
        grid.unwrap_or(super::options::default_grid(dim)),
        grade.unwrap_or(super::options::default_grade(dim, checked.singular)),
    ))
}

/// What [`check`] found besides the rules passing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checked {
    /// Some stage weight is singular (its box is sized by where the error
    /// goes, docs/singular.md).
    pub singular: bool,
    /// Some directions are seen by no stage weight: the grids have this
    /// many dimensions instead of n (MODEL.md §5b's exact reduction).
    pub reduced_to: Option<usize>,
}
