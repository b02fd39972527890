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

use crate::error::{Result, SolverError};
use crate::grid::{Blur, Grid, Stencil, Whitening};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use voi::linalg::{mat_vec, quad_form, spd_inverse, sym_eig, to_row_major, Matrix};
use voi::policy::{Policy, PolicyKind, SensorView};
use voi::problem::TriggerProblem;

/// Smallest accepted number of nodes per axis.
pub const MIN_GRID: usize = 9;
/// Default nodes per axis.
pub const DEFAULT_GRID: usize = 129;
/// Default memory limit for the value tables (4 GiB).
pub const DEFAULT_MAX_MEMORY: u64 = 4 << 30;

/// Settings of a grid solve.
#[derive(Debug, Clone)]
pub struct SolveOptions {
    /// Nodes per axis (odd, at least [`MIN_GRID`]).
    pub grid: usize,
    /// Margin of the box beyond the no-send ellipsoid and its image under
    /// Ã, in noise standard deviations.
    pub margin: f64,
    /// Refuse tables larger than this many bytes.
    pub max_memory: u64,
    /// Set to stop a long solve early (checked once per stage).
    pub cancel: Option<Arc<AtomicBool>>,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            grid: DEFAULT_GRID,
            margin: 4.0,
            max_memory: DEFAULT_MAX_MEMORY,
            cancel: None,
        }
    }
}

impl SolveOptions {
    fn check_cancel(&self) -> Result<()> {
        match &self.cancel {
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

/// Everything about the grid of one (problem, θ), built once.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub grid: Grid,
    pub whitening: Whitening,
    /// Ã = S^{−1} A S, row-major.
    pub a_tilde: Vec<f64>,
    /// M̃_k = S'M_kS, row-major, one per stage (or one if constant).
    pub m_tilde: Vec<Vec<f64>>,
    /// Ẽ = S'ES (mse weight).
    pub e_tilde: Vec<f64>,
    pub stencil: Stencil,
    pub blur: Blur,
    pub stages: usize,
    /// Node coordinates, `dim` per node.
    pub points: Vec<f64>,
    /// Indices of the boundary nodes.
    pub boundary: Vec<usize>,
    /// Covariance of ξ_0 = S^{−1}η_0 (None: η_0 = 0).
    pub xi0_cov: Option<Matrix>,
}

impl Prepared {
    /// M̃_k (row-major).
    pub fn m(&self, k: usize) -> &[f64] {
        if self.m_tilde.len() == 1 {
            &self.m_tilde[0]
        } else {
            &self.m_tilde[k]
        }
    }
    /// Coordinates of node idx.
    pub fn point(&self, idx: usize) -> &[f64] {
        let d = self.grid.dim;
        &self.points[idx * d..(idx + 1) * d]
    }
}

/// Validates and builds the grid of one (problem, θ).
pub fn prepare(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Prepared> {
    voi::policy::check_theta(theta)?;
    let n = problem.n();
    if n > 3 {
        return Err(SolverError::DimensionTooLarge(n));
    }
    if opts.grid < MIN_GRID {
        return Err(SolverError::GridTooSmall {
            grid: opts.grid,
            min: MIN_GRID,
        });
    }
    if opts.grid % 2 == 0 {
        return Err(SolverError::GridEven(opts.grid));
    }
    if !(opts.margin.is_finite() && opts.margin > 0.0) {
        return Err(
            voi::Error::param("margin", opts.margin, "must be a positive finite number").into(),
        );
    }
    if problem.stages == 0 {
        return Err(SolverError::NoStages);
    }
    let needed = memory_needed(n, opts.grid, problem.stages);
    if needed > opts.max_memory {
        return Err(SolverError::MemoryLimit {
            needed,
            needed_gib: needed as f64 / (1u64 << 30) as f64,
            limit: opts.max_memory,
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
    // Box: the no-send set lies in {ξ'M̃ξ ≤ θ} (as ρ ≥ 0); the box must hold
    // that ellipsoid and its image under Ã, plus a margin.
    let mut half = vec![0.0f64; n];
    if theta > 0.0 {
        for (k, mk) in m_t.iter().enumerate() {
            let (vals, _) = sym_eig("M_k", mk)?;
            if vals[0] <= 1e-14 * vals[n - 1].abs().max(f64::MIN_POSITIVE) {
                return Err(SolverError::SingularWeight {
                    stage: k,
                    min_eigenvalue: vals[0],
                });
            }
            let minv = spd_inverse("M_k", mk)?;
            let img = &a_t * &minv * a_t.transpose();
            for i in 0..n {
                let e = (theta * minv[(i, i)])
                    .sqrt()
                    .max((theta * img[(i, i)]).sqrt());
                half[i] = half[i].max(e);
            }
        }
    }
    for hi in half.iter_mut() {
        *hi += opts.margin;
    }
    let grid = Grid::new(opts.grid, half);
    let a_tilde = to_row_major(&a_t);
    let stencil = Stencil::new(&grid, &a_tilde);
    let blur = Blur::new(&grid, &wh);
    let mut points = vec![0.0; grid.total * n];
    for idx in 0..grid.total {
        grid.point(idx, &mut points[idx * n..(idx + 1) * n]);
    }
    let boundary = (0..grid.total).filter(|&i| grid.on_boundary(i)).collect();
    let e_tilde = to_row_major(&voi::linalg::symmetrize(
        &(s.transpose() * &problem.mse_weight * s),
    ));
    let xi0_cov = if problem.eta0_is_zero() {
        None
    } else {
        Some(&wh.s_inv * &problem.eta0_cov * wh.s_inv.transpose())
    };
    Ok(Prepared {
        grid,
        whitening: wh,
        a_tilde,
        m_tilde: m_t.iter().map(to_row_major).collect(),
        e_tilde,
        stencil,
        blur,
        stages: problem.stages,
        points,
        boundary,
        xi0_cov,
    })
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
    /// G_k on the grid for k = 0..=K (G_K ≡ 0).
    pub g: Arc<Vec<Vec<f64>>>,
    /// Value of G_k far outside the no-send set: θ + G_{k+1}(0); 0 at K.
    pub g_far: Arc<Vec<f64>>,
    /// E V_0(η_0): the optimal expected Σ_k [θδ_k + (1−δ_k)η_k'M_kη_k].
    pub expected_cost: f64,
}

/// One backward stage of the optimal recursion: from G_{k+1} to U_k (in
/// `u`, before the blur). Returns V_max,k.
fn optimal_stage(
    prep: &Prepared,
    k: usize,
    theta: f64,
    g_next: &[f64],
    g_next_far: f64,
    u: &mut [f64],
) -> Result<f64> {
    let c = prep.grid.centre();
    let vmax = theta + g_next[c];
    let m = prep.m(k);
    for (idx, ui) in u.iter_mut().enumerate() {
        let q = quad_form(m, prep.point(idx));
        let cont = q + prep.stencil.apply(idx, g_next, g_next_far);
        *ui = (cont - vmax).min(0.0);
    }
    for &b in &prep.boundary {
        if u[b] < 0.0 {
            return Err(SolverError::BoxTooSmall {
                stage: k,
                point: prep.point(b).to_vec(),
            });
        }
    }
    Ok(vmax)
}

/// Solves the optimal triggering problem for one θ by backward induction.
pub fn solve(problem: &TriggerProblem, theta: f64, opts: &SolveOptions) -> Result<Solution> {
    let prep = Arc::new(prepare(problem, theta, opts)?);
    solve_prepared(prep, theta, opts)
}

/// [`solve`] on a prepared grid.
pub fn solve_prepared(prep: Arc<Prepared>, theta: f64, opts: &SolveOptions) -> Result<Solution> {
    let k_stages = prep.stages;
    let total = prep.grid.total;
    let mut g = vec![Vec::new(); k_stages + 1];
    let mut g_far = vec![0.0; k_stages + 1];
    g[k_stages] = vec![0.0; total];
    let mut u = vec![0.0; total];
    let mut scratch = vec![0.0; total];
    let mut v0_centre = 0.0;
    for k in (0..k_stages).rev() {
        opts.check_cancel()?;
        let vmax = optimal_stage(&prep, k, theta, &g[k + 1], g_far[k + 1], &mut u)?;
        if k == 0 {
            v0_centre = vmax + u[prep.grid.centre()];
        }
        let mut gk = u.clone();
        prep.blur.apply(&prep.grid, &mut gk, &mut scratch);
        gk.iter_mut().for_each(|x| *x += vmax);
        g[k] = gk;
        g_far[k] = vmax;
    }
    let expected_cost = match &prep.xi0_cov {
        None => v0_centre,
        Some(cov) => {
            let (g1, f1) = (&g[1], g_far[1]);
            let vmax0 = g_far[0];
            let p = &prep;
            expect_gaussian(cov, |xi| {
                let q = quad_form(p.m(0), xi);
                vmax0.min(q + interp_far(p, g1, f1, xi))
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

/// G at Ãξ for an off-grid ξ (the far value outside the box).
fn interp_far(prep: &Prepared, g: &[f64], far: f64, xi: &[f64]) -> f64 {
    let mut y = [0.0; 3];
    let d = prep.grid.dim;
    mat_vec(&prep.a_tilde, xi, &mut y[..d]);
    prep.grid.interp(g, &y[..d]).unwrap_or(far)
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
    /// V_k, ρ_k and the decisions at the nodes (derived from G_{k+1}).
    pub fn stage_tables(&self, k: usize) -> StageTables {
        let p = &self.prep;
        let c = p.grid.centre();
        let g1 = &self.g[k + 1];
        let far = self.g_far[k + 1];
        let vmax = self.theta + g1[c];
        let total = p.grid.total;
        let mut t = StageTables {
            v: vec![0.0; total],
            rho: vec![0.0; total],
            decision: vec![0; total],
        };
        let m = p.m(k);
        for idx in 0..total {
            let q = quad_form(m, p.point(idx));
            let gi = p.stencil.apply(idx, g1, far);
            let cont = q + gi;
            t.rho[idx] = gi - g1[c];
            t.v[idx] = vmax.min(cont);
            t.decision[idx] = u8::from(cont > vmax);
        }
        t
    }
    /// The exact-VoI policy as a [`Policy`].
    pub fn policy(&self) -> ExactVoi {
        ExactVoi { sol: self.clone() }
    }
    /// The exact VoI_k(η) (off-grid: exact quadratic plus interpolated G).
    pub fn voi(&self, k: usize, eta: &[f64]) -> f64 {
        let p = &self.prep;
        let d = p.grid.dim;
        let mut xi = [0.0; 3];
        mat_vec(
            &voi::linalg::to_row_major(&p.whitening.s_inv),
            eta,
            &mut xi[..d],
        );
        self.voi_whitened(k, &xi[..d])
    }
    fn voi_whitened(&self, k: usize, xi: &[f64]) -> f64 {
        let p = &self.prep;
        let g1 = &self.g[k + 1];
        let q = quad_form(p.m(k), xi);
        -self.theta + q + interp_far(p, g1, self.g_far[k + 1], xi) - g1[p.grid.centre()]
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
        let d = self.sol.prep.grid.dim;
        let mut xi = [0.0; 3];
        let s_inv = &self.sol.prep.whitening.s_inv;
        for i in 0..d {
            let mut s = 0.0;
            for j in 0..d {
                s += s_inv[(i, j)] * v.eta[j];
            }
            xi[i] = s;
        }
        self.sol.voi_whitened(v.k, &xi[..d])
    }
}

/// Expected totals of a policy over the K stages.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    /// E Σ [θ δ_k + (1−δ_k) η_k'M_kη_k].
    pub cost: f64,
    /// E Σ δ_k.
    pub sends: f64,
    /// E Σ (1−δ_k) η_k'Eη_k (E the problem's mse weight).
    pub mse_part: f64,
}

/// Exact evaluation of any policy: (k, η)-feedback policies on the grid,
/// schedule-only policies exactly over the schedule.
pub fn evaluate(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    match policy.kind() {
        PolicyKind::ScheduleOnly => crate::age::evaluate_schedule(problem, theta, policy),
        PolicyKind::StateFeedback => {
            let prep = prepare(problem, theta, opts)?;
            evaluate_prepared(&prep, theta, policy, opts)
        }
    }
}

/// Grid evaluation of a (k, η)-feedback policy on a prepared grid.
pub fn evaluate_prepared(
    prep: &Prepared,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    let total = prep.grid.total;
    let d = prep.grid.dim;
    let c = prep.grid.centre();
    let s = to_row_major(&prep.whitening.s);
    // Three functionals share one decision table: cost, sends, mse.
    let mut g: [Vec<f64>; 3] = [vec![0.0; total], vec![0.0; total], vec![0.0; total]];
    let mut far = [0.0f64; 3];
    let mut u: [Vec<f64>; 3] = [vec![0.0; total], vec![0.0; total], vec![0.0; total]];
    let mut scratch = vec![0.0; total];
    let mut eta = vec![0.0; d];
    let mut send = vec![false; total];
    let mut at0 = [0.0f64; 3];
    for k in (0..prep.stages).rev() {
        opts.check_cancel()?;
        if k == 0 {
            if let Some(cov) = &prep.xi0_cov {
                return initial_gaussian(prep, theta, policy, cov, &g, far);
            }
        }
        let m = prep.m(k);
        for (idx, sd) in send.iter_mut().enumerate() {
            mat_vec(&s, prep.point(idx), &mut eta);
            *sd = policy.decide(&SensorView {
                k,
                eta: &eta,
                since_send: None,
            });
        }
        for &b in &prep.boundary {
            if !send[b] {
                return Err(SolverError::BoxTooSmall {
                    stage: k,
                    point: prep.point(b).to_vec(),
                });
            }
        }
        let sv = [theta + g[0][c], 1.0 + g[1][c], g[2][c]];
        for idx in 0..total {
            if send[idx] {
                u[0][idx] = 0.0;
                u[1][idx] = 0.0;
                u[2][idx] = 0.0;
            } else {
                let xi = prep.point(idx);
                let q = quad_form(m, xi);
                let qe = quad_form(&prep.e_tilde, xi);
                u[0][idx] = q + prep.stencil.apply(idx, &g[0], far[0]) - sv[0];
                u[1][idx] = prep.stencil.apply(idx, &g[1], far[1]) - sv[1];
                u[2][idx] = qe + prep.stencil.apply(idx, &g[2], far[2]) - sv[2];
            }
        }
        if k == 0 {
            for f in 0..3 {
                at0[f] = sv[f] + u[f][c];
            }
        }
        for f in 0..3 {
            prep.blur.apply(&prep.grid, &mut u[f], &mut scratch);
            for (gi, ui) in g[f].iter_mut().zip(&u[f]) {
                *gi = sv[f] + ui;
            }
            far[f] = sv[f];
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
    let c = prep.grid.centre();
    let d = prep.grid.dim;
    let sv = [theta + g1[0][c], 1.0 + g1[1][c], g1[2][c]];
    let mut out = [0.0; 3];
    for (f, o) in out.iter_mut().enumerate() {
        *o = expect_gaussian(cov, |xi| {
            let mut eta = [0.0; 3];
            mat_vec(&s, xi, &mut eta[..d]);
            let send = policy.decide(&SensorView {
                k: 0,
                eta: &eta[..d],
                since_send: None,
            });
            if send {
                sv[f]
            } else {
                let stage = match f {
                    0 => quad_form(prep.m(0), xi),
                    1 => 0.0,
                    _ => quad_form(&prep.e_tilde, xi),
                };
                stage + interp_far(prep, &g1[f], far1[f], xi)
            }
        })?;
    }
    Ok(Evaluation {
        cost: out[0],
        sends: out[1],
        mse_part: out[2],
    })
}
