//! Exact VoI by backward induction on a grid (MODEL.md §5), and exact
//! evaluation of any (k, η)-feedback policy by the same recursion.
//!
//! ```text
//! V_K ≡ 0,   G_{k+1}(y) = E V_{k+1}(y + w)
//! V_k(η) = min{ θ + G_{k+1}(0),  η'M_kη + G_{k+1}(Aη) }
//! VoI_k(η) = −θ + η'M_kη + ρ_k(η),   ρ_k(η) = G_{k+1}(Aη) − G_{k+1}(0)
//! ```
//!
//! In whitened coordinates the blur is separable; U = V − V_max is zero
//! outside the no-send set, so blurring U with zero padding is exact when
//! every boundary node sends. G is interpolated multilinearly at Ãξ with a
//! stencil computed once per problem and θ (Ã is time-invariant).

use crate::bellman::{check_boundary, expectation, Lossy};
use crate::error::{Result, SolverError};
pub use crate::evaluation::Evaluation;
pub use crate::grid::StageGrid;
use crate::grid::{fill_nodes_many, Grid, Stencil, Whitening, MAX_DIM};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use voi::linalg::{mat_vec, quad_form, spd_inverse, sym_eig, to_row_major, Matrix};
use voi::policy::{Policy, PolicyKind, SensorView};
use voi::problem::TriggerProblem;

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
    /// Set to stop a long solve early (checked once per stage).
    pub cancel: Option<Arc<AtomicBool>>,
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            grid: DEFAULT_GRID,
            margin: 4.0,
            max_memory: DEFAULT_MAX_MEMORY,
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
    fn check_cancel(&self) -> Result<()> {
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

/// Everything about the grids of one (problem, θ), built once.
///
/// Each stage k has its own box, sized from the no-send ellipsoid
/// {ξ'M̃_kξ ≤ θ} of that stage plus a margin (M_k shrinks near the end of
/// the horizon, and one box for all stages would waste the resolution of
/// the stationary part). Half-widths are rounded up on a 2 % geometric
/// ladder so that stages with (nearly) equal M_k share one grid, and with
/// it one interpolation stencil.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub whitening: Whitening,
    /// S^{−1}, row-major (whitening of off-grid queries).
    pub s_inv: Vec<f64>,
    /// Ã = S^{−1} A S, row-major.
    pub a_tilde: Vec<f64>,
    /// M̃_k = S'M_kS, row-major, one per stage (or one if constant).
    pub m_tilde: Vec<Vec<f64>>,
    /// Ẽ = S'ES (mse weight).
    pub e_tilde: Vec<f64>,
    pub stages: usize,
    /// Grid of G_k for k = 0..=K (G_K ≡ 0 shares the grid of stage K−1).
    pub grids: Vec<Arc<StageGrid>>,
    /// Covariance of ξ_0 = S^{−1}η_0 (None: η_0 = 0).
    pub xi0_cov: Option<Matrix>,
    /// Nodes per axis.
    pub nodes: usize,
    /// Acknowledged loss probability p of the problem.
    pub loss: f64,
    /// With p > 0: the quadratic tails of the value functions.
    pub tails: Option<Tails>,
    /// The interpolation stencil of each stage transition k → k+1, built
    /// on first use and shared by every solve and evaluation on these
    /// grids (MODEL.md §7: Ã is time-invariant). `stencil_of[k]` indexes
    /// `stencils`; consecutive stages with the same pair of grids share.
    stencil_of: Vec<usize>,
    stencils: Vec<std::sync::OnceLock<Arc<Stencil>>>,
}

/// Under acknowledged loss p > 0 a send fails with probability p, so far
/// out (where sending is optimal) V_k keeps growing like ξ'P_kξ instead of
/// levelling off. The solver carries V_k = ξ'P_kξ + (a bounded part) and
/// blurs only the bounded part: with C_k the stage weight (M̃_k for the
/// cost, Ẽ for the mse; 0 for the send count),
///
/// ```text
/// Q_k = C_k + Ã'P_{k+1}Ã,   P_k = p Q_k,   P_K = 0,
/// ```
///
/// the never-delivered continuation's weight (docs/channel.md).
#[derive(Debug, Clone)]
pub struct Tails {
    /// Q_k (row-major) for k = 0..K−1, for the cost [0] and the mse [1].
    pub q: [Vec<Vec<f64>>; 2],
    /// tr P_k for k = 0..=K (whitened noise: tr(P_k W̃) = tr P_k).
    pub tr: [Vec<f64>; 2],
}

impl Tails {
    fn new(p: f64, a_t: &Matrix, m_t: &[Matrix], e_t: &Matrix, stages: usize) -> Result<Tails> {
        let n = a_t.nrows();
        let mut pk = [Matrix::zeros(n, n), Matrix::zeros(n, n)];
        let mut q = [vec![Vec::new(); stages], vec![Vec::new(); stages]];
        let mut tr = [vec![0.0; stages + 1], vec![0.0; stages + 1]];
        for k in (0..stages).rev() {
            let ck = [&m_t[if m_t.len() == 1 { 0 } else { k }], e_t];
            for f in 0..2 {
                let qk = voi::linalg::symmetrize(&(ck[f] + a_t.transpose() * &pk[f] * a_t));
                pk[f] = &qk * faer::Scale(p);
                tr[f][k] = voi::linalg::trace(&pk[f]);
                if !tr[f][k].is_finite() {
                    return Err(voi::Error::Overflow {
                        what: "tail weight P_k of the lossy value function".into(),
                        stage: k,
                    }
                    .into());
                }
                q[f][k] = to_row_major(&qk);
            }
        }
        Ok(Tails { q, tr })
    }
}

impl Prepared {
    /// Q_k of functional f (0 cost, 1 mse): the weight of the quadratic
    /// part of "not sent" (C_k itself without loss).
    pub fn quad(&self, f: usize, k: usize) -> &[f64] {
        match &self.tails {
            Some(t) => &t.q[f][k],
            None if f == 0 => self.m(k),
            None => &self.e_tilde,
        }
    }
    /// tr P_k of functional f (0 without loss).
    pub fn tail_trace(&self, f: usize, k: usize) -> f64 {
        self.tails.as_ref().map_or(0.0, |t| t.tr[f][k])
    }
    /// M̃_k (row-major).
    pub fn m(&self, k: usize) -> &[f64] {
        if self.m_tilde.len() == 1 {
            &self.m_tilde[0]
        } else {
            &self.m_tilde[k]
        }
    }
    /// The grid of stage k.
    pub fn grid(&self, k: usize) -> &StageGrid {
        &self.grids[k]
    }
    /// State dimension.
    pub fn dim(&self) -> usize {
        self.whitening.s.nrows()
    }
}

/// Rounds a half-width up onto a geometric ladder of ratio 2^(1/32).
fn ladder(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    ((x.log2() * 32.0).ceil() / 32.0).exp2()
}

/// Validates and builds the grids of one (problem, θ).
pub fn prepare(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Prepared> {
    voi::policy::check_theta(theta)?;
    voi::problem::check_loss(problem.loss)?;
    let n = problem.n();
    if n > MAX_DIM {
        return Err(SolverError::DimensionTooLarge {
            dim: n,
            max: MAX_DIM,
        });
    }
    if problem.stages == 0 {
        return Err(SolverError::NoStages);
    }
    let needed = memory_needed(n, opts.grid(), problem.stages);
    if needed > opts.max_memory() {
        return Err(SolverError::MemoryLimit {
            needed,
            needed_gib: needed as f64 / (1u64 << 30) as f64,
            limit: opts.max_memory(),
        });
    }
    let wh = Whitening::new(&problem.w)?;
    let s = &wh.s;
    let a_t = &wh.s_inv * &problem.a * s;
    let distinct = match &problem.weights {
        voi::problem::StageWeights::Constant(_) => 1,
        voi::problem::StageWeights::Sequence(v) => v.len(),
    };
    let m_t: Vec<Matrix> = (0..distinct)
        .map(|k| voi::linalg::symmetrize(&(s.transpose() * problem.m(k) * s)))
        .collect();
    // Box of stage k: the no-send set lies in {ξ'M̃_kξ ≤ θ} when ρ ≥ 0,
    // whose extent along axis i is sqrt(θ (M̃_k^{−1})_ii); plus the margin,
    // beyond which G_k equals its far value to within the Gaussian tail.
    // Under loss the threshold is θ/(1 − p).
    let theta = theta / (1.0 - problem.loss);
    let mut halves: Vec<Vec<f64>> = Vec::with_capacity(distinct);
    for (k, mk) in m_t.iter().enumerate() {
        let mut half = vec![opts.margin(); n];
        if theta > 0.0 {
            let (vals, _) = sym_eig("M_k", mk)?;
            if vals[0] <= 1e-14 * vals[n - 1].abs().max(f64::MIN_POSITIVE) {
                return Err(SolverError::SingularWeight {
                    stage: k,
                    min_eigenvalue: vals[0],
                });
            }
            let minv = spd_inverse("M_k", mk)?;
            for (i, h) in half.iter_mut().enumerate() {
                *h += ladder((theta * minv[(i, i)]).sqrt());
            }
        }
        halves.push(half);
    }
    let mut grids: Vec<Arc<StageGrid>> = Vec::with_capacity(problem.stages + 1);
    for k in 0..problem.stages {
        let half = &halves[if distinct == 1 { 0 } else { k }];
        match grids.last() {
            Some(g) if &g.grid.half == half => grids.push(g.clone()),
            _ => grids.push(Arc::new(StageGrid::new(
                Grid::new(opts.grid(), half.clone()),
                &wh,
            ))),
        }
    }
    grids.push(grids[problem.stages - 1].clone());
    let mut stencil_of = Vec::with_capacity(problem.stages);
    let mut pairs = 0usize;
    for k in 0..problem.stages {
        let same =
            k > 0 && Arc::ptr_eq(&grids[k], &grids[k - 1]) && Arc::ptr_eq(&grids[k + 1], &grids[k]);
        if !same {
            pairs += 1;
        }
        stencil_of.push(pairs - 1);
    }
    let e_t = voi::linalg::symmetrize(&(s.transpose() * &problem.mse_weight * s));
    let tails = if problem.loss > 0.0 {
        Some(Tails::new(problem.loss, &a_t, &m_t, &e_t, problem.stages)?)
    } else {
        None
    };
    let e_tilde = to_row_major(&e_t);
    let xi0_cov = if problem.eta0_is_zero() {
        None
    } else {
        Some(&wh.s_inv * &problem.eta0_cov * wh.s_inv.transpose())
    };
    Ok(Prepared {
        s_inv: to_row_major(&wh.s_inv),
        whitening: wh,
        a_tilde: to_row_major(&a_t),
        m_tilde: m_t.iter().map(to_row_major).collect(),
        e_tilde,
        stages: problem.stages,
        grids,
        xi0_cov,
        nodes: opts.grid(),
        loss: problem.loss,
        tails,
        stencil_of,
        stencils: (0..pairs).map(|_| std::sync::OnceLock::new()).collect(),
    })
}

impl Prepared {
    /// The stencil from the grid of stage k to that of k+1 (built once).
    pub fn stencil(&self, k: usize) -> Arc<Stencil> {
        self.stencils[self.stencil_of[k]]
            .get_or_init(|| {
                Arc::new(Stencil::new(
                    &self.grids[k].grid,
                    &self.grids[k + 1].grid,
                    &self.a_tilde,
                ))
            })
            .clone()
    }
}

/// E f(ξ_0) for ξ_0 ~ N(0, cov): tensor midpoint rule on the principal
/// axes of cov over ±8σ (f is Lipschitz, so this converges fast enough and
/// needs no smoothness).
pub fn expect_gaussian(cov: &Matrix, f: impl Fn(&[f64]) -> f64) -> Result<f64> {
    let n = cov.nrows();
    let (vals, vecs) = sym_eig("Cov(eta_0)", cov)?;
    let vmax = vals.iter().cloned().fold(0.0, f64::max);
    let axes: Vec<usize> = (0..n).filter(|&i| vals[i] > 1e-14 * vmax).collect();
    let q: usize = match axes.len() {
        0 => return Ok(f(&vec![0.0; n])),
        1 => 801,
        2 => 201,
        _ => 61,
    };
    let dz = 16.0 / q as f64;
    let z: Vec<f64> = (0..q).map(|i| -8.0 + (i as f64 + 0.5) * dz).collect();
    let w: Vec<f64> = z.iter().map(|z| (-0.5 * z * z).exp()).collect();
    let wsum: f64 = w.iter().sum();
    let mut total = 0.0;
    let count = q.pow(axes.len() as u32);
    let mut xi = vec![0.0; n];
    for c in 0..count {
        let mut r = c;
        let mut weight = 1.0;
        xi.iter_mut().for_each(|x| *x = 0.0);
        for &ax in &axes {
            let j = r % q;
            r /= q;
            weight *= w[j] / wsum;
            let amp = vals[ax].sqrt() * z[j];
            for i in 0..n {
                xi[i] += amp * vecs[(i, ax)];
            }
        }
        total += weight * f(&xi);
    }
    Ok(total)
}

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
struct Work {
    d: Vec<f64>,
    send: Vec<bool>,
    t: Vec<f64>,
    scratch: Vec<f64>,
    /// Under loss: the bounded far part e, its projection, and an
    /// all-false send table (e is projected over whole cells).
    e: Vec<f64>,
    e_lumped: Vec<f64>,
    none: Vec<bool>,
}

impl Work {
    fn new(total: usize, lossy: bool) -> Work {
        let extra = if lossy { total } else { 0 };
        Work {
            d: vec![0.0; total],
            send: vec![false; total],
            t: vec![0.0; total],
            scratch: vec![0.0; total],
            e: vec![0.0; extra],
            e_lumped: vec![0.0; extra],
            none: vec![false; extra],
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
fn node_values(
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
fn add_and_floor(g: &mut [f64], offset: f64, far: f64, dim: usize) -> f64 {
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
        crate::grid::find_crossings(&sg.grid, &w.send[..scan], &mut w.t, |i| {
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
        let Work {
            d,
            send,
            t,
            scratch,
            e,
            e_lumped,
            none,
        } = &mut w;
        let lossy = (loss > 0.0).then(|| Lossy {
            p: loss,
            q,
            vmax,
            far: far_next,
            e,
            e_lumped,
            none,
        });
        expectation(sg, d, send, t, even, lossy, &support, scratch, &mut gk);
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

/// G_{k} at Ãξ for an off-grid ξ (the far value outside the box of k).
fn interp_far(prep: &Prepared, k: usize, g: &[f64], far: f64, xi: &[f64]) -> f64 {
    let mut y = [0.0; MAX_DIM];
    let d = prep.dim();
    mat_vec(&prep.a_tilde, xi, &mut y[..d]);
    prep.grid(k).grid.interp(g, &y[..d]).unwrap_or(far)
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
    sol: Solution,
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

/// Where along the last-axis cell [idx, idx+1] the policy's decision
/// switches: a bracket on its off-grid decision, narrowed by the Illinois
/// variant of regula falsi on its score (superlinear where the score is
/// smooth, as VoIP's and the exact VoI's are) with a bisection step
/// whenever the secant would leave the bracket; to 1e-12 of the cell.
fn policy_crossing(sg: &StageGrid, s: &[f64], policy: &dyn Policy, k: usize, idx: usize) -> f64 {
    let d = sg.grid.dim;
    let x0 = sg.point(idx);
    let h = sg.grid.h[d - 1];
    let mut xi = [0.0; MAX_DIM];
    let mut eta = [0.0; MAX_DIM];
    let mut score = |t: f64| {
        xi[..d].copy_from_slice(x0);
        xi[d - 1] += t * h;
        mat_vec(s, &xi[..d], &mut eta[..d]);
        policy.value(&SensorView {
            k,
            eta: &eta[..d],
            since_send: None,
        })
    };
    let (mut a, mut b) = (0.0, 1.0);
    let (mut fa, mut fb) = (score(a), score(b));
    let left = fa > 0.0;
    if (fb > 0.0) == left {
        // The nodes decide alike after all (a score of exactly 0 at a node).
        return 0.5;
    }
    // Which end was kept last time (for the Illinois halving).
    let mut kept = 0i8;
    for _ in 0..100 {
        if b - a <= 1e-12 {
            break;
        }
        let secant = b - fb * (b - a) / (fb - fa);
        let c = if secant.is_finite() && secant > a && secant < b {
            secant
        } else {
            0.5 * (a + b)
        };
        let fc = score(c);
        if (fc > 0.0) == left {
            a = c;
            fa = fc;
            if kept == 1 {
                fb *= 0.5;
            }
            kept = 1;
        } else {
            b = c;
            fb = fc;
            if kept == -1 {
                fa *= 0.5;
            }
            kept = -1;
        }
        if fc == 0.0 {
            return c;
        }
    }
    0.5 * (a + b)
}

/// Grid evaluation of a (k, η)-feedback policy on prepared grids.
///
/// Three functionals share one decision table: the cost, the number of
/// sends and the mse part. For each, D = (value if not sent) − (value if
/// sent) is smooth, and the policy's switching surface is located by
/// bisection, so the jump of the value at the surface is integrated to
/// second order.
pub fn evaluate_prepared(
    prep: &Prepared,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    let total = prep.grids[0].grid.total;
    let d = prep.dim();
    let s = to_row_major(&prep.whitening.s);
    let mut g: [Vec<f64>; 3] = [vec![0.0; total], vec![0.0; total], vec![0.0; total]];
    let mut far = [0.0f64; 3];
    let mut dv: [Vec<f64>; 3] = [vec![0.0; total], vec![0.0; total], vec![0.0; total]];
    let loss = prep.loss;
    let keep = 1.0 - loss;
    let mut w = Work::new(total, loss > 0.0);
    // The (zero) quadratic weight of the send count under loss.
    let zero = vec![0.0; d * d];
    let mut eta = vec![0.0; d];
    let mut at0 = [0.0f64; 3];
    // The exact-VoI policy of a solve on these very grids.
    let own_solution = policy
        .as_any()
        .and_then(|a| a.downcast_ref::<ExactVoi>())
        .map(|e| &e.sol)
        .filter(|sol| std::ptr::eq(&*sol.prep, prep));
    for k in (0..prep.stages).rev() {
        opts.check_cancel()?;
        if k == 0 {
            if let Some(cov) = &prep.xi0_cov {
                return initial_gaussian(prep, theta, policy, cov, &g, far);
            }
        }
        let sg = prep.grid(k);
        let st = prep.stencil(k);
        let (qc, qe) = (prep.quad(0, k), prep.quad(1, k));
        let to = &prep.grid(k + 1).grid;
        if let Some(sol) = own_solution {
            // The node decisions of the solve itself, by the solve's own
            // step: VoI_k at the node.
            let (g1, far1) = (&sol.g[k + 1], sol.g_far[k + 1]);
            let vmax = sol.theta / keep + g1[to.centre()];
            node_values(prep, k, qc, &st, g1, far1, vmax, f64::NEG_INFINITY, &mut w);
        } else {
            for (idx, sd) in w.send.iter_mut().enumerate() {
                mat_vec(&s, sg.point(idx), &mut eta);
                *sd = policy.decide(&SensorView {
                    k,
                    eta: &eta,
                    since_send: None,
                });
            }
        }
        check_boundary(sg, &w.send, k)?;
        let c1 = to.centre();
        // Under loss the send values are σ_f − tr P_{f,k+1} (see Tails).
        let sv = [theta / keep + g[0][c1], 1.0 / keep + g[1][c1], g[2][c1]];
        // tr P_{f,k+1} for cost, count, mse.
        let tr1 = [prep.tail_trace(0, k + 1), 0.0, prep.tail_trace(1, k + 1)];
        {
            let [g0, g1, g2] = &g;
            let [d0, d1, d2] = &mut dv;
            fill_nodes_many([d0, d1, d2], |idx| {
                let xi = sg.point(idx);
                let [a0, a1, a2] = st.apply_many(to, idx, [g0, g1, g2], far);
                [
                    quad_form(qc, xi) + a0 - sv[0],
                    a1 - sv[1],
                    quad_form(qe, xi) + a2 - sv[2],
                ]
            });
        }
        if k == 0 {
            let c = sg.grid.centre();
            for f in 0..3 {
                at0[f] = tr1[f] + sv[f] + if w.send[c] { loss * dv[f][c] } else { dv[f][c] };
            }
            break;
        }
        crate::grid::find_crossings(&sg.grid, &w.send, &mut w.t, |i| {
            policy_crossing(sg, &s, policy, k, i)
        });
        let support = if loss == 0.0 {
            crate::grid::no_send_support(&sg.grid, &w.send)
        } else {
            crate::grid::Support::All
        };
        for f in 0..3 {
            let offset = if loss > 0.0 {
                tr1[f] + keep * sv[f] + loss * far[f]
            } else {
                sv[f]
            };
            let Work {
                send,
                t,
                scratch,
                e,
                e_lumped,
                none,
                ..
            } = &mut w;
            let lossy = (loss > 0.0).then(|| Lossy {
                p: loss,
                q: [qc, &zero[..], qe][f],
                vmax: sv[f],
                far: far[f],
                e,
                e_lumped,
                none,
            });
            expectation(
                sg, &dv[f], send, t, false, lossy, &support, scratch, &mut g[f],
            );
            g[f].iter_mut().for_each(|x| *x += offset);
            far[f] = offset;
        }
    }
    Ok(Evaluation {
        cost: at0[0],
        sends: at0[1],
        mse_part: at0[2],
    })
}

/// E J_0(η_0) for Gaussian η_0: J_0 off-grid from the policy's stage-0
/// decision, the exact stage cost and the interpolated G_1.
fn initial_gaussian(
    prep: &Prepared,
    theta: f64,
    policy: &dyn Policy,
    cov: &Matrix,
    g1: &[Vec<f64>; 3],
    far1: [f64; 3],
) -> Result<Evaluation> {
    let s = to_row_major(&prep.whitening.s);
    let c = prep.grid(1).grid.centre();
    let d = prep.dim();
    let sv = [theta + g1[0][c], 1.0 + g1[1][c], g1[2][c]];
    let loss = prep.loss;
    let tr1 = [prep.tail_trace(0, 1), 0.0, prep.tail_trace(1, 1)];
    let mut out = [0.0; 3];
    for (f, o) in out.iter_mut().enumerate() {
        *o = expect_gaussian(cov, |xi| {
            let mut eta = [0.0; MAX_DIM];
            mat_vec(&s, xi, &mut eta[..d]);
            let send = policy.decide(&SensorView {
                k: 0,
                eta: &eta[..d],
                since_send: None,
            });
            if send && loss == 0.0 {
                return sv[f];
            }
            // Not sent, or sent and lost (Q_0 carries the tail of G_1).
            let stage = match f {
                0 => quad_form(prep.quad(0, 0), xi),
                1 => 0.0,
                _ => quad_form(prep.quad(1, 0), xi),
            };
            let wait = stage + tr1[f] + interp_far(prep, 1, &g1[f], far1[f], xi);
            if send {
                // σ-form: s_f + p·wait + (1 − p)·G_f(0).
                [theta, 1.0, 0.0][f] + loss * wait + (1.0 - loss) * (tr1[f] + g1[f][c])
            } else {
                wait
            }
        })?;
    }
    Ok(Evaluation {
        cost: out[0],
        sends: out[1],
        mse_part: out[2],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Skipping the interpolation at nodes that surely send changes
    /// neither a decision nor anything the projection reads: the lumped
    /// tables with and without the skip are identical to the bit.
    #[test]
    fn skipping_sure_send_nodes_changes_nothing() {
        let ncs = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
        let opts = SolveOptions::default();
        for theta in [0.05, 0.3] {
            let prep = Arc::new(prepare(&ncs.trigger, theta, &opts).unwrap());
            let sol = solve_prepared(prep.clone(), theta, &opts).unwrap();
            for k in [0, prep.stages / 2, prep.stages - 2] {
                let sg = prep.grid(k);
                let total = sg.grid.total;
                let st = prep.stencil(k);
                let (g1, far1) = (&sol.g[k + 1], sol.g_far[k + 1]);
                let vmax = theta + g1[prep.grid(k + 1).grid.centre()];
                let floor = add_and_floor(&mut g1.clone(), 0.0, far1, sg.grid.dim);
                let mut out = Vec::new();
                for f in [floor, f64::NEG_INFINITY] {
                    let mut w = Work::new(total, false);
                    node_values(&prep, k, prep.m(k), &st, g1, far1, vmax, f, &mut w);
                    let d = w.d.clone();
                    crate::grid::find_crossings(&sg.grid, &w.send, &mut w.t, |i| {
                        d[i] / (d[i] - d[i + 1])
                    });
                    let mut u = vec![0.0; total];
                    crate::grid::lumped_last_axis(&sg.grid, &w.d, &w.send, &w.t, &mut u, true);
                    out.push((w.send.clone(), u));
                }
                assert!(
                    out[0].0 == out[1].0,
                    "θ {theta} stage {k}: decisions differ"
                );
                let same = out[0]
                    .1
                    .iter()
                    .zip(&out[1].1)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "θ {theta} stage {k}: projections differ");
                assert!(out[0].0.iter().any(|&s| !s), "a no-send node exists");
            }
        }
    }
}
