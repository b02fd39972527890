//! Backward induction for the optimum (MODEL.md §5): the decision half of
//! the Bellman step at the nodes, the expectation half from
//! [`crate::bellman`], and the optimal policy's tables.

use super::options::*;
use super::prepare::*;
use crate::bellman::{check_boundary, expectation, Lossy, Scratch};
use crate::error::Result;
use crate::grid::{Stencil, MAX_DIM};
use std::sync::Arc;
use voi::linalg::{mat_vec, quad_form};
use voi::policy::{Policy, PolicyKind, SensorView};
use voi::problem::TriggerProblem;

/// The optimal policy's tables for one θ.
#[derive(Debug, Clone)]
pub struct Solution {
    pub theta: f64,
    pub prep: Arc<Prepared>,
    /// G_k on the grid of stage k, for k = 0..=K (G_K ≡ 0). Under loss
    /// (p > 0) the bounded part Ĝ_k of G_k(y) = y'P_ky + tr P_k + Ĝ_k(y)
    /// ([`Tails`]).
    pub g: Arc<Vec<Vec<f64>>>,
    /// Value of G_k (Ĝ_k under loss) far outside the no-send set:
    /// θ + G_{k+1}(0) without loss; 0 at K.
    pub g_far: Arc<Vec<f64>>,
    /// E V_0(η_0): the optimal expected Σ_k [θδ_k + (1−δ_k)η_k'M_kη_k].
    pub expected_cost: f64,
}

/// Working arrays of one backward pass.
pub(super) struct Work {
    pub(super) d: Vec<f64>,
    pub(super) send: Vec<bool>,
    /// The crossings (`s.t`) and the arrays of the expectation step.
    pub(super) s: Scratch,
}

impl Work {
    pub(super) fn new(total: usize, lossy: bool) -> Work {
        Work {
            d: vec![0.0; total],
            send: vec![false; total],
            s: Scratch::new(total, lossy),
        }
    }
}

/// D_k = ξ'mξ + G_{k+1}(Ãξ) − V_max at every node of stage k (m = M̃_k,
/// or Q_k under loss), and the send flags D_k > 0, into `w.d` and `w.send`.
///
/// D_k is even (MODEL.md §8) and the grid is symmetric about its centre
/// node (flat index total/2), so the node −ξ is the node total−1−idx: the
/// first half is computed, the second mirrored. This also makes the
/// computed V_k exactly even.
#[allow(clippy::too_many_arguments)]
pub(super) fn node_values(
    prep: &Prepared,
    k: usize,
    m: &[f64],
    st: &Stencil,
    g_next: &[f64],
    far_next: f64,
    vmax: f64,
    g_floor: f64,
    w: &mut Work,
) {
    let (sg, to) = (prep.grid(k), &prep.grid(k + 1).grid);
    let total = w.d.len();
    let nn = sg.grid.nodes;
    // The lines along the last axis up to and including the middle one;
    // the others are their mirror images.
    let lines = total / nn;
    let done = lines.div_ceil(2) * nn;
    // D ≥ ξ'mξ + g_floor − V_max, so wherever that bound is positive the
    // node sends whatever G_{k+1}(Ãξ) is. The value of D matters only
    // within two nodes (along the last axis) of a node that may not send
    // (the lumped projection reads D there and its second differences);
    // elsewhere the bound stands in for it and the interpolation is
    // skipped: the same decisions and the same tables, bit for bit.
    let cut = vmax - g_floor;
    crate::grid::for_chunks(&mut w.d[..done], nn, |l, row| {
        let base = l * nn;
        if !cut.is_finite() {
            for (j, x) in row.iter_mut().enumerate() {
                let idx = base + j;
                *x = quad_form(m, sg.point(idx)) + st.apply(to, idx, g_next, far_next) - vmax;
            }
            return;
        }
        for (j, x) in row.iter_mut().enumerate() {
            *x = quad_form(m, sg.point(base + j));
        }
        // Interpolated: from two nodes before the first node of the line
        // that may not send to two after the last (all of them between,
        // too); the others surely send.
        let (first, last) = match row.iter().position(|&q| q <= cut) {
            None => (nn, 0),
            Some(f) => (
                f.saturating_sub(2),
                (row.iter().rposition(|&q| q <= cut).unwrap_or(f) + 2).min(nn - 1),
            ),
        };
        for (j, x) in row.iter_mut().enumerate() {
            if (first..=last).contains(&j) {
                *x = *x + st.apply(to, base + j, g_next, far_next) - vmax;
            } else {
                *x -= cut;
            }
        }
    });
    // Mirror from the centre node on (overwriting the computed right half
    // of the middle line), so that D is exactly even.
    let half = total / 2 + 1;
    let (lo, hi) = w.d.split_at_mut(half);
    for (i, x) in hi.iter_mut().enumerate() {
        *x = lo[total - 1 - (half + i)];
    }
    for (sd, &dv) in w.send.iter_mut().zip(&w.d) {
        *sd = dv > 0.0;
    }
}

/// A lower bound on the curvature-corrected interpolation of `g` (with
/// `far` outside the box): lin − ½ t(1 − t) Σ_i Δ²_i, where each second
/// difference lies within ±2 (max − min), so at most a quarter of the
/// range per axis below the smallest value.
///
/// Adds `offset` to every value on the way (one pass for both).
pub(super) fn add_and_floor(g: &mut [f64], offset: f64, far: f64, dim: usize) -> f64 {
    let run = |c: &mut [f64]| {
        c.iter_mut().fold((far, far), |(a, b), x| {
            *x += offset;
            (a.min(*x), b.max(*x))
        })
    };
    let (lo, hi) = if g.len() >= crate::grid::PAR_MIN_NODES {
        use rayon::prelude::*;
        g.par_chunks_mut(4096)
            .map(run)
            .reduce(|| (far, far), |(a, b), (c, d)| (a.min(c), b.max(d)))
    } else {
        run(g)
    };
    lo - 0.25 * dim as f64 * (hi - lo)
}

/// Solves the optimal triggering problem for one θ by backward induction.
pub fn solve(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Solution> {
    let prep = Arc::new(prepare(problem, theta, opts)?);
    solve_prepared(prep, theta, opts)
}

/// [`solve`] on prepared grids.
pub fn solve_prepared(prep: Arc<Prepared>, theta: f64, opts: &SolveOptions) -> Result<Solution> {
    let k_stages = prep.stages;
    let total = prep.grids[0].grid.total;
    let mut g = vec![Vec::new(); k_stages + 1];
    let mut g_far = vec![0.0; k_stages + 1];
    g[k_stages] = vec![0.0; total];
    let loss = prep.loss;
    let mut w = Work::new(total, loss > 0.0);
    let mut v0_centre = 0.0;
    // A lower bound on the interpolated G_{k+1} (G_K ≡ 0).
    let mut g_floor = 0.0;
    for k in (0..k_stages).rev() {
        opts.check_cancel()?;
        let sg = prep.grid(k);
        let st = prep.stencil(k);
        let (g_next, far_next) = (&g[k + 1], g_far[k + 1]);
        let c_next = prep.grid(k + 1).grid.centre();
        let vmax = theta / (1.0 - loss) + g_next[c_next];
        let q = prep.quad(0, k);
        let floor = if loss == 0.0 {
            g_floor
        } else {
            f64::NEG_INFINITY
        };
        node_values(&prep, k, q, &st, g_next, far_next, vmax, floor, &mut w);
        check_boundary(sg, &w.send, k)?;
        if k == 0 {
            let d0 = w.d[sg.grid.centre()];
            v0_centre = if loss == 0.0 {
                vmax + d0.min(0.0)
            } else {
                prep.tail_trace(0, 1) + vmax + if d0 > 0.0 { loss * d0 } else { d0 }
            };
        }
        // V = V_max + min(D, 0): the switch is where the interpolated D is 0.
        let d = &w.d;
        // V_k is even (D_k is mirrored exactly): half the lines are
        // projected and blurred, the others mirrored (and need no
        // crossings).
        let even = loss == 0.0;
        let nn = sg.grid.nodes;
        let scan = if even {
            crate::grid::mirrored_from(total / nn) * nn
        } else {
            total
        };
        crate::grid::find_crossings(&sg.grid, &w.send[..scan], &mut w.s.t, |i| {
            d[i] / (d[i] - d[i + 1])
        });
        let support = if loss == 0.0 {
            crate::grid::no_send_support(&sg.grid, &w.send)
        } else {
            crate::grid::Support::All
        };
        let offset = if loss > 0.0 {
            prep.tail_trace(0, k + 1) + (1.0 - loss) * vmax + loss * far_next
        } else {
            vmax
        };
        let mut gk = vec![0.0; total];
        let lossy = (loss > 0.0).then_some(Lossy {
            p: loss,
            q,
            vmax,
            far: far_next,
        });
        expectation(sg, &w.d, &w.send, even, lossy, &support, &mut w.s, &mut gk);
        g_floor = add_and_floor(&mut gk, offset, offset, sg.grid.dim);
        g[k] = gk;
        g_far[k] = offset;
    }
    let expected_cost = match &prep.xi0_cov {
        None => v0_centre,
        Some(cov) if loss == 0.0 => {
            let (g1, f1) = (&g[1], g_far[1]);
            let vmax0 = g_far[0];
            let p = &prep;
            expect_gaussian(cov, |xi| {
                let q = quad_form(p.m(0), xi);
                vmax0.min(q + interp_far(p, 1, g1, f1, xi))
            })?
        }
        Some(cov) => {
            let (g1, f1) = (&g[1], g_far[1]);
            let p = &prep;
            let vmax = theta / (1.0 - loss) + g1[p.grid(1).grid.centre()];
            let tr1 = p.tail_trace(0, 1);
            expect_gaussian(cov, |xi| {
                let d = quad_form(p.quad(0, 0), xi) + interp_far(p, 1, g1, f1, xi) - vmax;
                tr1 + vmax + if d > 0.0 { loss * d } else { d }
            })?
        }
    };
    Ok(Solution {
        theta,
        prep,
        g: Arc::new(g),
        g_far: Arc::new(g_far),
        expected_cost,
    })
}

/// Nodal tables of one stage: V_k, ρ_k and the decision (1 = send).
pub struct StageTables {
    pub v: Vec<f64>,
    pub rho: Vec<f64>,
    pub decision: Vec<u8>,
}

impl Solution {
    /// Number of stages K.
    pub fn stages(&self) -> usize {
        self.prep.stages
    }
    /// V_k, ρ_k and the decisions at the nodes of stage k's grid.
    pub fn stage_tables(&self, k: usize) -> StageTables {
        let p = &self.prep;
        let sg = p.grid(k);
        let g1 = &self.g[k + 1];
        let far = self.g_far[k + 1];
        let g1_0 = g1[p.grid(k + 1).grid.centre()];
        let vmax = self.theta + g1_0;
        let total = sg.grid.total;
        let mut t = StageTables {
            v: vec![0.0; total],
            rho: vec![0.0; total],
            decision: vec![0; total],
        };
        let m = p.m(k);
        let loss = p.loss;
        // Under loss: V = σ + D (1 − (1 − p)δ) with σ = G_{k+1}(0) + θ/(1 − p)
        // and D = ξ'Q_kξ + Ĝ_{k+1}(Ãξ) − Ĝ_{k+1}(0) − θ/(1 − p); ρ adds the
        // quadratic tail of G_{k+1} at Ãξ.
        let (tr1, q_k, reach) = (
            p.tail_trace(0, k + 1),
            p.quad(0, k),
            self.theta / (1.0 - loss),
        );
        for idx in 0..total {
            let xi = sg.point(idx);
            let gi = interp_far(p, k + 1, g1, far, xi);
            if loss == 0.0 {
                let cont = quad_form(m, xi) + gi;
                t.rho[idx] = gi - g1_0;
                t.v[idx] = vmax.min(cont);
                t.decision[idx] = u8::from(cont > vmax);
            } else {
                let qk = quad_form(q_k, xi);
                let d = qk + gi - g1_0 - reach;
                let tail = qk - quad_form(m, xi);
                t.rho[idx] = tail + gi - g1_0;
                let sigma = tr1 + g1_0 + reach;
                t.v[idx] = sigma + if d > 0.0 { loss * d } else { d };
                t.decision[idx] = u8::from(d > 0.0);
            }
        }
        t
    }
    /// The exact-VoI policy as a [`Policy`].
    pub fn policy(&self) -> ExactVoi {
        ExactVoi { sol: self.clone() }
    }
    /// The exact VoI_k(η) (off-grid: exact quadratic plus interpolated G).
    pub fn voi(&self, k: usize, eta: &[f64]) -> f64 {
        let xi = self.whiten(eta);
        self.voi_whitened(k, &xi[..self.prep.dim()])
    }
    /// ξ = S^{−1}η.
    fn whiten(&self, eta: &[f64]) -> [f64; MAX_DIM] {
        let d = self.prep.dim();
        let mut xi = [0.0; MAX_DIM];
        mat_vec(&self.prep.s_inv, &eta[..d], &mut xi[..d]);
        xi
    }
    fn voi_whitened(&self, k: usize, xi: &[f64]) -> f64 {
        let p = &self.prep;
        let g1 = &self.g[k + 1];
        if p.loss == 0.0 {
            let q = quad_form(p.m(k), xi);
            -self.theta + q + interp_far(p, k + 1, g1, self.g_far[k + 1], xi)
                - g1[p.grid(k + 1).grid.centre()]
        } else {
            // The expected gain of an attempt: (1 − p)(C_k(η) − G_{k+1}(0)) − θ.
            let q = quad_form(p.quad(0, k), xi);
            let gain = q + interp_far(p, k + 1, g1, self.g_far[k + 1], xi)
                - g1[p.grid(k + 1).grid.centre()];
            (1.0 - p.loss) * gain - self.theta
        }
    }
}

/// The optimal policy: send iff VoI_k(η_k) > 0.
#[derive(Debug, Clone)]
pub struct ExactVoi {
    pub(super) sol: Solution,
}

impl Policy for ExactVoi {
    fn name(&self) -> String {
        "optimal".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::StateFeedback
    }
    fn value(&self, v: &SensorView) -> f64 {
        if v.k >= self.sol.stages() {
            return -1.0;
        }
        self.sol.voi(v.k, v.eta)
    }
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
}
