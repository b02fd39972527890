//! Average-cost optimal triggering of a time-invariant problem by relative
//! value iteration on the grid.
//!
//! With T h = min{θ + G_h(0), ξ'M̃ξ + G_h(Ãξ)}, the iteration
//! h ← T h − (T h)(0) converges to a relative value function; the
//! average cost per stage g is bracketed by min and max of T h − h
//! (Odoni's bounds), and the run stops when their span is below the
//! tolerance.

use crate::dp::{prepare, SolveOptions};
use crate::error::{Result, SolverError};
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
pub fn solve_stationary(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
    tolerance: f64,
    max_iterations: usize,
) -> Result<Stationary> {
    let one = TriggerProblem {
        weights: voi::problem::StageWeights::Constant(problem.m(0).clone()),
        stages: 1,
        ..problem.clone()
    };
    let prep = prepare(&one, theta, opts)?;
    let total = prep.grid.total;
    let c = prep.grid.centre();
    let m = prep.m(0).to_vec();
    let q: Vec<f64> = (0..total).map(|i| quad_form(&m, prep.point(i))).collect();
    let mut h = vec![0.0; total];
    let mut h_far = 0.0;
    let mut g = vec![0.0; total];
    let mut u = vec![0.0; total];
    let mut scratch = vec![0.0; total];
    let mut th = vec![0.0; total];
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut it = 0;
    while it < max_iterations {
        it += 1;
        if it % 64 == 0 {
            if let Some(cn) = &opts.cancel {
                if cn.load(std::sync::atomic::Ordering::Relaxed) {
                    return Err(SolverError::Interrupted);
                }
            }
        }
        // G_h = h_far + blur(h − h_far).
        for (ui, hi) in u.iter_mut().zip(&h) {
            *ui = hi - h_far;
        }
        prep.blur.apply(&prep.grid, &mut u, &mut scratch);
        for (gi, ui) in g.iter_mut().zip(&u) {
            *gi = h_far + ui;
        }
        let vmax = theta + g[c];
        for idx in 0..total {
            th[idx] = vmax.min(q[idx] + prep.stencil.apply(idx, &g, h_far));
        }
        for &b in &prep.boundary {
            if th[b] < vmax {
                return Err(SolverError::BoxTooSmall {
                    stage: 0,
                    point: prep.point(b).to_vec(),
                });
            }
        }
        lo = vmax - h_far;
        hi = lo;
        for (t, hv) in th.iter().zip(&h) {
            let d = t - hv;
            lo = lo.min(d);
            hi = hi.max(d);
        }
        let base = th[c];
        for (hv, t) in h.iter_mut().zip(&th) {
            *hv = t - base;
        }
        h_far = vmax - base;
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
    let threshold = if prep.grid.dim == 1 {
        for (ui, hv) in u.iter_mut().zip(&h) {
            *ui = hv - h_far;
        }
        prep.blur.apply(&prep.grid, &mut u, &mut scratch);
        for (gi, ui) in g.iter_mut().zip(&u) {
            *gi = h_far + ui;
        }
        let a = prep.a_tilde[0];
        let voi = |x: f64| {
            let gy = prep.grid.interp(&g, &[a * x]).unwrap_or(h_far);
            -theta + m[0] * x * x + gy - g[c]
        };
        let mut found = None;
        for j in (c + 1)..total {
            let x = prep.point(j)[0];
            if voi(x) > 0.0 {
                let (mut l, mut r) = (prep.point(j - 1)[0], x);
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
    Ok(Stationary {
        theta,
        average_cost: 0.5 * (lo + hi),
        lower: lo,
        upper: hi,
        iterations: it,
        threshold,
        tolerance,
    })
}
