//! Backward induction for the optimum (MODEL.md §5): the Bellman operator
//! T of [`crate::bellman`] applied from stage K − 1 down to 0, and the
//! optimal policy's tables.

use super::options::*;
use super::prepare::*;
use crate::bellman::{add_and_floor, bellman, Lossy, Next, Work};
use crate::error::{Result, SolverError};
use crate::grid::{Par, MAX_DIM};
use crate::pool::{Buffer, Workspace};
use std::sync::Arc;
use voi::linalg::{mat_vec, quad_form};
use voi::policy::{Policy, PolicyKind, SensorView};

/// The optimal policy's tables for one θ.
#[derive(Debug, Clone)]
pub struct Solution {
    pub theta: f64,
    pub prep: Arc<Prepared>,
    /// G_k on the grid of stage k, for k = 0..=K (G_K ≡ 0): `g[k]`. Under
    /// loss (p > 0) the bounded part Ĝ_k of G_k(y) = y'P_ky + tr P_k +
    /// Ĝ_k(y) ([`Tails`]).
    pub g: Arc<Tables>,
    /// Value of G_k (Ĝ_k under loss) far outside the no-send set:
    /// θ + G_{k+1}(0) without loss; 0 at K.
    pub g_far: Arc<Vec<f64>>,
    /// E V_0(η_0): the optimal expected Σ_k [θδ_k + (1−δ_k)η_k'M_kη_k].
    pub expected_cost: f64,
    /// How the solve's loops over nodes ran ([`SolveOptions::par`]); the
    /// solution's own passes (its tables, decisions and forward pass) run
    /// so too.
    pub par: Par,
    /// The workspace of its solve ([`SolveOptions::workspace`]), which its
    /// own passes draw on too.
    pub workspace: Workspace,
}

/// The tables G_0, …, G_K of one solve: one block of (K + 1) × nodes values
/// (the `tables` term of [`memory_needed`]), allocated once before the
/// backward pass from the crate's pool ([`crate::pool`]), not stage by stage.
#[derive(Debug, Clone)]
pub struct Tables {
    data: Buffer,
    nodes: usize,
    /// Only G_k and G_{k+1} are kept (two slots, k mod 2): a solve that
    /// needs only its value ([`solve_cost`]).
    rolling: bool,
}

impl Tables {
    /// The tables of a backward pass over `count` = K + 1 stages (two
    /// slots if `rolling`): G_K ≡ 0 is zeroed; the others are written by
    /// the pass before they are read (every stage writes its whole table),
    /// so their pooled storage is taken as it is.
    fn for_pass(ws: &Workspace, count: usize, nodes: usize, rolling: bool) -> Result<Tables> {
        let mut t = Tables {
            data: ws.try_reused(
                if rolling { 2 } else { count } * nodes,
                "the value tables G_0..G_K",
            )?,
            nodes,
            rolling,
        };
        let last = t.slot(count - 1);
        t.data[last * nodes..(last + 1) * nodes].fill(0.0);
        Ok(t)
    }
    fn slot(&self, k: usize) -> usize {
        if self.rolling {
            k % 2
        } else {
            k
        }
    }
    /// Number of tables (K + 1).
    pub fn len(&self) -> usize {
        self.data.len() / self.nodes
    }
    /// Whether there are none (never, for a solve).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// G_k (to write) and G_{k+1} (to read).
    fn pair_mut(&mut self, k: usize) -> (&mut [f64], &[f64]) {
        let n = self.nodes;
        if self.rolling {
            let (a, b) = self.data.split_at_mut(n);
            return if k.is_multiple_of(2) {
                (a, &b[..n])
            } else {
                (b, &a[..n])
            };
        }
        let (lo, hi) = self.data.split_at_mut((k + 1) * n);
        (&mut lo[k * n..], &hi[..n])
    }
}

impl std::ops::Index<usize> for Tables {
    type Output = [f64];
    fn index(&self, k: usize) -> &[f64] {
        let k = self.slot(k);
        &self.data[k * self.nodes..(k + 1) * self.nodes]
    }
}

/// [`solve`](crate::dp::solve) on prepared grids.
pub fn solve_prepared(prep: Arc<Prepared>, theta: f64, opts: &SolveOptions) -> Result<Solution> {
    let total = prep.grids[0].grid.total;
    let g = Tables::for_pass(opts.workspace(), prep.stages + 1, total, false)?;
    backward(prep, theta, opts, g)
}

/// The optimal expected cost E V_0 of [`solve_prepared`] (the same bits),
/// keeping only two stages' tables instead of K + 1: for a check that
/// needs the value only (the box check, a coarse grid's estimate).
pub fn solve_cost(prep: Arc<Prepared>, theta: f64, opts: &SolveOptions) -> Result<f64> {
    let g = Tables::for_pass(
        opts.workspace(),
        prep.stages + 1,
        prep.grids[0].grid.total,
        true,
    )?;
    Ok(backward(prep, theta, opts, g)?.expected_cost)
}

fn backward(
    prep: Arc<Prepared>,
    theta: f64,
    opts: &SolveOptions,
    mut g: Tables,
) -> Result<Solution> {
    let k_stages = prep.stages;
    let par = opts.par();
    let total = prep.grids[0].grid.total;
    let mut g_far = vec![0.0; k_stages + 1];
    let loss = prep.loss;
    let mut w = Work::new(opts.workspace(), total, loss > 0.0);
    let mut v0_centre = 0.0;
    // A lower bound on the interpolated G_{k+1} (G_K ≡ 0).
    let mut g_floor = 0.0;
    let start = opts.observer().map(|_| std::time::Instant::now());
    for k in (0..k_stages).rev() {
        opts.check_cancel()?;
        let st = prep.stencil(k, par);
        let step = prep.step(k, &st, par);
        let (gk, g_next) = g.pair_mut(k);
        let next = Next {
            g: g_next,
            far: g_far[k + 1],
        };
        let vmax = theta / (1.0 - loss) + next.g[step.to.centre()];
        let q = prep.quad(0, k);
        let floor = if loss == 0.0 {
            g_floor
        } else {
            f64::NEG_INFINITY
        };
        let lossy = (loss > 0.0).then_some(Lossy {
            p: loss,
            q,
            vmax,
            far: next.far,
        });
        bellman(&step, k, q, next, vmax, floor, lossy, &mut w, gk)?;
        if k == 0 {
            let d0 = w.d[step.sg.grid.centre()];
            v0_centre = if loss == 0.0 {
                vmax + d0.min(0.0)
            } else {
                prep.tail_trace(0, 1) + vmax + if d0 > 0.0 { loss * d0 } else { d0 }
            };
        }
        let offset = if loss > 0.0 {
            prep.tail_trace(0, k + 1) + (1.0 - loss) * vmax + loss * next.far
        } else {
            vmax
        };
        g_floor = add_and_floor(
            par,
            gk,
            offset,
            offset,
            step.sg.grid.dim,
            step.sg.grid.curvature_ratio(),
        );
        g_far[k] = offset;
        if let (Some(o), Some(start)) = (opts.observer(), start) {
            let nodes = step.sg.grid.total;
            let sends = w.send[..nodes].iter().filter(|&&s| s).count();
            o.stage(&StageEvent {
                stage: k,
                done: k_stages - k,
                total: k_stages,
                nodes,
                send_share: sends as f64 / nodes as f64,
                elapsed: start.elapsed().as_secs_f64(),
            });
        }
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
    // E V_0 ≥ K·min(θ, 0): the error's stage costs are non-negative and at
    // most one send a stage (θ < 0 is a reward per send). Rounding cannot
    // take it 1e-9 (1 + K|θ|) below that; further below, or NaN, the
    // discrete operator amplified (a graded grid far too coarse for its
    // boxes).
    let least = k_stages as f64 * theta.min(0.0);
    let slack = 1e-9 * (1.0 + k_stages as f64 * theta.abs());
    if expected_cost.is_nan() || expected_cost < least - slack {
        return Err(SolverError::Unstable {
            theta,
            cost: expected_cost,
            grid: opts.grid(),
            grade: opts.grade(),
        });
    }
    Ok(Solution {
        theta,
        prep,
        g: Arc::new(g),
        g_far: Arc::new(g_far),
        expected_cost,
        par,
        workspace: opts.workspace().clone(),
    })
}

/// Nodal tables of one stage: V_k, ρ_k and the decision (1 = send).
pub struct StageTables {
    pub v: Vec<f64>,
    pub rho: Vec<f64>,
    pub decision: Vec<u8>,
}

/// Every stage's tables stacked in stage order, as dp_solve writes them
/// (V.npy, rho.npy, decision.npy of shape K × nodes^d, d the grid
/// dimension), the nodes of each grid axis per stage (axes.npz's axis_i,
/// K × nodes, row-major) and the whitening S (η = Sξ, n × d, row-major).
pub struct StackedTables {
    pub shape: Vec<usize>,
    pub v: Vec<f64>,
    pub rho: Vec<f64>,
    pub decision: Vec<u8>,
    pub axes: Vec<Vec<f64>>,
    /// (n, d).
    pub whitening_shape: (usize, usize),
    pub whitening: Vec<f64>,
}

impl StackedTables {
    /// Bytes a node of a stage takes in the stacked tables: V and ρ (f64)
    /// and the decision (u8).
    pub const BYTES_PER_NODE: u64 = 8 + 8 + 1;
    /// Bytes of the stacked tables of `stages` stages of `nodes_per_stage`
    /// nodes.
    pub fn bytes(stages: usize, nodes_per_stage: u64) -> u64 {
        (stages as u64)
            .saturating_mul(nodes_per_stage)
            .saturating_mul(Self::BYTES_PER_NODE)
    }
}

impl Solution {
    /// The tables of every stage, stacked ([`StackedTables`]).
    /// [`SolverError::OutOfMemory`] when the allocator refuses the stacked
    /// arrays ([`StackedTables::BYTES_PER_NODE`] a node and stage).
    pub fn stacked_tables(&self) -> Result<StackedTables> {
        let k_stages = self.stages();
        let p = &self.prep;
        let d = p.dim();
        let nodes = p.nodes;
        let mut shape = vec![k_stages];
        shape.extend(std::iter::repeat_n(nodes, d));
        let per = nodes.pow(d as u32);
        let len = k_stages * per;
        let what = "the stacked tables V, rho and decision";
        let oom = |_| SolverError::out_of_memory(len, StackedTables::BYTES_PER_NODE as usize, what);
        let (mut v, mut rho, mut decision) = (Vec::new(), Vec::new(), Vec::<u8>::new());
        v.try_reserve_exact(len).map_err(oom)?;
        rho.try_reserve_exact(len).map_err(oom)?;
        decision.try_reserve_exact(len).map_err(oom)?;
        for k in 0..k_stages {
            let t = self.stage_tables(k);
            v.extend_from_slice(&t.v);
            rho.extend_from_slice(&t.rho);
            decision.extend_from_slice(&t.decision);
        }
        let axes = (0..d)
            .map(|axis| {
                let mut a = Vec::with_capacity(k_stages * nodes);
                for k in 0..k_stages {
                    a.extend(p.grid(k).grid.axis(axis));
                }
                a
            })
            .collect();
        let s = &p.whitening.s;
        Ok(StackedTables {
            shape,
            v,
            rho,
            decision,
            axes,
            whitening_shape: (s.nrows(), s.ncols()),
            whitening: voi::linalg::to_row_major(s),
        })
    }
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
        // G_{k+1}(Ãξ) at the nodes through the stage's stencil: the cells
        // and local coordinates `interp_far` would locate, computed once.
        let par = self.par;
        let st = p.stencil(k, par);
        let to = &p.grid(k + 1).grid;
        // One node: (V, ρ, decision).
        let node = |idx: usize| -> (f64, f64, u8) {
            let xi = sg.point(idx);
            let gi = st.apply(to, idx, g1, far);
            if loss == 0.0 {
                let cont = quad_form(m, xi) + gi;
                (vmax.min(cont), gi - g1_0, u8::from(cont > vmax))
            } else {
                let qk = quad_form(q_k, xi);
                let d = qk + gi - g1_0 - reach;
                let tail = qk - quad_form(m, xi);
                let sigma = tr1 + g1_0 + reach;
                (
                    sigma + if d > 0.0 { loss * d } else { d },
                    tail + gi - g1_0,
                    u8::from(d > 0.0),
                )
            }
        };
        // Chunks of nodes, over the pool on large grids (the same
        // arithmetic per node either way).
        let run = |start: usize, v: &mut [f64], rho: &mut [f64], dec: &mut [u8]| {
            for i in 0..v.len() {
                (v[i], rho[i], dec[i]) = node(start + i);
            }
        };
        if par.nodes(total) {
            use rayon::prelude::*;
            const CHUNK: usize = 4096;
            t.v.par_chunks_mut(CHUNK)
                .zip(t.rho.par_chunks_mut(CHUNK))
                .zip(t.decision.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(c, ((v, rho), dec))| run(c * CHUNK, v, rho, dec));
        } else {
            run(0, &mut t.v, &mut t.rho, &mut t.decision);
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
    /// G_k(0) = E V_k(w), the expected value after a send at stage k − 1
    /// (k = 1..=K; 0 at K).
    pub fn g_at_zero(&self, k: usize) -> f64 {
        if k >= self.stages() {
            return 0.0;
        }
        self.g[k][self.prep.grid(k).grid.centre()]
    }
    /// ξ = S^{−1}η.
    fn whiten(&self, eta: &[f64]) -> [f64; MAX_DIM] {
        let d = self.prep.dim();
        let mut xi = [0.0; MAX_DIM];
        mat_vec(
            &self.prep.s_inv,
            &eta[..self.prep.state_dim()],
            &mut xi[..d],
        );
        xi
    }
    fn voi_whitened(&self, k: usize, xi: &[f64]) -> f64 {
        let p = &self.prep;
        // The grid's value outside a singular stage's box is that of
        // sending (docs/singular.md): the policy the tables describe sends.
        if p.singular[k] && p.grid(k).grid.locate(xi).is_none() {
            return f64::INFINITY;
        }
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
}
