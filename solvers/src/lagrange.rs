//! The Lagrangian lower bound for many loops on one channel (MODEL.md §9).
//!
//! N loops share c packets per step. Relaxing the per-step capacity to an
//! average and pricing it at λ ≥ 0 separates the loops: each solves its own
//! stationary triggering problem at θ = λ, with optimal average cost g_i(λ)
//! (relative value iteration, [`crate::stationary`]). For every scheduler
//! that delivers at most c packets per step,
//!
//! ```text
//! mean_i J_i ≥ LB(λ) = (1/N) Σ_i [C_i + g_i(λ)] − λ·c/N,
//! ```
//!
//! since J_i = C_i + avg (1−δ)η'M_iη ≥ C_i + g_i(λ) − λ·rate_i and the
//! rates average at most c/N. LB is concave in λ (g_i is a minimum of
//! affine functions of λ), so [`lagrangian_bound`] maximises it by golden
//! section; any λ gives a valid bound, so an inexact maximiser only
//! loosens it. Each g_i is the Odoni lower bound of relative value
//! iteration on the grid: the bound is a bound on the grid's problem, whose
//! discretisation error the caller controls with the grid.

use crate::dp::SolveOptions;
use crate::error::{Result, SolverError};
use crate::stationary::solve_stationary;
use rayon::prelude::*;
use voi::problem::TriggerProblem;

/// One class of identical loops: its stationary triggering problem, the
/// policy-independent part C of its cost per step, and its share of the N
/// loops.
#[derive(Debug, Clone)]
pub struct LoopClass {
    pub problem: TriggerProblem,
    pub constant: f64,
    pub share: f64,
}

/// The bound at the price found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LagrangeBound {
    /// c / N.
    pub capacity_fraction: f64,
    /// The price λ* that maximises LB (to the search's tolerance).
    pub lambda: f64,
    /// LB(λ*): no scheduler's mean cost per loop is below it.
    pub value: f64,
    /// The relaxed problem's mean send rate at λ* (the slope of
    /// Σ share·g at λ*, by central differences over ±2 % of λ*): c/N
    /// where the maximum is interior.
    pub relaxed_rate: f64,
    /// Price evaluations (each one stationary solve per class).
    pub evaluations: usize,
}

/// Relative tolerance of the golden-section search in λ. LB is flat at
/// its maximum: LB'(λ) = r(λ) − q with the relaxed rate r(λ) ∝ λ^(−α),
/// α ≤ 1, near λ*, so a relative miss δ of λ* costs LB at most
/// q·λ*·δ²/2: at δ = 3·10⁻³, 4.5·10⁻⁶·q·λ*, which on the shipped multiloop
/// spec (q·λ* = 124 against LB = 55 at c/N = 1/50) is 10⁻⁵ of LB, far
/// below the grid's and the simulation's errors; any λ gives a valid bound.
pub const LAMBDA_TOL: f64 = 3e-3;

/// max_λ LB(λ) for capacity fraction `q` = c/N (q ≥ 1: every loop may
/// send every step, λ* = 0 and LB = the mean of C).
pub fn lagrangian_bound(
    classes: &[LoopClass],
    q: f64,
    opts: &SolveOptions,
) -> Result<LagrangeBound> {
    lagrangian_bound_near(classes, q, opts, None)
}

/// [`lagrangian_bound`] with a guess of λ* (λ* on a coarser grid, say):
/// the bracket is searched outwards from [guess/1.1, guess·1.1] (at most
/// 40 widenings) instead of by doubling from the noise scale. The same
/// maximum to [`LAMBDA_TOL`] where LB is unimodal; `None` is the plain
/// search.
pub fn lagrangian_bound_near(
    classes: &[LoopClass],
    q: f64,
    opts: &SolveOptions,
    guess: Option<f64>,
) -> Result<LagrangeBound> {
    let mean_c: f64 = classes.iter().map(|c| c.share * c.constant).sum();
    let mut evaluations = 0;
    let mut f = |lambda: f64| -> Result<f64> {
        evaluations += 1;
        mean_g(classes, lambda, opts).map(|g| mean_c + g)
    };
    if q >= 1.0 {
        return Ok(LagrangeBound {
            capacity_fraction: q,
            lambda: 0.0,
            value: mean_c,
            relaxed_rate: 1.0,
            evaluations: 0,
        });
    }
    let lb = |fv: f64, l: f64| fv - l * q;
    // Bracket the maximum: LB(0) = mean C; double λ until LB falls.
    let scale: f64 = classes
        .iter()
        .map(|c| c.share * voi::linalg::trace_prod(c.problem.m(0), c.problem.w()))
        .sum::<f64>()
        .max(1e-12);
    let (a, b, fb, c) = match guess.filter(|g| g.is_finite() && *g > 0.0) {
        Some(g) => {
            // Widen a < b < c by 1.1 towards the higher side until
            // LB(b) ≥ LB(a), LB(c).
            let r = 1.1;
            let (mut a, mut b, mut c) = (g / r, g, g * r);
            let (mut fa, mut fb, mut fc) = (f(a)?, f(b)?, f(c)?);
            let mut bracketed = false;
            for _ in 0..40 {
                if lb(fc, c) > lb(fb, b) {
                    (a, fa) = (b, fb);
                    (b, fb) = (c, fc);
                    c *= r;
                    fc = f(c)?;
                } else if lb(fa, a) > lb(fb, b) {
                    (c, fc) = (b, fb);
                    (b, fb) = (a, fa);
                    a /= r;
                    fa = f(a)?;
                } else {
                    bracketed = true;
                    break;
                }
            }
            if !bracketed {
                return Err(SolverError::PriceUnresolved {
                    grid: opts.grid(),
                    lambda: b,
                    value: lb(fb, b),
                    floor: mean_c,
                });
            }
            (a, b, fb, c)
        }
        None => {
            let (mut a, mut fa) = (0.0, mean_c);
            let mut b = scale;
            let mut fb = f(b)?;
            let mut c = 2.0 * b;
            let mut fc = f(c)?;
            let mut doublings = 0;
            while lb(fc, c) > lb(fb, b) && doublings < 60 {
                (a, fa) = (b, fb);
                (b, fb) = (c, fc);
                c *= 2.0;
                fc = f(c)?;
                doublings += 1;
            }
            if lb(fc, c) > lb(fb, b) {
                // Still rising after 60 doublings.
                return Err(SolverError::PriceUnresolved {
                    grid: opts.grid(),
                    lambda: c,
                    value: lb(fc, c),
                    floor: mean_c,
                });
            }
            if lb(fa, a) >= lb(fb, b) {
                // LB falls from λ = 0 on: the maximum lies in [0, b].
                c = b;
                b = 0.5 * c;
                fb = f(b)?;
            }
            (a, b, fb, c)
        }
    };
    // Golden section on [a, c] around b.
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (a, c);
    let mut x1 = hi - phi * (hi - lo);
    let mut x2 = lo + phi * (hi - lo);
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    while hi - lo > LAMBDA_TOL * hi {
        if lb(f1, x1) >= lb(f2, x2) {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = hi - phi * (hi - lo);
            f1 = f(x1)?;
        } else {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = lo + phi * (hi - lo);
            f2 = f(x2)?;
        }
    }
    let (mut lambda, mut fv) = if lb(f1, x1) >= lb(f2, x2) {
        (x1, f1)
    } else {
        (x2, f2)
    };
    if lb(fb, b) > lb(fv, lambda) {
        (lambda, fv) = (b, fb);
    }
    if lb(fv, lambda).is_nan() || lb(fv, lambda) < mean_c {
        return Err(SolverError::PriceUnresolved {
            grid: opts.grid(),
            lambda,
            value: lb(fv, lambda),
            floor: mean_c,
        });
    }
    // A wide difference: the grids' boxes follow λ on a 2 % ladder, so
    // g has discretisation steps on finer scales.
    let h = 0.02 * lambda.max(1e-9);
    let slope = (f(lambda + h)? - f((lambda - h).max(0.0))?) / (lambda + h - (lambda - h).max(0.0));
    Ok(LagrangeBound {
        capacity_fraction: q,
        lambda,
        value: lb(fv, lambda),
        relaxed_rate: slope,
        evaluations,
    })
}

/// Σ share·g(λ) over the classes (in parallel), g the Odoni lower bound.
fn mean_g(classes: &[LoopClass], lambda: f64, opts: &SolveOptions) -> Result<f64> {
    if lambda <= 0.0 {
        // Sending every step costs nothing at price 0.
        return Ok(0.0);
    }
    let g: Vec<f64> = classes
        .par_iter()
        .map(|c| solve_stationary(&c.problem, lambda, opts, 1e-7, 200_000).map(|s| s.lower))
        .collect::<Result<_>>()?;
    Ok(classes.iter().zip(&g).map(|(c, g)| c.share * g).sum())
}
