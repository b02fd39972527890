//! The fitted VoI trigger (MODEL.md §10): fitted value iteration with a
//! saturating family whose Gaussian expectation is closed form, in any
//! dimension, and its greedy rule.
//!
//! ```text
//! V̂_k(y) = b_k − β_k exp(−½ y'Λ_k y),   Λ_k = L_kL_k' ⪰ 0,   V̂_K ≡ 0
//! Ê_{k+1}(y) = E V̂_{k+1}(y + w) = b − β d exp(−½ y'Λ̃ y)
//!     d = det(B)^{−1/2},  Λ̃ = Λ − ΛS B^{−1} S'Λ,  B = I + S'ΛS,  W = SS'
//! greedy: send iff η'M_kη + ρ̂_k(η) > θ,  ρ̂_k(η) = β d (1 − exp(−½ η'A'Λ̃Aη))
//! ```
//!
//! Why this family: V_k is even, equals η'M_kη + G_{k+1}(Aη) near 0 and
//! saturates at θ + G_{k+1}(0) outside the no-send set (§5); b − β e^{−q/2}
//! is quadratic at 0, saturates at b, and a singular Λ keeps it below the
//! cap along a strip, as V_k is on singular plants (§5b). A quadratic V̂
//! cannot saturate (its bound is 9–25 % low, §10). Its 2 + n(n+1)/2
//! parameters a stage (L lower triangular) serve any n.
//!
//! Fitting, backwards from the last stage: the Bellman targets
//! min(θ + Ê_{k+1}(0), y'M_ky + Ê_{k+1}(Ay)) on the states a policy visits
//! at stage k (first VoIP's, then — a second pass — the greedy rule's own),
//! fitted by damped Gauss–Newton (Levenberg–Marquardt) least squares,
//! warm-started from the stage after (or the first pass's same stage).

use crate::error::{Result, SolverError};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use voi::linalg::{mat_vec, psd_factor, quad_form, to_row_major};
use voi::montecarlo::trigger::NoiseSource;
use voi::policy::{Policy, PolicyKind, SensorView, Voip};
use voi::problem::TriggerProblem;

/// Settings of the fit.
#[derive(Debug, Clone, Copy)]
pub struct FitOptions {
    /// Sampled paths (each gives one state a stage).
    pub samples: usize,
    /// Backward passes: the first on VoIP's states, each further one on
    /// the greedy rule of the pass before.
    pub passes: usize,
    /// Seed of the sampled paths (other than the Monte Carlo's).
    pub seed: u64,
    /// Most Levenberg–Marquardt steps a stage.
    pub iterations: usize,
}

impl Default for FitOptions {
    fn default() -> FitOptions {
        FitOptions {
            samples: DEFAULT_SAMPLES,
            passes: 2,
            seed: FIT_SEED,
            iterations: 60,
        }
    }
}

/// Sampled paths of the default fit.
pub const DEFAULT_SAMPLES: usize = 4000;

/// The default fit's seed (its paths are not the Monte Carlo's).
pub const FIT_SEED: u64 = 0xF1_77ED;

/// A stage's fit stops when a step lowers its sum of squares by less than
/// this share (the rms then moves by less than half of it).
pub const STOP_GAIN: f64 = 1e-5;

/// What the fitted trigger is, in words (for records).
pub const WHAT: &str = "greedy rule of a fitted value function V_k(y) = b_k - beta_k exp(-y'L_k y/2) (fitted value iteration on sampled states, closed-form Gaussian expectation): send iff eta'M_k eta + rho_k(eta) > theta with rho_k the fitted E V_{k+1}(A eta) - E V_{k+1}(0) (MODEL.md section 10)";

/// One stage's fitted V̂_k(y) = b − β exp(−½ y'Λy).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageValue {
    pub b: f64,
    pub beta: f64,
    /// Λ, row-major n×n, positive semidefinite.
    pub lambda: Vec<f64>,
    /// Root mean square of the fit's residuals on the stage's states.
    pub rms: f64,
}

/// Ê_{k+1} of a stage: b − amp·exp(−½ y'Λ̃y), and H = A'Λ̃A.
#[derive(Debug, Clone)]
struct Expectation {
    b: f64,
    amp: f64,
    lambda_tilde: Vec<f64>,
    h: Vec<f64>,
}

/// Fitted value functions V̂_0..V̂_{K−1} of one problem at one θ.
#[derive(Debug, Clone)]
pub struct FittedValues {
    n: usize,
    theta: f64,
    values: Vec<StageValue>,
    /// Ê_{k+1} for k = 0..K−1 (zero at k = K−1).
    next: Vec<Expectation>,
    m: Vec<Vec<f64>>,
    /// Lower-triangular factors of Λ_k (the fit's parameters).
    factors: Vec<Vec<f64>>,
}

impl FittedValues {
    /// State dimension n.
    pub fn n(&self) -> usize {
        self.n
    }
    /// The price θ the values were fitted at.
    pub fn theta(&self) -> f64 {
        self.theta
    }
    /// Number of stages K.
    pub fn stages(&self) -> usize {
        self.values.len()
    }
    /// The fitted V̂_k of each stage.
    pub fn values(&self) -> &[StageValue] {
        &self.values
    }
    /// V̂_k(y) for k = 0..=K (V̂_K ≡ 0).
    pub fn value(&self, k: usize, y: &[f64]) -> f64 {
        match self.values.get(k) {
            None => 0.0,
            Some(v) => v.b - v.beta * (-0.5 * quad_form(&v.lambda, y)).exp(),
        }
    }
    /// Ê_{k+1}(0), the fitted expected value after a send at stage k.
    pub fn e0(&self, k: usize) -> f64 {
        let e = &self.next[k];
        e.b - e.amp
    }
    /// ρ̂_k(η) = Ê_{k+1}(Aη) − Ê_{k+1}(0).
    pub fn rho(&self, k: usize, eta: &[f64]) -> f64 {
        let e = &self.next[k];
        if e.amp == 0.0 {
            return 0.0;
        }
        e.amp * (-(-0.5 * quad_form(&e.h, eta)).exp_m1())
    }
    /// Ê_{k+1}(y) at a y given directly (y = Aη for the no-send branch).
    pub fn expect_next(&self, k: usize, y: &[f64]) -> f64 {
        let e = &self.next[k];
        if e.amp == 0.0 {
            return e.b;
        }
        e.b - e.amp * (-0.5 * quad_form(&e.lambda_tilde, y)).exp()
    }
    /// The greedy VoI: η'M_kη + ρ̂_k(η) − θ.
    pub fn voi(&self, k: usize, eta: &[f64]) -> f64 {
        quad_form(&self.m[k], eta) + self.rho(k, eta) - self.theta
    }
    /// The greedy rule as a policy.
    pub fn policy(self: &std::sync::Arc<Self>) -> Fitted {
        Fitted {
            values: self.clone(),
        }
    }
    /// The parameters as arrays, for `.npy`: b (K), β (K), Λ (K×n×n).
    pub fn arrays(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let b = self.values.iter().map(|v| v.b).collect();
        let beta = self.values.iter().map(|v| v.beta).collect();
        let lambda = self.values.iter().flat_map(|v| v.lambda.clone()).collect();
        (b, beta, lambda)
    }
}

/// The fitted VoI trigger: the greedy rule of [`FittedValues`].
#[derive(Debug, Clone)]
pub struct Fitted {
    pub values: std::sync::Arc<FittedValues>,
}

impl Policy for Fitted {
    fn name(&self) -> String {
        "voi_fitted".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::StateFeedback
    }
    fn value(&self, v: &SensorView) -> f64 {
        if v.k >= self.values.stages() {
            return -1.0;
        }
        self.values.voi(v.k, v.eta)
    }
}

/// Fits V̂ to `problem` at price θ > 0 on its lossless channel.
pub fn fit(
    problem: &TriggerProblem,
    theta: f64,
    opts: &FitOptions,
    cancel: &AtomicBool,
) -> Result<FittedValues> {
    if problem.loss() > 0.0 {
        return Err(SolverError::Core(voi::Error::param(
            "loss",
            problem.loss(),
            "the fitted trigger and its bound are built for the lossless channel",
        )));
    }
    if !(theta.is_finite() && theta > 0.0) {
        return Err(SolverError::Core(voi::Error::param(
            "theta",
            theta,
            "the fitted trigger needs a positive, finite price",
        )));
    }
    if opts.samples < 100 {
        return Err(SolverError::Core(voi::Error::param(
            "samples",
            opts.samples,
            "fit on at least 100 sampled paths",
        )));
    }
    let n = problem.n();
    let stages = problem.stages();
    let a = to_row_major(problem.a());
    let m: Vec<Vec<f64>> = (0..stages).map(|k| to_row_major(problem.m(k))).collect();
    let s_w = psd_factor("W", problem.w())?;
    let s_w = to_row_major(&s_w);
    let source = NoiseSource::new(problem)?;
    let voip = Voip::new(problem, theta)?;
    let mut fitted: Option<std::sync::Arc<FittedValues>> = None;
    for _pass in 0..opts.passes.max(1) {
        if cancel.load(Ordering::Relaxed) {
            return Err(SolverError::Interrupted);
        }
        let states = match &fitted {
            None => visited_states(&source, &voip, n, stages, &a, opts),
            Some(f) => visited_states(&source, &f.policy(), n, stages, &a, opts),
        };
        let mut values = FittedValues {
            n,
            theta,
            values: vec![
                StageValue {
                    b: 0.0,
                    beta: 0.0,
                    lambda: vec![0.0; n * n],
                    rms: 0.0,
                };
                stages
            ],
            next: vec![
                Expectation {
                    b: 0.0,
                    amp: 0.0,
                    lambda_tilde: vec![0.0; n * n],
                    h: vec![0.0; n * n],
                };
                stages
            ],
            m: m.clone(),
            factors: vec![vec![0.0; n * n]; stages],
        };
        for k in (0..stages).rev() {
            if cancel.load(Ordering::Relaxed) {
                return Err(SolverError::Interrupted);
            }
            let ys = &states[k];
            let cap = theta + values.e0(k);
            let targets: Vec<f64> = ys
                .par_chunks(n)
                .map(|y| {
                    let mut ay = vec![0.0; n];
                    mat_vec(&a, y, &mut ay);
                    cap.min(quad_form(&m[k], y) + values.expect_next(k, &ay))
                })
                .collect();
            // The starting point: this stage of the pass before, else the
            // stage after, else V ≈ min(θ, y'My) at the last stage.
            let start = match &fitted {
                Some(f) => Params::of(f, k),
                None if k + 1 < stages => Params::of(&values, k + 1),
                None => Params::last_stage(theta, problem.m(k)),
            };
            // And a fresh start, shaped by M_k as at the last stage but
            // saturating at this stage's cap; the better fit is kept.
            let low = targets.iter().copied().fold(f64::INFINITY, f64::min);
            let fresh = Params {
                b: cap,
                beta: (cap - low).max(1e-3 * theta),
                ..Params::last_stage(theta, problem.m(k))
            };
            // (Only when the warm start fits clearly worse than the stage
            // after did: a fresh fit costs several warm ones.)
            let warm = levenberg_marquardt(ys, &targets, n, start, opts.iterations);
            let after = values.values.get(k + 1).map_or(0.0, |v| v.rms);
            let (p, rms) = if warm.1 > 1.5 * after + 0.02 * theta {
                let other = levenberg_marquardt(ys, &targets, n, fresh, opts.iterations);
                if other.1 < warm.1 {
                    other
                } else {
                    warm
                }
            } else {
                warm
            };
            values.factors[k] = p.l.clone();
            values.values[k] = StageValue {
                b: p.b,
                beta: p.beta,
                lambda: lower_gram(&p.l, n),
                rms,
            };
            if k > 0 {
                values.next[k - 1] = expectation(&values.values[k], &s_w, &a, n)?;
            }
        }
        fitted = Some(std::sync::Arc::new(values));
    }
    let last = fitted.expect("at least one pass");
    Ok(std::sync::Arc::try_unwrap(last).unwrap_or_else(|a| (*a).clone()))
}

/// The states η_k a policy visits at each stage k, on `opts.samples`
/// paths of the fit's seed: `states[k]` is samples·n.
fn visited_states(
    source: &NoiseSource,
    policy: &dyn Policy,
    n: usize,
    stages: usize,
    a: &[f64],
    opts: &FitOptions,
) -> Vec<Vec<f64>> {
    let paths: Vec<Vec<f64>> = (0..opts.samples)
        .into_par_iter()
        .map(|i| {
            let mut noise = vec![0.0; stages * n];
            let mut lost = vec![false; stages];
            let mut z = vec![0.0; n];
            source.draw(opts.seed, i, &mut noise, &mut lost, &mut z);
            let mut out = vec![0.0; stages * n];
            let mut eta = noise[..n].to_vec();
            let mut next = vec![0.0; n];
            let mut restart: Option<usize> = None;
            for k in 0..stages {
                out[k * n..(k + 1) * n].copy_from_slice(&eta);
                let send = policy.decide(&SensorView {
                    k,
                    eta: &eta,
                    since_send: restart.map(|s| k - s),
                });
                if k + 1 == stages {
                    break;
                }
                let w = &noise[(k + 1) * n..(k + 2) * n];
                if send {
                    restart = Some(k);
                    eta.copy_from_slice(w);
                } else {
                    mat_vec(a, &eta, &mut next);
                    for (x, (y, wi)) in eta.iter_mut().zip(next.iter().zip(w)) {
                        *x = y + wi;
                    }
                }
            }
            out
        })
        .collect();
    (0..stages)
        .map(|k| {
            paths
                .iter()
                .flat_map(|p| p[k * n..(k + 1) * n].iter().copied())
                .collect()
        })
        .collect()
}

/// Ê of a fitted stage value: b − βd exp(−½ y'Λ̃y), H = A'Λ̃A.
fn expectation(v: &StageValue, s_w: &[f64], a: &[f64], n: usize) -> Result<Expectation> {
    // B = I + S'ΛS, ΛS, then Λ̃ = Λ − (ΛS) B⁻¹ (ΛS)'.
    let lam = &v.lambda;
    let mut ls = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            ls[i * n + j] = (0..n).map(|r| lam[i * n + r] * s_w[r * n + j]).sum();
        }
    }
    let mut bm = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            bm[i * n + j] =
                (0..n).map(|r| s_w[r * n + i] * ls[r * n + j]).sum::<f64>() + f64::from(i == j);
        }
    }
    let chol = cholesky(&bm, n).ok_or_else(|| {
        SolverError::Core(voi::Error::param(
            "fitted value",
            v.beta,
            "its expectation's matrix I + S'ΛS is not positive definite",
        ))
    })?;
    let log_det: f64 = (0..n).map(|i| chol[i * n + i].ln()).sum::<f64>() * 2.0;
    // X = B⁻¹ (ΛS)': solve per column of (ΛS)' = row of ΛS.
    let mut lt = lam.clone();
    for i in 0..n {
        let xi = cholesky_solve(&chol, n, &ls[i * n..(i + 1) * n]);
        for j in 0..n {
            let dot: f64 = (0..n).map(|r| ls[j * n + r] * xi[r]).sum();
            lt[i * n + j] -= dot;
        }
    }
    // Symmetrise (rounding).
    for i in 0..n {
        for j in 0..i {
            let s = 0.5 * (lt[i * n + j] + lt[j * n + i]);
            lt[i * n + j] = s;
            lt[j * n + i] = s;
        }
    }
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for r in 0..n {
                for c in 0..n {
                    s += a[r * n + i] * lt[r * n + c] * a[c * n + j];
                }
            }
            h[i * n + j] = s;
        }
    }
    Ok(Expectation {
        b: v.b,
        amp: v.beta * (-0.5 * log_det).exp(),
        lambda_tilde: lt,
        h,
    })
}

/// The fit's parameters: b, β and the lower-triangular L (row-major n×n).
#[derive(Debug, Clone)]
struct Params {
    b: f64,
    beta: f64,
    l: Vec<f64>,
}

impl Params {
    fn of(v: &FittedValues, k: usize) -> Params {
        Params {
            b: v.values[k].b,
            beta: v.values[k].beta,
            l: v.factors[k].clone(),
        }
    }
    /// V ≈ min(θ, y'My) near 0: b = β = θ, Λ = 2M/θ (a small ridge keeps
    /// the factor triangular where M is singular).
    fn last_stage(theta: f64, m: &voi::linalg::Matrix) -> Params {
        let n = m.nrows();
        let mut lam = to_row_major(m);
        let scale = (0..n)
            .map(|i| lam[i * n + i])
            .fold(0.0, f64::max)
            .max(1e-300);
        for (i, x) in lam.iter_mut().enumerate() {
            *x *= 2.0 / theta;
            if i % (n + 1) == 0 {
                *x += 1e-6 * 2.0 * scale / theta;
            }
        }
        let l = cholesky(&lam, n).expect("a ridged PSD matrix has a Cholesky factor");
        Params {
            b: theta,
            beta: theta,
            l,
        }
    }
    fn len(n: usize) -> usize {
        2 + n * (n + 1) / 2
    }
    fn to_vec(&self, n: usize) -> Vec<f64> {
        let mut v = vec![self.b, self.beta];
        for i in 0..n {
            v.extend_from_slice(&self.l[i * n..i * n + i + 1]);
        }
        v
    }
    fn from_vec(v: &[f64], n: usize) -> Params {
        let mut l = vec![0.0; n * n];
        let mut idx = 2;
        for i in 0..n {
            for j in 0..=i {
                l[i * n + j] = v[idx];
                idx += 1;
            }
        }
        Params {
            b: v[0],
            beta: v[1],
            l,
        }
    }
}

/// Λ = LL' of a row-major lower-triangular L.
fn lower_gram(l: &[f64], n: usize) -> Vec<f64> {
    let mut g = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..=j).map(|r| l[i * n + r] * l[j * n + r]).sum();
            g[i * n + j] = s;
            g[j * n + i] = s;
        }
    }
    g
}

/// Model value and its gradient in the parameters at y.
fn model_and_gradient(p: &Params, y: &[f64], n: usize, grad: &mut [f64], u: &mut [f64]) -> f64 {
    // u = L'y.
    for (j, uj) in u.iter_mut().enumerate() {
        *uj = (j..n).map(|i| p.l[i * n + j] * y[i]).sum();
    }
    let q: f64 = u.iter().map(|x| x * x).sum();
    let e = (-0.5 * q).exp();
    grad[0] = 1.0;
    grad[1] = -e;
    let mut idx = 2;
    for i in 0..n {
        for j in 0..=i {
            // ∂(−β e^{−q/2})/∂L_ij = β e · y_i u_j.
            grad[idx] = p.beta * e * y[i] * u[j];
            idx += 1;
        }
    }
    p.b - p.beta * e
}

/// States per block of the fit's sums: blocks are summed in parallel and
/// their partial sums added in block order, so the fit is the same to the
/// bit on any number of threads.
const BLOCK: usize = 256;

/// Sum of squared residuals of `p` on the states.
fn sse(p: &Params, ys: &[f64], t: &[f64], n: usize) -> f64 {
    let parts: Vec<f64> = ys
        .par_chunks(BLOCK * n)
        .zip(t.par_chunks(BLOCK))
        .map(|(yb, tb)| {
            let (mut g, mut u) = (vec![0.0; Params::len(n)], vec![0.0; n]);
            yb.chunks(n)
                .zip(tb)
                .map(|(y, &ti)| {
                    let r = model_and_gradient(p, y, n, &mut g, &mut u) - ti;
                    r * r
                })
                .sum::<f64>()
        })
        .collect();
    parts.iter().sum()
}

/// Damped Gauss–Newton from `start`; returns the parameters and the rms
/// residual.
fn levenberg_marquardt(
    ys: &[f64],
    t: &[f64],
    n: usize,
    start: Params,
    iterations: usize,
) -> (Params, f64) {
    let np = Params::len(n);
    let count = t.len();
    let mut p = start;
    let mut cost = sse(&p, ys, t, n);
    let mut mu = 1e-3;
    for _ in 0..iterations {
        // Normal equations J'J δ = −J'r, accumulated over the states.
        let parts: Vec<(Vec<f64>, Vec<f64>)> = ys
            .par_chunks(BLOCK * n)
            .zip(t.par_chunks(BLOCK))
            .map(|(yb, tb)| {
                let (mut a, mut b) = (vec![0.0; np * np], vec![0.0; np]);
                let (mut g, mut u) = (vec![0.0; np], vec![0.0; n]);
                for (y, &ti) in yb.chunks(n).zip(tb) {
                    let r = model_and_gradient(&p, y, n, &mut g, &mut u) - ti;
                    for i in 0..np {
                        let gi = g[i];
                        if gi == 0.0 {
                            continue;
                        }
                        b[i] += gi * r;
                        let row = &mut a[i * np..i * np + i + 1];
                        for (x, gj) in row.iter_mut().zip(&g[..=i]) {
                            *x += gi * gj;
                        }
                    }
                }
                (a, b)
            })
            .collect();
        let (mut jtj, mut jtr) = (vec![0.0; np * np], vec![0.0; np]);
        for (a, b) in &parts {
            jtj.iter_mut().zip(a).for_each(|(p, q)| *p += q);
            jtr.iter_mut().zip(b).for_each(|(p, q)| *p += q);
        }
        let mut full = jtj.clone();
        for i in 0..np {
            for j in 0..i {
                full[j * np + i] = full[i * np + j];
            }
        }
        let v0 = p.to_vec(n);
        let mut improved = false;
        for _ in 0..12 {
            let mut damped = full.clone();
            for i in 0..np {
                damped[i * np + i] += mu * full[i * np + i].max(1e-12 * (1.0 + full[0]));
            }
            let step = match cholesky(&damped, np) {
                Some(c) => cholesky_solve(&c, np, &jtr),
                None => {
                    mu *= 10.0;
                    continue;
                }
            };
            let trial: Vec<f64> = v0.iter().zip(&step).map(|(v, s)| v - s).collect();
            // A trust region on the shape: L may at most double or halve
            // its size a step (a step that blows Λ up makes V̂ a spike the
            // gradient cannot leave).
            let size = |v: &[f64]| v[2..].iter().map(|x| x * x).sum::<f64>().sqrt();
            let (s0, s1) = (size(&v0), size(&trial));
            if s1 > 2.0 * s0 || s1 < 0.5 * s0 {
                mu *= 10.0;
                continue;
            }
            let q = Params::from_vec(&trial, n);
            let c = sse(&q, ys, t, n);
            if c.is_finite() && c < cost {
                let gain = (cost - c) / cost.max(1e-300);
                p = q;
                cost = c;
                mu = (mu * 0.3).max(1e-12);
                improved = gain > STOP_GAIN;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    // Λ's sign is L's: β ≥ 0 keeps V̂ below its cap; a fit that turned β
    // negative is kept (the data asked for it) but is reported by its rms.
    (p, (cost / count as f64).sqrt())
}

/// Lower Cholesky factor of a row-major SPD matrix, or `None`.
fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i * n + j] - (0..j).map(|r| l[i * n + r] * l[j * n + r]).sum::<f64>();
            if i == j {
                if s.is_nan() || s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// Solves LL'x = b.
fn cholesky_solve(l: &[f64], n: usize, b: &[f64]) -> Vec<f64> {
    let mut y = b.to_vec();
    for i in 0..n {
        let s: f64 = (0..i).map(|r| l[i * n + r] * y[r]).sum();
        y[i] = (y[i] - s) / l[i * n + i];
    }
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|r| l[r * n + i] * y[r]).sum();
        y[i] = (y[i] - s) / l[i * n + i];
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form expectation against a Monte Carlo of V̂(y + w).
    #[test]
    fn the_expectation_is_the_gaussian_integral() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let n = 2;
        let v = StageValue {
            b: 2.0,
            beta: 1.5,
            lambda: vec![1.2, 0.3, 0.3, 0.4],
            rms: 0.0,
        };
        // W = SS' singular (rank 1) and a general A.
        let s_w = vec![0.8, 0.0, 0.5, 0.0];
        let a = vec![1.1, 0.2, -0.3, 0.9];
        let e = expectation(&v, &s_w, &a, n).unwrap();
        let eta = [0.7, -0.4];
        let mut y = [0.0; 2];
        mat_vec(&a, &eta, &mut y);
        let exact = e.b - e.amp * (-0.5 * quad_form(&e.h, &eta)).exp();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let trials = 400_000;
        let mut xs = Vec::with_capacity(trials);
        for _ in 0..trials {
            let z: f64 = StandardNormal.sample(&mut rng);
            let p = [y[0] + s_w[0] * z, y[1] + s_w[2] * z];
            xs.push(v.b - v.beta * (-0.5 * quad_form(&v.lambda, &p)).exp());
        }
        let est = voi::montecarlo::Estimate::of(&xs);
        assert!(
            (est.mean - exact).abs() < 4.0 * est.se,
            "closed form {exact}, Monte Carlo {} ± {}",
            est.mean,
            est.se
        );
    }

    /// Gauss–Newton recovers parameters that generated noiseless data.
    #[test]
    fn the_fit_recovers_a_member_of_the_family() {
        let n = 2;
        let truth = Params {
            b: 3.0,
            beta: 2.0,
            l: vec![1.5, 0.0, -0.4, 0.7],
        };
        let mut ys = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                ys.push(-3.0 + 6.0 * i as f64 / 39.0);
                ys.push(-3.0 + 6.0 * j as f64 / 39.0);
            }
        }
        let (mut g, mut u) = (vec![0.0; Params::len(n)], vec![0.0; n]);
        let t: Vec<f64> = ys
            .chunks(n)
            .map(|y| model_and_gradient(&truth, y, n, &mut g, &mut u))
            .collect();
        let start = Params {
            b: 2.0,
            beta: 1.0,
            l: vec![1.0, 0.0, 0.0, 1.0],
        };
        let (p, rms) = levenberg_marquardt(&ys, &t, n, start, 200);
        assert!(rms < 1e-8, "rms {rms}");
        let (got, want) = (lower_gram(&p.l, n), lower_gram(&truth.l, n));
        for (x, y) in got.iter().zip(&want) {
            assert!((x - y).abs() < 1e-6, "{got:?} against {want:?}");
        }
        assert!((p.b - truth.b).abs() < 1e-8 && (p.beta - truth.beta).abs() < 1e-8);
    }
}
