//! Average-cost optimal triggering of a time-invariant problem by relative
//! value iteration on the grid, built on the Bellman operator of backward
//! induction (the private module `bellman`).
//!
//! With T h = min{θ + G_h(0), ξ'M̃ξ + G_h(Ãξ)}, the iteration
//! h ← T h − (T h)(0) converges to a relative value function; the
//! average cost per stage g is bracketed by min and max of T h − h
//! (Odoni's bounds), and the run stops when their span is below the
//! tolerance.

use crate::bellman::{add_and_floor, bellman, Next, Step, Work};
use crate::dp::{prepare, Prepared, SolveOptions};
use crate::error::{Result, SolverError};
use crate::grid::{Stencil, MAX_DIM};
use voi::linalg::quad_form;
use voi::problem::TriggerProblem;

/// Result of a stationary solve.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Stationary {
    pub theta: f64,
    /// Average cost per stage g = lim E[θδ + (1−δ)η'Mη].
    pub average_cost: f64,
    /// Odoni bounds on g at the last iteration.
    pub lower: f64,
    pub upper: f64,
    pub iterations: usize,
    /// For n = 1: the |η| at which sending becomes optimal.
    pub threshold: Option<f64>,
    /// Tolerance on the span of T h − h.
    pub tolerance: f64,
}

/// Relative value iteration; `problem` must have a constant weight.
#[doc(alias = "relative_value_iteration")]
pub fn solve_stationary(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
    tolerance: f64,
    max_iterations: usize,
) -> Result<Stationary> {
    Ok(solve_stationary_tables(problem, theta, opts, tolerance, max_iterations)?.0)
}

/// The relative value function of a stationary solve: G_h = E h(· + w)
/// on the grid (whitened coordinates), for off-grid queries.
#[derive(Debug, Clone)]
pub struct StationaryTables {
    pub prep: Prepared,
    /// G_h at the nodes of the grid of `prep`.
    pub g: Vec<f64>,
    /// G_h outside the box.
    pub g_far: f64,
}

impl StationaryTables {
    /// G_h(y) at a whitened point y (the far value outside the box).
    pub fn g_at(&self, y: &[f64]) -> f64 {
        self.prep
            .grid(0)
            .grid
            .interp(&self.g, y)
            .unwrap_or(self.g_far)
    }
    /// The exact value of sending now, η'Mη + G(Aη) − G(0) (MODEL.md §5
    /// with θ left out): the index a top-c scheduler ranks loops by.
    pub fn send_value(&self, eta: &[f64]) -> f64 {
        let d = self.prep.dim();
        let (mut xi, mut y) = ([0.0; MAX_DIM], [0.0; MAX_DIM]);
        let n = self.prep.state_dim();
        voi::linalg::mat_vec(&self.prep.s_inv, &eta[..n], &mut xi[..d]);
        voi::linalg::mat_vec(&self.prep.a_tilde, &xi[..d], &mut y[..d]);
        let grid = &self.prep.grid(0).grid;
        quad_form(self.prep.m(0), &xi[..d]) + self.g_at(&y[..d]) - self.g[grid.centre()]
    }
}

/// The one-stage problem with the constant weight M_0 that relative value
/// iteration works on; refused under loss.
fn one_stage(problem: &TriggerProblem) -> Result<TriggerProblem> {
    if problem.loss() != 0.0 {
        return Err(voi::Error::param(
            "loss",
            problem.loss(),
            "stationary solves are for the lossless channel only (solve a long finite horizon instead)",
        )
        .into());
    }
    Ok(problem
        .with_constant_weight(problem.m(0).clone())
        .with_stages(1)?)
}

/// Every rule a stationary solve of `problem` at θ checks, without
/// building a grid (see [`crate::dp::check`]).
pub fn check(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
) -> Result<crate::dp::Checked> {
    crate::dp::check(&one_stage(problem)?, theta, opts)
}

/// [`solve_stationary`] that also returns the relative value function.
pub fn solve_stationary_tables(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
    tolerance: f64,
    max_iterations: usize,
) -> Result<(Stationary, StationaryTables)> {
    let one = one_stage(problem)?;
    let prep = prepare(&one, theta, opts)?;
    let sg = prep.grid(0);
    let grid = &sg.grid;
    let par = opts.par();
    let st = Stencil::new(par, grid, grid, &prep.a_tilde);
    let total = grid.total;
    let c = grid.centre();
    let m = prep.m(0).to_vec();
    let step = Step {
        sg,
        to: grid,
        st: &st,
        singular: prep.singular[0],
        par,
    };
    // h is kept as G_h (its blur) plus the far value; T h − h is measured
    // at the nodes through D = ξ'M̃ξ + G_h(Ãξ) − V_max.
    let mut g = vec![0.0; total];
    let mut g_far = 0.0;
    // A lower bound on the interpolated G_h (G_h ≡ 0 at the start).
    let mut g_floor = 0.0;
    let mut g_new = vec![0.0; total];
    let mut h = vec![0.0; total];
    let mut h_far = 0.0;
    let mut w = Work::new(opts.workspace(), total, false);
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut it = 0;
    while it < max_iterations {
        it += 1;
        if it % 64 == 0 {
            if let Some(cn) = opts.cancel() {
                if cn.load(std::sync::atomic::Ordering::Relaxed) {
                    return Err(SolverError::Interrupted);
                }
            }
        }
        let vmax = theta + g[c];
        let next = Next { g: &g, far: g_far };
        // T h, by the operator of backward induction: D in w.d, and
        // G_{Th} − V_max in g_new.
        bellman(&step, 0, &m, next, vmax, g_floor, None, &mut w, &mut g_new)?;
        let d = &w.d;
        // Odoni bounds on T h − h over the nodes and the far region.
        let th0 = vmax + d[c].min(0.0);
        lo = vmax - h_far;
        hi = lo;
        for idx in 0..total {
            let diff = vmax + d[idx].min(0.0) - h[idx];
            lo = lo.min(diff);
            hi = hi.max(diff);
        }
        for idx in 0..total {
            h[idx] = vmax + d[idx].min(0.0) - th0;
        }
        h_far = vmax - th0;
        // G_{Th − Th(0)} = (V_max − Th(0)) + blur(lumped min(D, 0)).
        g_floor = add_and_floor(
            par,
            &mut g_new,
            h_far,
            h_far,
            grid.dim,
            grid.curvature_ratio(),
        );
        std::mem::swap(&mut g, &mut g_new);
        g_far = h_far;
        if hi - lo <= tolerance * lo.abs().max(1.0) {
            break;
        }
    }
    if hi - lo > tolerance * lo.abs().max(1.0) {
        return Err(SolverError::NotConverged {
            iterations: it,
            span: hi - lo,
            tolerance,
        });
    }
    // Threshold in 1-D: first send node on the positive axis, refined by
    // bisection on the off-grid VoI.
    let threshold = if grid.dim == 1 && prep.state_dim() == 1 {
        let a = prep.a_tilde[0];
        let voi = |x: f64| {
            let gy = grid.interp(&g, &[a * x]).unwrap_or(g_far);
            -theta + m[0] * x * x + gy - g[c]
        };
        let mut found = None;
        for j in (c + 1)..total {
            let x = sg.point(j)[0];
            if voi(x) > 0.0 {
                let (mut l, mut r) = (sg.point(j - 1)[0], x);
                for _ in 0..60 {
                    let mid = 0.5 * (l + r);
                    if voi(mid) > 0.0 {
                        r = mid;
                    } else {
                        l = mid;
                    }
                }
                found = Some(0.5 * (l + r) * prep.whitening.s[(0, 0)].abs());
                break;
            }
        }
        found
    } else {
        None
    };
    Ok((
        Stationary {
            theta,
            average_cost: 0.5 * (lo + hi),
            lower: lo,
            upper: hi,
            iterations: it,
            threshold,
            tolerance,
        },
        StationaryTables { prep, g, g_far },
    ))
}
