//! Reproducible Monte Carlo of the delayed loop (MODEL.md §1–2).
//!
//! Each trial draws x_0 and w_0..w_T from its own stream, seeded from
//! (seed, trial index) alone, and every policy of one run is simulated on
//! that same draw (common random numbers: differences are paired). Trials
//! run in parallel with rayon; per-trial results are collected in trial
//! order and reduced sequentially, so the output is bit-for-bit the same
//! for any number of threads.
//!
//! The controller is simulated literally: it keeps the freshest packet
//! (largest generation time s ≤ k − τ) and predicts open loop from it,
//! x̂_k = A^{k−s} x_s + Σ A^{r−1} B u_{k−r}; the sensor keeps its own
//! prediction from its last sent state and so knows η_k.

pub use crate::channel::{Channel, Loss};
pub mod trigger;

use crate::error::{Error, Result};
use crate::linalg::{copy_small, mat_vec, mat_vec_add, psd_factor, quad_form, to_row_major};
use crate::policy::{Policy, SensorView};
use crate::problem::NcsProblem;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::sync::atomic::{AtomicBool, Ordering};

/// A Monte Carlo mean with its standard error and 95 % confidence interval
/// (Student t with trials − 1 degrees of freedom).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub mean: f64,
    /// Standard error (NaN for a single trial).
    pub se: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

impl Estimate {
    /// Mean, standard error and 95 % CI of a sample (two-pass variance).
    /// A sample of one value throughout (a deterministic quantity, such as
    /// the rate of a periodic schedule) has that value as its mean and a
    /// standard error of exactly 0, not the rounding of the two passes.
    pub fn of(xs: &[f64]) -> Estimate {
        if xs.len() >= 2 && xs.iter().all(|&x| x == xs[0]) {
            let mean = xs[0];
            return Estimate {
                mean,
                se: 0.0,
                ci_low: mean,
                ci_high: mean,
            };
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        if xs.len() < 2 {
            return Estimate {
                mean,
                se: f64::NAN,
                ci_low: f64::NAN,
                ci_high: f64::NAN,
            };
        }
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        let se = (var / n).sqrt();
        let t = StudentsT::new(0.0, 1.0, n - 1.0)
            .map(|d| d.inverse_cdf(0.975))
            .unwrap_or(1.959963984540054);
        Estimate {
            mean,
            se,
            ci_low: mean - t * se,
            ci_high: mean + t * se,
        }
    }
}

/// What one run reports for one policy.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PolicyReport {
    pub policy: String,
    pub theta: f64,
    pub trials: usize,
    pub rate: Estimate,
    pub mse: Estimate,
    pub lqg_cost: Estimate,
    pub total_cost: Estimate,
    /// Per-trial right-hand side of the cost decomposition of MODEL.md §3,
    /// (x_0'P_0x_0 + Σ w_k'P_{k+1}w_k + Σ e_k'Γ_ke_k)/(T+1); its mean
    /// estimates lqg_cost.
    pub decomposition: Estimate,
    /// Per-trial lqg cost minus decomposition (paired; mean zero in theory).
    pub decomposition_gap: Estimate,
}

/// Per-step record of one trial.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Trace {
    pub policy: String,
    /// x_k for k = 0..=T+1.
    pub x: Vec<Vec<f64>>,
    /// Controller estimate x̂_k, k = 0..=T.
    pub xhat: Vec<Vec<f64>>,
    /// u_k, k = 0..=T.
    pub u: Vec<Vec<f64>>,
    /// Sensor error η_k, k = 0..=T.
    pub eta: Vec<Vec<f64>>,
    /// δ_k.
    pub delta: Vec<bool>,
    /// The policy's score at k (VoI for voip/optimal); NaN after T − τ.
    pub value: Vec<f64>,
    /// Age of information at the controller, k − s(k); None before the
    /// first packet arrives.
    pub age: Vec<Option<usize>>,
}

/// A policy in a comparison, with the θ charged for its sends.
pub struct Entry<'a> {
    pub policy: &'a dyn Policy,
    pub theta: f64,
}

/// Run settings.
#[derive(Debug, Clone, Copy)]
pub struct McConfig {
    pub trials: usize,
    pub seed: u64,
    /// Trial whose per-step trace is recorded, if any.
    pub trace_trial: Option<usize>,
}

/// Per-step draws of the channel for one trial, shared by all policies.
struct ChannelDraws {
    /// The delay a packet sent at k would have.
    delay: Vec<usize>,
    /// Whether a packet sent at k would be lost.
    lost: Vec<bool>,
}

impl ChannelDraws {
    fn new(t: usize) -> ChannelDraws {
        ChannelDraws {
            delay: vec![0; t + 1],
            lost: vec![false; t + 1],
        }
    }
    fn draw(&mut self, ch: &Channel, seed: u64, trial: u64) {
        use rand::Rng;
        if ch.is_deterministic() {
            self.delay.iter_mut().for_each(|d| *d = ch.delay[0].0);
            self.lost.iter_mut().for_each(|l| *l = false);
            return;
        }
        // A stream of its own: (seed, trial) salted away from the noise.
        let mut rng = trial_rng(seed ^ 0x6368_616e_6e65_6c21, trial);
        // Drawn for every loss model, so the per-step draws line up.
        let u_start: f64 = rng.random();
        let mut bad = match ch.loss {
            Loss::GilbertElliott { p_gb, p_bg, .. } => u_start < p_gb / (p_gb + p_bg),
            _ => false,
        };
        for k in 0..self.delay.len() {
            let (u_chain, u_loss, u_delay): (f64, f64, f64) =
                (rng.random(), rng.random(), rng.random());
            self.lost[k] = match ch.loss {
                Loss::None => false,
                Loss::Bernoulli(p) => u_loss < p,
                Loss::GilbertElliott {
                    p_gb,
                    p_bg,
                    loss_good,
                    loss_bad,
                } => {
                    let lost = u_loss < if bad { loss_bad } else { loss_good };
                    bad = if bad { u_chain >= p_bg } else { u_chain < p_gb };
                    lost
                }
            };
            let mut acc = 0.0;
            let mut d = ch.delay[ch.delay.len() - 1].0;
            for &(dk, pk) in &ch.delay {
                acc += pk;
                if u_delay < acc {
                    d = dk;
                    break;
                }
            }
            self.delay[k] = d;
        }
    }
}

/// Result of a run: one report per policy, and the traces of the chosen
/// trial (one per policy) if asked.
#[derive(Debug, Clone)]
pub struct McResult {
    pub reports: Vec<PolicyReport>,
    pub traces: Vec<Trace>,
    /// Per entry, the total cost per step of every trial (trial order):
    /// the runs share their random numbers, so two policies are compared
    /// by [`McResult::paired_difference`], not by their separate SEs.
    pub totals: Vec<Vec<f64>>,
}

impl McResult {
    /// The mean total-cost difference of entries `a` and `b` with the
    /// standard error of the paired differences (common random numbers).
    pub fn paired_difference(&self, a: usize, b: usize) -> Estimate {
        let d: Vec<f64> = self.totals[a]
            .iter()
            .zip(&self.totals[b])
            .map(|(x, y)| x - y)
            .collect();
        Estimate::of(&d)
    }
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of one trial: a function of (seed, trial) only.
pub fn trial_rng(seed: u64, trial: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(splitmix64(seed) ^ splitmix64(trial.wrapping_add(1) << 1))
}

/// Row-major data of the loop, prepared once per run.
struct Plant {
    /// The sensor learns of losses (channel acknowledgements).
    acks: bool,
    n: usize,
    m: usize,
    t: usize,
    stages: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    r: Vec<f64>,
    qf: Vec<f64>,
    s_w: Vec<f64>,
    s_0: Vec<f64>,
    l: Vec<Vec<f64>>,
    gamma: Vec<Vec<f64>>,
    p: Vec<Vec<f64>>,
    /// Stage weights of a triggering model to charge along the run (row-major,
    /// k < stages; empty: none): Σ (1 − δ̄_k)η_k'M_kη_k, δ̄ = delivered.
    model: Vec<Vec<f64>>,
}

impl Plant {
    fn new(ncs: &NcsProblem) -> Result<Plant> {
        let s = &ncs.system;
        Ok(Plant {
            acks: false,
            n: s.n(),
            m: s.m(),
            t: s.horizon,
            stages: s.stages(),
            a: to_row_major(&s.a),
            b: to_row_major(&s.b),
            q: to_row_major(&s.q),
            r: to_row_major(&s.r),
            qf: to_row_major(&s.qf),
            s_w: to_row_major(&psd_factor("W", &s.w)?),
            s_0: to_row_major(&psd_factor("R0", &s.r0)?),
            l: ncs.lqg.l.iter().map(to_row_major).collect(),
            gamma: ncs.lqg.gamma.iter().map(to_row_major).collect(),
            p: ncs.lqg.p.iter().map(to_row_major).collect(),
            model: Vec::new(),
        })
    }
}

/// Per-thread buffers, reused across trials.
struct Work {
    /// x_0 followed by w_0..w_T, each n.
    noise: Vec<f64>,
    z: Vec<f64>,
    x: Vec<f64>,
    u: Vec<f64>,
    /// Freshest generation time arriving at each step (None: nothing).
    arrive: Vec<Option<usize>>,
    /// The channel's draws of this trial.
    chan: ChannelDraws,
    xhat: Vec<f64>,
    xcheck: Vec<f64>,
    eta: Vec<f64>,
    e: Vec<f64>,
    tmp: Vec<f64>,
    /// The policy-independent part of the decomposition,
    /// x_0'P_0x_0 + Σ_k w_k'P_{k+1}w_k.
    noise_part: f64,
}

impl Work {
    fn new(p: &Plant) -> Work {
        Work {
            noise: vec![0.0; (p.t + 2) * p.n],
            z: vec![0.0; p.n],
            x: vec![0.0; (p.t + 2) * p.n],
            u: vec![0.0; (p.t + 1) * p.m],
            arrive: vec![None; p.t + 1],
            chan: ChannelDraws::new(p.t),
            xhat: vec![0.0; p.n],
            xcheck: vec![0.0; p.n],
            eta: vec![0.0; p.n],
            e: vec![0.0; p.n],
            tmp: vec![0.0; p.n],
            noise_part: 0.0,
        }
    }

    fn draw(&mut self, p: &Plant, seed: u64, trial: u64) {
        let mut rng = trial_rng(seed, trial);
        let n = p.n;
        for j in 0..(p.t + 2) {
            for zi in self.z.iter_mut() {
                *zi = StandardNormal.sample(&mut rng);
            }
            let f = if j == 0 { &p.s_0 } else { &p.s_w };
            mat_vec(f, &self.z, &mut self.noise[j * n..(j + 1) * n]);
        }
        // noise[j] is x_0 (j = 0) or w_{j−1}, weighted by P_j.
        self.noise_part = (0..(p.t + 2))
            .map(|j| quad_form(&p.p[j], &self.noise[j * n..(j + 1) * n]))
            .sum();
    }
}

/// Per-trial sums of one policy: [sends, Σ‖e‖², lqg, decomposition, the
/// model's stage cost Σ (1 − δ̄)η'M_kη (0 without a model), the noise part
/// of the decomposition].
type TrialSums = [f64; 6];

/// Bytes a run keeps per trial while it runs, for `policies` policies: each
/// trial's sums (a vector of one `TrialSums` a policy, with the
/// allocator's header), and the per-trial columns the estimates are taken
/// over (at most eight f64 columns of one policy at a time).
pub fn bytes_per_trial(policies: usize) -> u64 {
    let header = std::mem::size_of::<Vec<TrialSums>>() as u64 + 16;
    header + (policies * std::mem::size_of::<TrialSums>()) as u64 + 8 * 8
}

/// Refuses a number of trials whose per-trial results ([`bytes_per_trial`])
/// would not fit the memory this machine has available
/// ([`crate::memory::available_memory`]), with the figures, before the run
/// starts (instead of an abort, or a run that cannot end).
pub fn check_trials(trials: usize, policies: usize) -> Result<()> {
    let needed = (trials as u64).saturating_mul(bytes_per_trial(policies));
    if let Some(available) = crate::memory::available_memory() {
        if needed > available {
            return Err(Error::param(
                "trials",
                trials,
                &format!(
                    "the run would keep {:.2} GiB of per-trial results ({} bytes a trial) but this process has {:.2} GiB of memory available (the least of the machine's, its address-space limit's and its cgroup's); run fewer trials (or several runs with different seeds, pooled)",
                    crate::memory::gib(needed),
                    bytes_per_trial(policies),
                    crate::memory::gib(available)
                ),
            ));
        }
    }
    Ok(())
}

/// Simulates one trial of one policy; dispatches to a copy of the loop
/// compiled for fixed (n, m) when both are dimensions of [`crate::fixed`], so every short vector
/// loop is unrolled and bounds-checked once.
fn simulate_one(
    p: &Plant,
    ws: &mut Work,
    policy: &dyn Policy,
    trace: Option<&mut Trace>,
) -> TrialSums {
    crate::fixed_dims!(
        (p.n, p.m), (N, M) => simulate_dims::<N, M>(p, ws, policy, trace),
        _ => simulate_dims::<0, 0>(p, ws, policy, trace),
    )
}

/// The loop itself; `N = M = 0` means "sizes known at run time only".
#[inline(always)]
fn simulate_dims<const N: usize, const M: usize>(
    p: &Plant,
    ws: &mut Work,
    policy: &dyn Policy,
    mut trace: Option<&mut Trace>,
) -> TrialSums {
    let (n, m) = if N == 0 { (p.n, p.m) } else { (N, M) };
    let t = p.t;
    copy_small(&mut ws.x[..n], &ws.noise[..n]);
    ws.arrive.iter_mut().for_each(|a| *a = None);
    ws.xhat.iter_mut().for_each(|v| *v = 0.0);
    ws.xcheck.iter_mut().for_each(|v| *v = 0.0);
    let mut last_send: Option<usize> = None;
    let mut freshest: Option<usize> = None;
    let (mut sends, mut se2, mut lqg, mut model) = (0.0, 0.0, 0.0, 0.0);
    let mut decomp = ws.noise_part;
    for k in 0..=t {
        let (xs, rest) = ws.x.split_at_mut((k + 1) * n);
        let xk = &xs[k * n..];
        for i in 0..n {
            ws.eta[i] = xk[i] - ws.xcheck[i];
        }
        // 1. the sensor decides.
        let view = SensorView {
            k,
            eta: &ws.eta[..n],
            since_send: last_send.map(|s| k - s),
        };
        let (delta, value) = if k < p.stages {
            let v = policy.value(&view);
            (v > 0.0, v)
        } else {
            (false, f64::NAN)
        };
        if delta {
            sends += 1.0;
        }
        // The channel: a delivered packet is due at k + its delay (the
        // freshest generation time due at a step is what counts).
        let lost = delta && ws.chan.lost[k];
        if k < p.model.len() && (!delta || lost) {
            model += quad_form(&p.model[k], &ws.eta[..n]);
        }
        // The schedule state the policies see: time since the sensor last
        // restarted its prediction (its last send, or with
        // acknowledgements its last delivered send).
        if delta && !(p.acks && lost) {
            last_send = Some(k);
        }
        if delta && !lost {
            let a = k + ws.chan.delay[k];
            if a <= t {
                ws.arrive[a] = Some(ws.arrive[a].map_or(k, |g: usize| g.max(k)));
            }
        }
        // 2. packets due now arrive; keep the freshest.
        if let Some(s) = ws.arrive[k].filter(|&s| freshest.is_none_or(|f| s > f)) {
            freshest = Some(s);
            copy_small(&mut ws.xhat[..n], &xs[s * n..(s + 1) * n]);
            for j in s..k {
                mat_vec(&p.a, &ws.xhat[..n], &mut ws.tmp[..n]);
                mat_vec_add(&p.b, &ws.u[j * m..(j + 1) * m], &mut ws.tmp[..n]);
                copy_small(&mut ws.xhat[..n], &ws.tmp[..n]);
            }
        }
        // 3. control from the estimate.
        let uk = &mut ws.u[k * m..(k + 1) * m];
        mat_vec(&p.l[k], &ws.xhat[..n], uk);
        let mut e2 = 0.0;
        for i in 0..n {
            ws.e[i] = xk[i] - ws.xhat[i];
            e2 += ws.e[i] * ws.e[i];
        }
        se2 += e2;
        decomp += quad_form(&p.gamma[k], &ws.e[..n]);
        lqg += quad_form(&p.q, xk) + quad_form(&p.r, uk);
        let wk = &ws.noise[(k + 1) * n..(k + 2) * n];
        if let Some(tr) = trace.as_deref_mut() {
            tr.x.push(xk.to_vec());
            tr.xhat.push(ws.xhat.clone());
            tr.u.push(uk.to_vec());
            tr.eta.push(ws.eta.clone());
            tr.delta.push(delta);
            tr.value.push(value);
            tr.age.push(freshest.map(|s| k - s));
        }
        // 4. the plant, the sensor's and the controller's predictions move.
        let xn = &mut rest[..n];
        mat_vec(&p.a, xk, xn);
        mat_vec_add(&p.b, uk, xn);
        for i in 0..n {
            xn[i] += wk[i];
        }
        // The sensor restarts its prediction at a send, unless it knows
        // (acknowledgements) that the packet was lost.
        let restart = delta && !(p.acks && lost);
        let base = if restart { xk } else { &ws.xcheck[..n] };
        mat_vec(&p.a, base, &mut ws.tmp[..n]);
        mat_vec_add(&p.b, uk, &mut ws.tmp[..n]);
        copy_small(&mut ws.xcheck[..n], &ws.tmp[..n]);
        mat_vec(&p.a, &ws.xhat[..n], &mut ws.tmp[..n]);
        mat_vec_add(&p.b, uk, &mut ws.tmp[..n]);
        copy_small(&mut ws.xhat[..n], &ws.tmp[..n]);
    }
    let xt1 = &ws.x[(t + 1) * n..(t + 2) * n];
    lqg += quad_form(&p.qf, xt1);
    if let Some(tr) = trace {
        tr.x.push(xt1.to_vec());
    }
    [sends, se2, lqg, decomp, model, ws.noise_part]
}

/// Runs every entry on the same `trials` draws.
pub fn run(ncs: &NcsProblem, entries: &[Entry], cfg: &McConfig) -> Result<McResult> {
    run_cancellable(ncs, entries, cfg, &AtomicBool::new(false))
}

/// [`run`] that stops with [`Error::Interrupted`] soon after `cancel` is
/// set (checked once per trial).
pub fn run_cancellable(
    ncs: &NcsProblem,
    entries: &[Entry],
    cfg: &McConfig,
    cancel: &AtomicBool,
) -> Result<McResult> {
    run_with_channel(
        ncs,
        entries,
        cfg,
        &Channel::constant(ncs.system.delay),
        cancel,
    )
}

/// [`run_cancellable`] over an imperfect network. The policies still see
/// (k, η, time since send) as on the paper's channel; their weights M_k
/// are those of the system's nominal delay.
pub fn run_with_channel(
    ncs: &NcsProblem,
    entries: &[Entry],
    cfg: &McConfig,
    channel: &Channel,
    cancel: &AtomicBool,
) -> Result<McResult> {
    Ok(run_inner(ncs, entries, cfg, channel, cancel, None)?.0)
}

/// [`run_with_channel`], and per entry the paired estimate of how far the
/// true total cost per step lies from what the triggering `model` (a DP's
/// problem, e.g. the pmf-averaged one of a random delay) charges along the
/// same trajectories: E[Ψ_true − Ψ_model], from per-trial differences of
/// (decomposition + θ·sends)/steps and
/// model.metrics(θ, θ·sends + Σ(1 − δ̄)η'M̄_kη, sends, 0).total_cost. The η
/// dynamics and the decisions are the same in both, so the difference
/// has far less variance than either cost: the model's prediction error
/// (up to the DP's grid error), measured against the same noise.
pub fn run_paired_with_model(
    ncs: &NcsProblem,
    entries: &[Entry],
    cfg: &McConfig,
    channel: &Channel,
    cancel: &AtomicBool,
    model: &NcsProblem,
) -> Result<(McResult, Vec<Estimate>)> {
    if model.system.horizon != ncs.system.horizon || model.trigger.n() != ncs.system.n() {
        return Err(Error::param(
            "model",
            model.system.horizon,
            "must have the simulated system's horizon and state dimension",
        ));
    }
    run_inner(ncs, entries, cfg, channel, cancel, Some(model))
}

fn run_inner(
    ncs: &NcsProblem,
    entries: &[Entry],
    cfg: &McConfig,
    channel: &Channel,
    cancel: &AtomicBool,
    model: Option<&NcsProblem>,
) -> Result<(McResult, Vec<Estimate>)> {
    channel.check()?;
    if cfg.trials == 0 {
        return Err(Error::param("trials", 0, "must be at least 1"));
    }
    if entries.is_empty() {
        return Err(Error::param("policies", 0, "give at least one policy"));
    }
    check_trials(cfg.trials, entries.len())?;
    if let Some(tt) = cfg.trace_trial {
        if tt >= cfg.trials {
            return Err(Error::param(
                "trace_trial",
                tt,
                &format!("must be below the number of trials ({})", cfg.trials),
            ));
        }
    }
    for e in entries {
        crate::policy::check_real_theta(e.theta)?;
    }
    let mut plant = Plant::new(ncs)?;
    plant.acks = channel.acks;
    if let Some(m) = model {
        let stages = m.trigger.stages().min(plant.stages);
        plant.model = (0..stages).map(|k| to_row_major(m.trigger.m(k))).collect();
    }
    let per_trial: Vec<Vec<TrialSums>> = (0..cfg.trials)
        .into_par_iter()
        .map_init(
            || Work::new(&plant),
            |ws, trial| {
                if cancel.load(Ordering::Relaxed) {
                    return Err(Error::Interrupted);
                }
                ws.draw(&plant, cfg.seed, trial as u64);
                ws.chan.draw(channel, cfg.seed, trial as u64);
                Ok(entries
                    .iter()
                    .map(|e| simulate_one(&plant, ws, e.policy, None))
                    .collect())
            },
        )
        .collect::<Result<_>>()?;
    let steps = ncs.steps();
    let mut reports = Vec::with_capacity(entries.len());
    let mut totals = Vec::with_capacity(entries.len());
    let mut gaps = Vec::new();
    let noise_mean = {
        let (sy, p) = (&ncs.system, &ncs.lqg.p);
        crate::linalg::trace_prod(&p[0], &sy.r0)
            + p[1..]
                .iter()
                .map(|pj| crate::linalg::trace_prod(pj, &sy.w))
                .sum::<f64>()
    };
    for (j, e) in entries.iter().enumerate() {
        let col = |f: &dyn Fn(&TrialSums) -> f64| -> Vec<f64> {
            per_trial.iter().map(|r| f(&r[j])).collect()
        };
        let rate = col(&|s| s[0] / steps);
        let mse = col(&|s| s[1] / steps);
        let lqg = col(&|s| s[2] / steps);
        let total = col(&|s| (s[2] + e.theta * s[0]) / steps);
        let dec = col(&|s| s[3] / steps);
        let gap = col(&|s| (s[2] - s[3]) / steps);
        reports.push(PolicyReport {
            policy: e.policy.name(),
            theta: e.theta,
            trials: cfg.trials,
            rate: Estimate::of(&rate),
            mse: Estimate::of(&mse),
            lqg_cost: Estimate::of(&lqg),
            total_cost: Estimate::of(&total),
            decomposition: Estimate::of(&dec),
            decomposition_gap: Estimate::of(&gap),
        });
        totals.push(total);
        if let Some(m) = model {
            let th = e.theta;
            // The noise part x_0'P_0x_0 + Σ w'P_jw of the decomposition,
            // replaced by its mean (a control variate: same mean, less
            // variance).
            let d = col(&|s| {
                (s[3] - s[5] + noise_mean + th * s[0]) / steps
                    - m.metrics(th, th * s[0] + s[4], s[0], 0.0).total_cost
            });
            gaps.push(Estimate::of(&d));
        }
    }
    let mut traces = Vec::new();
    if let Some(tt) = cfg.trace_trial {
        let mut ws = Work::new(&plant);
        ws.draw(&plant, cfg.seed, tt as u64);
        ws.chan.draw(channel, cfg.seed, tt as u64);
        for e in entries {
            let mut tr = Trace {
                policy: e.policy.name(),
                ..Trace::default()
            };
            simulate_one(&plant, &mut ws, e.policy, Some(&mut tr));
            traces.push(tr);
        }
    }
    Ok((
        McResult {
            reports,
            traces,
            totals,
        },
        gaps,
    ))
}

/// Plant-steps simulated by a run: trials × policies × (T+1).
pub fn plant_steps(ncs: &NcsProblem, trials: usize, policies: usize) -> u64 {
    (trials * policies * (ncs.system.horizon + 1)) as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Voip;

    /// The fixed-size copies of the loop and the run-time-size one do the
    /// same arithmetic in the same order, so they agree to the bit.
    #[test]
    fn fixed_size_loop_matches_the_generic_loop() {
        let ncs = NcsProblem::new(&crate::preset("paper").unwrap()).unwrap();
        let plant = Plant::new(&ncs).unwrap();
        assert_eq!((plant.n, plant.m), (2, 2));
        let voip = Voip::new(&ncs.trigger, 0.3).unwrap();
        let mut ws = Work::new(&plant);
        for trial in 0..20 {
            ws.draw(&plant, 11, trial);
            ws.chan.draw(&Channel::constant(2), 11, trial);
            let fixed = simulate_dims::<2, 2>(&plant, &mut ws, &voip, None);
            let generic = simulate_dims::<0, 0>(&plant, &mut ws, &voip, None);
            assert_eq!(fixed.map(f64::to_bits), generic.map(f64::to_bits));
            assert!(fixed[0] > 0.0, "the trial should send at least once");
        }
    }
}
