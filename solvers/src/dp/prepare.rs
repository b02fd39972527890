//! Preparing one (problem, θ): whitening, the per-stage boxes and grids,
//! the stencils, the loss tails, and off-grid queries of the tables.

use super::options::*;
use crate::error::{Result, SolverError};
use crate::grid::StageGrid;
use crate::grid::{Grid, Par, Stencil, Whitening, MAX_DIM};
use std::sync::Arc;
use voi::linalg::{mat_vec, spd_inverse, sym_eig, to_row_major, Matrix};
use voi::problem::TriggerProblem;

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
    /// The margin of the boxes (noise standard deviations).
    pub margin: f64,
    /// Acknowledged loss probability p of the problem.
    pub loss: f64,
    /// With p > 0: the quadratic tails of the value functions.
    pub tails: Option<Tails>,
    /// Per stage k = 0..K−1: M̃_k is singular, so its no-send set is an
    /// unbounded strip and the box is sized by the window weight; the
    /// boundary of such a stage need not send (MODEL.md §5b,
    /// docs/singular.md).
    pub singular: Vec<bool>,
    /// The interpolation stencil of each stage transition k → k+1, built
    /// on first use and shared by every solve and evaluation on these
    /// grids (MODEL.md §7: Ã is time-invariant). `stencil_of[k]` indexes
    /// `stencils`; consecutive stages with the same pair of grids share.
    pub(super) stencil_of: Vec<usize>,
    pub(super) stencils: Vec<std::sync::OnceLock<Arc<Stencil>>>,
    /// When some directions are seen by no stage weight ((A, M)
    /// unobservable), the grids are those of the seen coordinates
    /// (MODEL.md §5b's exact reduction, `whitening` maps the grid's ξ to
    /// the full η) and this holds what the mse of the unseen ones needs.
    pub unseen: Option<Arc<super::unseen::Unseen>>,
    /// The boxes of the singular stages hold the error of a pilot Monte
    /// Carlo of VoIP, which also oriented and graded the strip (graded
    /// grids, docs/graded.md); otherwise they were sized on the grid.
    pub piloted: bool,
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
    /// Q_k (row-major) for k = 0..K−1, for the cost (index 0) and the mse (index 1).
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
    /// Dimension of the grids (the state dimension, less the directions
    /// no stage sees).
    pub fn dim(&self) -> usize {
        self.whitening.s.ncols()
    }
    /// Dimension n of the state η.
    pub fn state_dim(&self) -> usize {
        self.whitening.s.nrows()
    }
}

/// Rounds a half-width up onto a geometric ladder of ratio 2^(1/32).
pub(super) fn ladder(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    ((x.log2() * 32.0).ceil() / 32.0).exp2()
}

/// What [`prepare`](crate::dp::prepare) computes before it builds a grid: every rule it
/// checks has been checked.
pub(super) struct Plan {
    wh: Whitening,
    a_t: Matrix,
    m_t: Vec<Matrix>,
    distinct: usize,
    /// Half-widths of the box of each distinct weight (whitened units).
    pub(super) halves: Vec<Vec<f64>>,
    /// Which distinct weights are singular.
    pub(super) singular: Vec<bool>,
    e_t: Matrix,
    tails: Option<Tails>,
    /// The grade α of each axis (0: uniform).
    grades: Vec<f64>,
    /// The boxes of the singular stages hold a pilot's error (graded
    /// grids, [`super::pilot`]): they are not refined on the grid.
    pub(super) piloted: bool,
}

/// The boxes, whitening and grades of one (problem, θ), after every rule of
/// [`super::check`]. With `pilot` false the pilot Monte Carlo of a graded
/// singular problem is skipped (its boxes and strip are then those of an
/// ungraded grid): for a caller that only validates.
pub(super) fn plan(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
    pilot: bool,
) -> Result<Plan> {
    voi::policy::check_real_theta(theta)?;
    voi::problem::check_loss(problem.loss())?;
    let n = problem.n();
    if n > MAX_DIM {
        return Err(SolverError::DimensionTooLarge {
            dim: n,
            max: MAX_DIM,
        });
    }
    if problem.stages() == 0 {
        return Err(SolverError::NoStages);
    }
    check_memory(memory_needed(n, opts.grid(), problem.stages()), opts)?;
    let mut wh = Whitening::new(problem.w())?;
    let distinct = match problem.weights() {
        voi::problem::StageWeights::Constant(_) => 1,
        voi::problem::StageWeights::Sequence(v) => v.len(),
    };
    let whitened = |s: &Matrix| -> Vec<Matrix> {
        (0..distinct)
            .map(|k| voi::linalg::symmetrize(&(s.transpose() * problem.m(k) * s)))
            .collect()
    };
    let mut m_t = whitened(&wh.s);
    // A singular weight's no-send set is a strip: align the whitened axes
    // with the principal axes of M̃_0 (any rotation keeps the noise N(0, I)
    // when every axis is noisy), so that the box is long along the strip
    // and narrow across it instead of wasting its corners.
    let any_singular = m_t.iter().any(|m| !definite(m));
    if any_singular && wh.noisy.iter().all(|&z| z) {
        let (_, r) = sym_eig("M_0", &m_t[0])?;
        wh.s = &wh.s * &r;
        wh.s_inv = r.transpose() * &wh.s_inv;
        m_t = whitened(&wh.s);
    }
    // The axes M̃_0 sees; the others are the strip of a singular weight.
    let dmax = (0..n).map(|i| m_t[0][(i, i)]).fold(0.0, f64::max);
    let seen: Vec<bool> = (0..n).map(|i| m_t[0][(i, i)] > 1e-9 * dmax).collect();
    // A graded grid's strip axes keep the noise's variance in their blur
    // (`grid::match_variance`). A uniform grid's boxes are sized by its own
    // forward pass, through the same blur: matched, the strip's random walk
    // shows, and the boxes grow beyond what a uniform grid can resolve
    // (cart_pole at 33⁴: half-widths of 700 σ), so uniform grids keep the
    // sampled kernel (docs/graded.md).
    if any_singular && opts.grade() > 0.0 {
        wh.strip = seen.iter().map(|&s| !s).collect();
    }
    // On a graded grid, where a singular weight's error goes is simulated
    // (docs/graded.md): the strip is turned onto the principal axes of
    // VoIP's error, and the boxes of the singular stages hold that error.
    let mut spread = None;
    if pilot && any_singular && opts.grade() > 0.0 && theta > 0.0 {
        let stages = pilot_stages(problem);
        let run = |wh: &Whitening, m_t: &[Matrix]| {
            let a_t = &wh.s_inv * problem.a() * &wh.s;
            let xi0_cov = (!problem.eta0_is_zero())
                .then(|| &wh.s_inv * problem.eta0_cov() * wh.s_inv.transpose());
            super::pilot::spread(&super::pilot::PilotProblem {
                a_t: &a_t,
                m_t,
                noisy: &wh.noisy,
                xi0_cov,
                theta,
                loss: problem.loss(),
                stages,
            })
        };
        let mut first = run(&wh, &m_t)?;
        let strip: Vec<usize> = (0..n).filter(|&i| !seen[i]).collect();
        if wh.noisy.iter().all(|&z| z) {
            if let Some(r) = super::pilot::strip_rotation(&first.second, &strip)? {
                wh.s = &wh.s * &r;
                wh.s_inv = r.transpose() * &wh.s_inv;
                m_t = whitened(&wh.s);
                first = run(&wh, &m_t)?;
            }
        }
        spread = Some(first);
    }
    let s = &wh.s;
    let a_t = &wh.s_inv * problem.a() * s;
    // Box of stage k: the no-send set lies in {ξ'M̃_kξ ≤ θ} when ρ ≥ 0,
    // whose extent along axis i is sqrt(θ (M̃_k^{−1})_ii); plus the margin,
    // beyond which G_k equals its far value to within the Gaussian tail.
    // Under loss the threshold is θ/(1 − p). A singular M̃_k has an
    // unbounded no-send strip (MODEL.md §5b): its box is sized by the
    // window weight instead (docs/singular.md), and its boundary need not
    // send.
    let price = theta;
    let theta = theta / (1.0 - problem.loss());
    let mut halves: Vec<Vec<f64>> = Vec::with_capacity(distinct);
    let mut singular = Vec::with_capacity(distinct);
    // The average weight: what the stages see together. A direction it
    // does not see within n steps is seen by no stage ((A, M)
    // unobservable): the value is constant along it while the error grows
    // there without bound, which only the exact reduction of §5b handles.
    // (Trailing stages that see less, down to M_k = 0, are harmless: the
    // error can grow along what they miss only for the few stages left.)
    let mean = {
        let mut s = Matrix::zeros(n, n);
        for m in &m_t {
            s += m;
        }
        s * (1.0 / distinct as f64)
    };
    let mut checked = false;
    // The largest θ whose no-send box stays within MAX_HALF (where known:
    // the definite stages').
    let mut theta_max = f64::INFINITY;
    for (k, mk) in m_t.iter().enumerate() {
        let mut half = vec![opts.margin(); n];
        let pd = definite(mk);
        singular.push(!pd);
        if pd && theta > 0.0 {
            let minv = spd_inverse("M_k", mk)?;
            for (i, h) in half.iter_mut().enumerate() {
                *h += ladder((theta * minv[(i, i)]).sqrt());
                theta_max = theta_max.min(MAX_HALF * MAX_HALF / 4.0 / minv[(i, i)]);
            }
        } else if !pd {
            if !checked {
                let window = window_weight(&a_t, &mean);
                let (wv, _) = sym_eig("window weight", &window)?;
                if wv[0] <= 1e-12 * wv[n - 1].abs().max(f64::MIN_POSITIVE) {
                    return Err(SolverError::UnseenDirection {
                        stage: k,
                        min_eigenvalue: wv[0],
                    });
                }
                checked = true;
            }
            if let Some(sp) = &spread {
                for (h, &r) in half.iter_mut().zip(&sp.reach) {
                    *h += ladder(r);
                }
            } else if theta > 0.0 {
                // A first guess of where the error goes while it is not
                // sent (refined by `adapt`): one standard deviation of the
                // never-sent error at the age at which its expected stage
                // cost under the average weight reaches θ.
                let reach = reach_covariance(&a_t, &mean, theta, problem.stages());
                for (i, h) in half.iter_mut().enumerate() {
                    *h += ladder(reach[(i, i)].sqrt());
                }
            }
        }
        if opts.box_scale() != 1.0 {
            half.iter_mut().for_each(|h| *h *= opts.box_scale());
        }
        if half.iter().any(|h| h.is_nan() || h.abs() > MAX_HALF) {
            return Err(SolverError::ThetaBeyondScale {
                theta,
                max_half: MAX_HALF,
                theta_max: theta_max.is_finite().then_some(theta_max),
            });
        }
        halves.push(half);
    }
    // The axes M̃_0 sees take the grade asked for (on a piloted grid at
    // least the one that resolves VoIP's band); a strip axis is graded
    // only on a piloted grid, to the error the pilot saw there.
    let strip_half = singular.iter().position(|&s| s).map(|k| &halves[k]);
    let grades: Vec<f64> = (0..n)
        .map(|i| match (&spread, strip_half) {
            (Some(_), Some(h)) if seen[i] => {
                let band = (price / m_t[0][(i, i)]).sqrt();
                seen_grade(h[i], band, opts.grid()).max(opts.grade())
            }
            _ if seen[i] => opts.grade(),
            (Some(sp), Some(h)) => strip_grade(sp, i, h[i]),
            _ => 0.0,
        })
        .collect();
    let e_t = voi::linalg::symmetrize(&(s.transpose() * problem.mse_weight() * s));
    let tails = if problem.loss() > 0.0 {
        Some(Tails::new(
            problem.loss(),
            &a_t,
            &m_t,
            &e_t,
            problem.stages(),
        )?)
    } else {
        None
    };
    Ok(Plan {
        wh,
        a_t,
        m_t,
        distinct,
        halves,
        singular,
        e_t,
        tails,
        grades,
        piloted: spread.is_some(),
    })
}

/// Stages of the horizon over which a stationary (one-stage) problem's
/// reach is measured (by the grid's forward pass or by the pilot).
pub const PROBE_STAGES: usize = 200;

/// The stages over which a problem's error is followed: a one-stage
/// problem with a constant weight is the stationary problem of relative
/// value iteration, whose error is seen over a long horizon of that weight.
pub(super) fn pilot_stages(problem: &TriggerProblem) -> usize {
    match problem.weights() {
        voi::problem::StageWeights::Constant(_) if problem.stages() == 1 => PROBE_STAGES,
        _ => problem.stages(),
    }
}

/// The least grade of a seen axis of half-width L on a piloted grid: the
/// one whose centre cell, (L/c)·α/sinh α with c = (nodes − 1)/2, is half
/// the half-width b = sqrt(θ/λ) of VoIP's no-send band along it (λ the
/// axis's entry of the diagonal M̃_0). The pilot's box is sized by where
/// the error goes, tens of band widths out on `cart_pole`, so a fixed
/// grade would leave the band under-resolved at small θ or in a wider
/// box (docs/graded.md).
fn seen_grade(half: f64, band: f64, nodes: usize) -> f64 {
    let c = ((nodes - 1) / 2) as f64;
    let target = band * c / (2.0 * half);
    let max = super::options::MAX_GRADE;
    // α/sinh α falls from 1 (α → 0) to max/sinh(max): bisection between.
    if target >= 1.0 {
        return 0.0;
    }
    if max / max.sinh() >= target {
        return max;
    }
    let (mut lo, mut hi) = (0.0f64, max);
    for _ in 0..64 {
        let mid = 0.5 * (lo + hi);
        if mid / mid.sinh() > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// The grade of strip axis `i` on a piloted grid: the one that puts the
/// node halfway out (u = ½, at L/(2 cosh(α/2))) at the 99 % quantile q of
/// the pilot's |ξ_i|, α = 2 acosh(L/(2q)); half the nodes then hold 99 %
/// of the error and the others its tail (docs/graded.md). Uniform when L
/// is at most 2q.
fn strip_grade(sp: &super::pilot::Spread, i: usize, half: f64) -> f64 {
    let q = sp.quantiles[i][super::pilot::Q99];
    if q <= 0.0 {
        return 0.0;
    }
    (2.0 * (half / (2.0 * q)).max(1.0).acosh()).min(super::options::MAX_GRADE)
}

/// Condition number of a (whitened) stage weight from which its no-send
/// ellipsoid is treated as a strip (MODEL.md §5b): the box rule would size
/// a box more than 30 times longer than wide, its cells too coarse across
/// the short axis (at 10⁴ the optimum of M = diag(1, 1e-4) came out 1.8 %
/// above its bound; docs/singular.md).
pub const STRIP_CONDITION: f64 = 1e3;

/// Whether a (whitened) stage weight is definite enough for the box rule
/// of MODEL.md §7 (condition number below [`STRIP_CONDITION`]).
fn definite(m: &Matrix) -> bool {
    let n = m.nrows();
    match sym_eig("M_k", m) {
        Ok((vals, _)) => vals[0] > vals[n - 1].abs().max(f64::MIN_POSITIVE) / STRIP_CONDITION,
        Err(_) => false,
    }
}

/// The n-step window Σ_{j<n} (Ã^j)'MÃ^j of a weight M: the cost the next n
/// stages charge a state that is not sent. With (A, M) observable it is
/// definite although M̃ is not (MODEL.md §5b: a strip point leaves the
/// strip within n − 1 steps).
pub(super) fn window_weight(a_t: &Matrix, m: &Matrix) -> Matrix {
    let n = a_t.nrows();
    let mut w = Matrix::zeros(n, n);
    let mut a_j = Matrix::identity(n, n);
    for _ in 0..n {
        w += a_j.transpose() * m * &a_j;
        a_j = a_t * &a_j;
    }
    voi::linalg::symmetrize(&w)
}

/// The whitened covariance Σ̃_L = Σ_{j<L} Ã^j Ã^j' of an error not sent
/// for L steps, with L the first age at which its expected stage cost
/// tr(M̃ Σ̃_L) reaches θ (at most K).
fn reach_covariance(a_t: &Matrix, m: &Matrix, theta: f64, stages: usize) -> Matrix {
    let n = a_t.nrows();
    let mut sigma = Matrix::zeros(n, n);
    for _ in 0..stages.max(1) {
        sigma = a_t * &sigma * a_t.transpose() + Matrix::identity(n, n);
        if voi::linalg::trace_prod(m, &sigma) >= theta {
            break;
        }
    }
    voi::linalg::symmetrize(&sigma)
}

/// Validates ([`check`]) and builds the grids of one (problem, θ) by the
/// box rule alone (the boxes of singular stages are then refined by
/// [`crate::dp::prepare`]).
pub(super) fn prepare_plan(
    problem: &TriggerProblem,
    theta: f64,
    opts: &SolveOptions,
) -> Result<(Prepared, Plan)> {
    let plan = plan(problem, theta, opts, true)?;
    Ok((build(problem, &plan, opts)?, plan))
}

/// The largest box half-width, in noise standard deviations, that a grid
/// takes: beyond it the quadratic forms at its nodes (η'Mη, of order
/// half²) would come near overflow, and no grid resolves the noise.
pub const MAX_HALF: f64 = 1e150;

/// The grids of a plan (the cancel flag is looked at before each stage's
/// grid).
pub(super) fn build(
    problem: &TriggerProblem,
    plan: &Plan,
    opts: &SolveOptions,
) -> Result<Prepared> {
    let Plan {
        wh,
        a_t,
        m_t,
        distinct,
        halves,
        singular,
        e_t,
        tails,
        grades: grade,
        piloted,
    } = plan;
    let distinct = *distinct;
    let mut grids: Vec<Arc<StageGrid>> = Vec::with_capacity(problem.stages() + 1);
    for k in 0..problem.stages() {
        opts.check_cancel()?;
        let half = &halves[if distinct == 1 { 0 } else { k }];
        match grids.last() {
            Some(g) if &g.grid.half == half => grids.push(g.clone()),
            _ => grids.push(Arc::new(StageGrid::new(
                Grid::graded(opts.grid(), half.clone(), grade.clone()),
                wh,
            ))),
        }
    }
    grids.push(grids[problem.stages() - 1].clone());
    let mut stencil_of = Vec::with_capacity(problem.stages());
    let mut pairs = 0usize;
    for k in 0..problem.stages() {
        let same =
            k > 0 && Arc::ptr_eq(&grids[k], &grids[k - 1]) && Arc::ptr_eq(&grids[k + 1], &grids[k]);
        if !same {
            pairs += 1;
        }
        stencil_of.push(pairs - 1);
    }
    let e_tilde = to_row_major(e_t);
    let xi0_cov = if problem.eta0_is_zero() {
        None
    } else {
        Some(&wh.s_inv * problem.eta0_cov() * wh.s_inv.transpose())
    };
    Ok(Prepared {
        s_inv: to_row_major(&wh.s_inv),
        whitening: wh.clone(),
        a_tilde: to_row_major(a_t),
        m_tilde: m_t.iter().map(to_row_major).collect(),
        e_tilde,
        stages: problem.stages(),
        singular: (0..problem.stages())
            .map(|k| singular[if distinct == 1 { 0 } else { k }])
            .collect(),
        grids,
        xi0_cov,
        nodes: opts.grid(),
        margin: opts.margin(),
        loss: problem.loss(),
        tails: tails.clone(),
        stencil_of,
        stencils: (0..pairs).map(|_| std::sync::OnceLock::new()).collect(),
        unseen: None,
        piloted: *piloted,
    })
}

impl Prepared {
    /// The same problem on every box `scale` times as wide, with the nodes
    /// per axis of [`SolveOptions::with_larger_box`] (about the same
    /// spacing): the box-convergence check of a solve on these grids,
    /// without sizing the boxes again (`opts` is the larger options; the
    /// memory limit is checked).
    pub fn with_larger_box(&self, scale: f64, opts: &SolveOptions) -> Result<Prepared> {
        let d = self.dim();
        check_memory(memory_needed(d, opts.grid(), self.stages), opts)?;
        let mut grids: Vec<Arc<StageGrid>> = Vec::with_capacity(self.grids.len());
        for (k, g) in self.grids.iter().enumerate() {
            if k > 0 && Arc::ptr_eq(g, &self.grids[k - 1]) {
                let last = grids[k - 1].clone();
                grids.push(last);
                continue;
            }
            let half: Vec<f64> = g.grid.half.iter().map(|h| h * scale).collect();
            grids.push(Arc::new(StageGrid::new(
                Grid::graded(opts.grid(), half, g.grid.grade.clone()),
                &self.whitening,
            )));
        }
        Ok(Prepared {
            grids,
            nodes: opts.grid(),
            stencils: (0..self.stencils.len())
                .map(|_| std::sync::OnceLock::new())
                .collect(),
            ..self.clone()
        })
    }
    /// The stencil from the grid of stage k to that of k+1 (built once,
    /// its loop split as `par` says).
    pub fn stencil(&self, k: usize, par: Par) -> Arc<Stencil> {
        self.stencils[self.stencil_of[k]]
            .get_or_init(|| {
                Arc::new(Stencil::new(
                    par,
                    &self.grids[k].grid,
                    &self.grids[k + 1].grid,
                    &self.a_tilde,
                ))
            })
            .clone()
    }
    /// The step from stage k + 1 back to stage k, over the stencil `st`
    /// of [`Prepared::stencil`]`(k)`, its loops split as `par` says.
    pub(crate) fn step<'a>(
        &'a self,
        k: usize,
        st: &'a Stencil,
        par: Par,
    ) -> crate::bellman::Step<'a> {
        crate::bellman::Step {
            sg: self.grid(k),
            to: &self.grid(k + 1).grid,
            st,
            singular: self.singular[k],
            par,
        }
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

/// G_{k} at Ãξ for an off-grid ξ (the far value outside the box of k).
pub(super) fn interp_far(prep: &Prepared, k: usize, g: &[f64], far: f64, xi: &[f64]) -> f64 {
    let mut y = [0.0; MAX_DIM];
    let d = prep.dim();
    mat_vec(&prep.a_tilde, xi, &mut y[..d]);
    prep.grid(k).grid.interp(g, &y[..d]).unwrap_or(far)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The seen axis's grade puts the centre cell at half the band's
    /// half-width: (L/c)·α/sinh α = b/2; uniform when the uniform cell
    /// already is that fine; the largest grade when none is.
    #[test]
    fn the_seen_grade_resolves_the_band() {
        let (half, nodes) = (56.7, 21);
        for band in [0.5, 1.65, 4.0] {
            let a = seen_grade(half, band, nodes);
            let centre = half / 10.0 * a / a.sinh();
            assert!(
                (centre - band / 2.0).abs() < 1e-9 * band,
                "band {band}: α {a}, centre {centre}"
            );
        }
        assert_eq!(seen_grade(10.0, 3.0, 21), 0.0);
        assert_eq!(seen_grade(1e6, 1e-3, 21), super::super::options::MAX_GRADE);
    }
}
