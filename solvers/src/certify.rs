//! Certified bounds (MODEL.md §10): the information-relaxation lower bound
//! on the optimal cost with a value-function approximation as penalty, and
//! the certified interval of every implementable policy, in any dimension.
//!
//! ```text
//! z_k = V̂_{k+1}(η_{k+1}) − Ê_{k+1}((1 − s_k)Aη_k)          (E z_k = 0 under any
//!                                                        non-anticipative policy)
//! V*_0 ≥ E[ min over s ∈ {0,1}^K of Σ_k (c_k(η_k, s_k) − z_k) ]  (Brown, Smith, Sun 2010)
//! ```
//!
//! The inner minimum sees the whole noise path; given the path, η_k is
//! fixed by the time of the last send, so it is a DP over (k, last send)
//! with O(K²) states a path (`path_bound`). With V̂ = V* every path gives
//! V*_0 exactly (the sum telescopes along optimal decisions and exceeds it
//! along others), so the variance collapses as V̂ approaches V*.
//!
//! [`certify`] fits V̂ ([`crate::fitted`]), takes its greedy rule, tunes
//! the proxy by paired Monte Carlo, and values every implementable policy
//! on the same trials as the bound (common random numbers: the paired
//! differences carry the gaps' standard errors); schedule-only policies
//! (AoI, best period, age-optimal) are valued exactly.

use crate::compare::{best_period, PolicyId, Target};
use crate::error::{Result, SolverError};
use crate::fitted::{self, FitOptions, FittedValues};
use crate::{age, tuned};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use voi::linalg::{mat_vec, quad_form, to_row_major};
use voi::montecarlo::trigger::{run as trigger_run, NoiseSource};
use voi::montecarlo::{Entry, Estimate, McConfig};
use voi::policy::{Aoi, Policy, Voip};
use voi::problem::TriggerProblem;

/// A value-function approximation the bound takes as its penalty.
pub trait Penalty: Sync {
    /// V̂_k(y) for k = 1..=K (0 at k = K).
    fn value(&self, k: usize, y: &[f64]) -> f64;
    /// ρ̂_k(η) = Ê_{k+1}(Aη) − Ê_{k+1}(0).
    fn rho(&self, k: usize, eta: &[f64]) -> f64;
    /// Ê_{k+1}(0).
    fn e0(&self, k: usize) -> f64;
}

impl Penalty for FittedValues {
    fn value(&self, k: usize, y: &[f64]) -> f64 {
        FittedValues::value(self, k, y)
    }
    fn rho(&self, k: usize, eta: &[f64]) -> f64 {
        FittedValues::rho(self, k, eta)
    }
    fn e0(&self, k: usize) -> f64 {
        FittedValues::e0(self, k)
    }
}

/// The grid's own V as a penalty (V_k = θ + G_{k+1}(0) + min(0, VoI_k),
/// Ê_{k+1} = the grid's G_{k+1}): the check that the bound is exact where
/// V̂ is the optimum's value.
pub struct GridPenalty<'a> {
    pub solution: &'a crate::Solution,
    m: Vec<Vec<f64>>,
}

impl<'a> GridPenalty<'a> {
    /// The penalty of a solve of `problem`.
    pub fn new(problem: &TriggerProblem, solution: &'a crate::Solution) -> GridPenalty<'a> {
        GridPenalty {
            solution,
            m: (0..problem.stages())
                .map(|k| to_row_major(problem.m(k)))
                .collect(),
        }
    }
}

impl Penalty for GridPenalty<'_> {
    fn value(&self, k: usize, y: &[f64]) -> f64 {
        let s = self.solution;
        if k >= s.stages() {
            return 0.0;
        }
        s.theta + s.g_at_zero(k + 1) + s.voi(k, y).min(0.0)
    }
    fn rho(&self, k: usize, eta: &[f64]) -> f64 {
        let s = self.solution;
        s.voi(k, eta) + s.theta - quad_form(&self.m[k], eta)
    }
    fn e0(&self, k: usize) -> f64 {
        self.solution.g_at_zero(k + 1)
    }
}

/// Scratch of [`path_bound`].
struct PathWork {
    noise: Vec<f64>,
    lost: Vec<bool>,
    z: Vec<f64>,
    /// η_k of each class (0: never sent; c ≥ 1: last sent at c − 1).
    etas: Vec<f64>,
    next: Vec<f64>,
    /// No-send cost of each (k, class), triangular: offset k(k+1)/2.
    nosend: Vec<f64>,
    send: Vec<f64>,
    j: Vec<f64>,
}

impl PathWork {
    fn new(n: usize, stages: usize) -> PathWork {
        PathWork {
            noise: vec![0.0; stages * n],
            lost: vec![false; stages],
            z: vec![0.0; n],
            etas: vec![0.0; (stages + 1) * n],
            next: vec![0.0; n],
            nosend: vec![0.0; stages * (stages + 1) / 2],
            send: vec![0.0; stages],
            j: vec![0.0; stages + 1],
        }
    }
}

/// The inner (clairvoyant) minimum of one path whose draws are in
/// `ws.noise`: min over s of Σ_k (c_k − z_k), a DP over the last send.
fn path_bound(
    penalty: &dyn Penalty,
    a: &[f64],
    m: &[Vec<f64>],
    theta: f64,
    n: usize,
    stages: usize,
    ws: &mut PathWork,
) -> f64 {
    ws.etas[..n].copy_from_slice(&ws.noise[..n]);
    let mut constant = 0.0;
    for k in 0..stages {
        let last = k + 1 == stages;
        let base = k * (k + 1) / 2;
        if last {
            ws.send[k] = theta;
            for c in 0..=k {
                ws.nosend[base + c] = quad_form(&m[k], &ws.etas[c * n..(c + 1) * n]);
            }
            break;
        }
        let w = &ws.noise[(k + 1) * n..(k + 2) * n];
        ws.send[k] = theta - penalty.value(k + 1, w);
        constant += penalty.e0(k);
        for c in 0..=k {
            let eta = &mut ws.etas[c * n..(c + 1) * n];
            let q = quad_form(&m[k], eta);
            let rho = penalty.rho(k, eta);
            mat_vec(a, eta, &mut ws.next);
            for (x, (y, wi)) in eta.iter_mut().zip(ws.next.iter().zip(w)) {
                *x = y + wi;
            }
            ws.nosend[base + c] = q + rho - penalty.value(k + 1, eta);
        }
        ws.etas[(k + 1) * n..(k + 2) * n].copy_from_slice(w);
    }
    // Backward over the classes: J_k(c) = min(send + J_{k+1}(k+1),
    // no-send + J_{k+1}(c)); class k + 1 is not among 0..=k, so in place.
    ws.j.iter_mut().for_each(|x| *x = 0.0);
    for k in (0..stages).rev() {
        let base = k * (k + 1) / 2;
        let sent = ws.send[k] + ws.j[k + 1];
        for c in 0..=k {
            ws.j[c] = sent.min(ws.nosend[base + c] + ws.j[c]);
        }
    }
    ws.j[0] + constant
}

/// The per-trial inner minima (triggering-problem totals) of trials
/// 0..cfg.trials of `cfg.seed`: the same draws as
/// [`voi::montecarlo::trigger::run`]'s trials.
pub fn lower_bound_trials(
    problem: &TriggerProblem,
    theta: f64,
    penalty: &dyn Penalty,
    cfg: &McConfig,
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    if problem.loss() > 0.0 {
        return Err(SolverError::Core(voi::Error::param(
            "loss",
            problem.loss(),
            "the information-relaxation bound is built for the lossless channel",
        )));
    }
    if cfg.trials < 2 {
        return Err(SolverError::Core(voi::Error::param(
            "trials",
            cfg.trials,
            "the bound needs at least 2 trials for its standard error",
        )));
    }
    let n = problem.n();
    let stages = problem.stages();
    let a = to_row_major(problem.a());
    let m: Vec<Vec<f64>> = (0..stages).map(|k| to_row_major(problem.m(k))).collect();
    let source = NoiseSource::new(problem)?;
    (0..cfg.trials)
        .into_par_iter()
        .map_init(
            || PathWork::new(n, stages),
            |ws, trial| {
                if cancel.load(Ordering::Relaxed) {
                    return Err(SolverError::Interrupted);
                }
                source.draw(cfg.seed, trial, &mut ws.noise, &mut ws.lost, &mut ws.z);
                Ok(path_bound(penalty, &a, &m, theta, n, stages, ws))
            },
        )
        .collect()
}

/// Settings of [`certify`].
#[derive(Debug, Clone, Copy)]
pub struct CertifyOptions {
    /// Monte Carlo trials of the bound and of the state-feedback policies.
    pub trials: usize,
    pub seed: u64,
    pub fit: FitOptions,
    /// Periods searched for the best period.
    pub max_period: usize,
    /// Trials of each probe of the tuned proxy's search (its own seed).
    pub tune_trials: usize,
    /// Refuse a run whose trials are estimated to take longer than this
    /// many seconds (by a pilot of [`pilot_trials`] of them, after the
    /// fit); infinite: no limit.
    pub max_seconds: f64,
    /// Told the pilot's estimate, in words, when it is over a minute
    /// (before the run starts).
    pub say: Option<fn(&str)>,
}

impl Default for CertifyOptions {
    fn default() -> CertifyOptions {
        CertifyOptions {
            trials: 4000,
            seed: 29,
            fit: FitOptions::default(),
            max_period: crate::DEFAULT_MAX_PERIOD,
            tune_trials: crate::tuned::TUNE_TRIALS,
            max_seconds: f64::INFINITY,
            say: None,
        }
    }
}

/// The trials of the pilot that times a run's bound and policies: 1 % of
/// them (so it costs at most that), at least 20 and at most 2000; runs of
/// fewer than 2000 trials are not timed.
pub fn pilot_trials(trials: usize) -> Option<usize> {
    (trials >= 2000).then(|| (trials / 100).clamp(20, 2000))
}

/// Bytes a trial of a [`certify`] run keeps: its inner minimum, and each
/// of its three Monte Carlo policies' cost, sends and mse with their
/// paired difference.
pub const BYTES_PER_TRIAL: u64 = 8 + 3 * (3 * 8 + 8);

/// One implementable policy's cost and its gap against the bound, in the
/// target's reported units (Ψ per step of a plant, per stage otherwise).
#[derive(Debug, Clone, serde::Serialize)]
pub struct CertifiedPolicy {
    pub name: String,
    pub label: String,
    pub cost: f64,
    /// 0 for a policy valued exactly (the schedule-only ones).
    pub cost_se: f64,
    /// `monte_carlo` (on the bound's trials) or `exact`.
    pub method: &'static str,
    /// Sends per step (per stage of an abstract problem).
    pub rate: f64,
    /// The mean squared estimation error per step (MODEL.md §2).
    pub mse: f64,
    /// cost − bound, with the standard error of the paired differences.
    pub gap: f64,
    pub gap_se: f64,
    /// gap / bound.
    pub gap_relative: f64,
    /// The tuned proxy's θ′; a period's p.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<usize>,
}

/// The certified interval at one θ.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Certified {
    pub theta: f64,
    pub lower_bound: f64,
    pub lower_bound_se: f64,
    pub policies: Vec<CertifiedPolicy>,
    /// The policy of least cost, and its gap: the certified interval is
    /// [lower_bound, cost of best].
    pub best: String,
    pub width_relative: f64,
    pub width_relative_se: f64,
    /// `certified` when the best policy's gap over the bound exceeds
    /// [`RESOLVED_SE`] of its standard errors (the interval [bound, best]
    /// is resolved at this trial count), else `unresolved`: the upper end
    /// lies below the bound or within its noise of it, and only the
    /// confidence interval ([`Certified::confidence`]) is a statement.
    pub interval: &'static str,
    /// The 95 % confidence interval on the optimum, [bound − 1.96 se,
    /// best + 1.96 se] (each end its own estimate's se; 0 for an exact
    /// upper end): what holds at any trial count.
    pub confidence: [f64; 2],
    /// Largest rms residual of the fit over its stages, over θ.
    pub fit_rms_over_theta: f64,
    pub trials: usize,
    pub seed: u64,
    pub seconds: f64,
    #[serde(skip)]
    pub values: Option<Arc<FittedValues>>,
}

/// The standard errors by which the best policy's estimated gap over the
/// bound must exceed zero for the interval to be reported as certified.
pub const RESOLVED_SE: f64 = 2.0;

/// The rule of [`certify`]'s θ: [`voi::policy::check_theta`] and θ > 0
/// (at θ = 0 the optimum sends at every stage, exactly: there is nothing
/// to bracket, and the fit's residuals are measured relative to θ).
pub fn check_theta(theta: f64) -> Result<()> {
    voi::policy::check_theta(theta)?;
    if theta == 0.0 {
        return Err(voi::Error::param(
            "theta",
            theta,
            "certify needs a positive price (at θ = 0 the optimum sends at every stage: nothing to bracket)",
        )
        .into());
    }
    Ok(())
}

/// Bytes a [`certify`] run keeps at once (about): the fit's sampled
/// paths (one state a stage each, and a copy by stage), its per-stage
/// parameters, per worker thread the bound's triangular table of
/// K(K+1)/2 no-send costs with its path of K states, and every trial's
/// results ([`BYTES_PER_TRIAL`]).
pub fn memory_needed(problem: &TriggerProblem, opts: &CertifyOptions) -> u64 {
    let (n, k) = (problem.n() as u64, problem.stages() as u64);
    let paths = 2u64
        .saturating_mul(opts.fit.samples as u64)
        .saturating_mul(k)
        .saturating_mul(n * 8);
    let params = k.saturating_mul(5 * voi::memory::matrix_bytes(n as usize, n as usize) + 256);
    let per_thread = k
        .saturating_mul(k.saturating_add(1))
        .saturating_mul(4)
        .saturating_add(k.saturating_mul(3 * n * 8 + 24));
    let threads = rayon::current_num_threads() as u64;
    let trials = (opts.trials as u64).saturating_mul(BYTES_PER_TRIAL);
    paths
        .saturating_add(params)
        .saturating_add(per_thread.saturating_mul(threads))
        .saturating_add(trials)
}

/// Refuses a run whose [`memory_needed`] exceeds what the process can
/// allocate, before anything is computed.
pub fn check_memory(problem: &TriggerProblem, opts: &CertifyOptions) -> Result<()> {
    Ok(voi::memory::check_available(
        memory_needed(problem, opts),
        &format!(
            "certify on K = {} stages, n = {}, {} sampled paths and {} trials (the fit's paths, the bound's table of K(K+1)/2 values a thread, the trials' results)",
            problem.stages(),
            problem.n(),
            opts.fit.samples,
            opts.trials
        ),
        "give fewer stages (the bound's table grows as K²), samples or trials",
    )?)
}

/// The certified interval of `target` at price θ > 0 on its lossless
/// channel.
pub fn certify(
    target: &Target,
    theta: f64,
    opts: &CertifyOptions,
    cancel: &AtomicBool,
) -> Result<Certified> {
    check_theta(theta)?;
    let problem = target.trigger();
    check_memory(problem, opts)?;
    let start = std::time::Instant::now();
    let values = Arc::new(fitted::fit(problem, theta, &opts.fit, cancel)?);
    let fit_rms = values.values().iter().map(|v| v.rms).fold(0.0, f64::max) / theta;
    let cfg = McConfig {
        trials: opts.trials,
        seed: opts.seed,
        trace_trial: None,
    };
    let tune_cfg = McConfig {
        trials: opts.tune_trials,
        seed: opts.seed ^ crate::tuned::TUNE_SEED,
        trace_trial: None,
    };
    let tuned = tuned::tune_trigger_mc(problem, theta, &tune_cfg, cancel)?;
    let voip = Voip::new(problem, theta)?;
    let fitted_rule = values.policy();
    let rules: [(PolicyId, &dyn Policy, Option<f64>); 3] = [
        (PolicyId::Voip, &voip, None),
        (
            PolicyId::VoipTuned,
            &tuned.rule,
            Some(tuned.search.threshold),
        ),
        (PolicyId::VoiFitted, &fitted_rule, None),
    ];
    let entries: Vec<Entry> = rules
        .iter()
        .map(|(_, p, _)| Entry { policy: *p, theta })
        .collect();
    if let Some(pilot) = pilot_trials(opts.trials).filter(|_| opts.max_seconds.is_finite()) {
        // The run's own first trials (the numbers do not change).
        let pilot_cfg = McConfig {
            trials: pilot,
            ..cfg
        };
        let started = std::time::Instant::now();
        lower_bound_trials(problem, theta, values.as_ref(), &pilot_cfg, cancel)?;
        trigger_run(problem, &entries, &pilot_cfg, cancel)?;
        let took = started.elapsed().as_secs_f64();
        let estimate = took * opts.trials as f64 / pilot as f64;
        if estimate > opts.max_seconds {
            return Err(SolverError::Core(voi::Error::param(
                "trials",
                opts.trials,
                &format!(
                    "the bound and the policies' Monte Carlo would take about {} at θ = {theta} (a pilot of {pilot} trials took {took:.3} s), more than the limit of {}; run fewer trials",
                    crate::simulate::human_duration(estimate),
                    crate::simulate::human_duration(opts.max_seconds)
                ),
            )));
        }
        if let Some(say) = opts.say.filter(|_| estimate > 60.0) {
            say(&format!(
                "about {} for the {} trials at θ = {theta} (a pilot of {pilot} took {took:.3} s); Ctrl-C stops it",
                crate::simulate::human_duration(estimate),
                opts.trials
            ));
        }
    }
    let bound = lower_bound_trials(problem, theta, values.as_ref(), &cfg, cancel)?;
    let run = trigger_run(problem, &entries, &cfg, cancel)?;
    let steps = match target {
        Target::Plant(n) => n.steps(),
        Target::Abstract(t) => t.stages() as f64,
    };
    let lb = Estimate::of(&bound);
    let lower_bound = target.cost_of(lb.mean);
    let mut policies = Vec::new();
    for (e, (id, _, threshold)) in rules.iter().enumerate() {
        let cost = run.estimate(e, |t| t[0]);
        let means = crate::Evaluation {
            cost: cost.mean,
            sends: run.estimate(e, |t| t[1]).mean,
            mse_part: run.estimate(e, |t| t[2]).mean,
        };
        let m = target.metrics(theta, &means);
        let diffs: Vec<f64> = run.totals[e]
            .iter()
            .zip(&bound)
            .map(|(t, b)| t[0] - b)
            .collect();
        let gap = Estimate::of(&diffs);
        policies.push(CertifiedPolicy {
            name: id.name().into(),
            label: id.label(),
            cost: target.cost_of(cost.mean),
            cost_se: cost.se / steps,
            method: "monte_carlo",
            rate: m.rate,
            mse: m.mse,
            gap: gap.mean / steps,
            gap_se: gap.se / steps,
            gap_relative: gap.mean / steps / lower_bound,
            threshold: *threshold,
            period: None,
        });
    }
    // The schedule-only policies, exact.
    let exact = |id: PolicyId, m: voi::Metrics, period: Option<usize>| CertifiedPolicy {
        name: id.name().into(),
        label: id.label(),
        cost: m.total_cost,
        cost_se: 0.0,
        method: "exact",
        rate: m.rate,
        mse: m.mse,
        gap: m.total_cost - lower_bound,
        gap_se: lb.se / steps,
        gap_relative: (m.total_cost - lower_bound) / lower_bound,
        threshold: None,
        period,
    };
    let aoi = Aoi::new(problem, theta)?;
    let aoi = target.metrics(theta, &age::evaluate_schedule(problem, theta, &aoi)?);
    policies.push(exact(PolicyId::Aoi, aoi, None));
    if let Some((p, m)) = best_period(target, theta, opts.max_period)? {
        policies.push(exact(PolicyId::periodic(p), m, Some(p)));
    }
    let (ev, _) = age::age_optimal(problem, theta)?;
    policies.push(exact(
        PolicyId::AgeOptimal,
        target.metrics(theta, &ev),
        None,
    ));
    let best = policies
        .iter()
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .expect("policies were valued");
    let resolved = best.gap > RESOLVED_SE * best.gap_se;
    let z = 1.959_963_984_540_054;
    Ok(Certified {
        theta,
        lower_bound,
        lower_bound_se: lb.se / steps,
        best: best.label.clone(),
        width_relative: best.gap_relative,
        width_relative_se: best.gap_se / lower_bound,
        interval: if resolved { "certified" } else { "unresolved" },
        confidence: [
            lower_bound - z * lb.se / steps,
            best.cost + z * best.cost_se,
        ],
        policies,
        fit_rms_over_theta: fit_rms,
        trials: opts.trials,
        seed: opts.seed,
        seconds: start.elapsed().as_secs_f64(),
        values: Some(values),
    })
}
