//! Monte Carlo of the abstract triggering problem (MODEL.md §4–5), the
//! independent check of every grid valuation.
//!
//! ```text
//! η_{k+1} = (1 − δ̄_k) A η_k + w_k,   δ̄_k = δ_k and not lost
//! cost  = Σ_k [ θ δ_k + (1 − δ̄_k) η_k'M_kη_k ]
//! sends = Σ_k δ_k,   mse_part = Σ_k (1 − δ̄_k) η_k'Eη_k
//! ```
//!
//! Each stage is charged the conditional expectation of the plant's cost
//! given what the sensor knows (MODEL.md §4): the noise the controller
//! will still see (ξ_k, x_0's and w's share of the decomposition) is a
//! policy-independent constant, so it is left out rather than sampled.
//! That Rao–Blackwellisation leaves only the error's own randomness, and
//! makes the standard error of Ψ several times smaller than sampling the
//! plant (`super::run`) at the same number of trials; the mean is the
//! same. Every policy of a run sees the same η_0, w and losses of a trial
//! (common random numbers), so differences between policies are paired.
//! Trials run in parallel; per-trial totals are kept in trial order, so a
//! run is bit-for-bit the same on any number of threads.

use super::{trial_rng, Entry, Estimate, McConfig};
use crate::error::{Error, Result};
use crate::linalg::{mat_vec, psd_factor, quad_form, to_row_major};
use crate::policy::SensorView;
use crate::problem::TriggerProblem;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The totals of one trial for one policy, in the triggering problem's
/// units (those of `voi_solvers::Evaluation`): [cost, sends, mse_part].
pub type Totals = [f64; 3];

/// Per entry, the totals of every trial (trial order).
#[derive(Debug, Clone)]
pub struct TriggerRun {
    pub trials: usize,
    pub seed: u64,
    /// `totals[entry][trial]`.
    pub totals: Vec<Vec<Totals>>,
}

impl TriggerRun {
    /// The mean and standard error of `f` of entry `e`'s per-trial totals.
    pub fn estimate(&self, e: usize, f: impl Fn(&Totals) -> f64) -> Estimate {
        let xs: Vec<f64> = self.totals[e].iter().map(f).collect();
        Estimate::of(&xs)
    }
    /// The mean of f(entry a) − f(entry b) with the standard error of the
    /// paired per-trial differences.
    pub fn paired(&self, a: usize, b: usize, f: impl Fn(&Totals) -> f64) -> Estimate {
        let xs: Vec<f64> = self.totals[a]
            .iter()
            .zip(&self.totals[b])
            .map(|(x, y)| f(x) - f(y))
            .collect();
        Estimate::of(&xs)
    }
}

/// The random draws of a trial: η_0, then w_0..w_{K−2} (each n numbers),
/// then whether each stage's packet would be lost. Every user of a seed's
/// trial (the policies' run, the information-relaxation bound of the
/// solver crate) sees the same numbers: common random numbers.
#[derive(Debug, Clone)]
pub struct NoiseSource {
    n: usize,
    stages: usize,
    loss: f64,
    s_0: Vec<f64>,
    s_w: Vec<f64>,
}

impl NoiseSource {
    /// The draws of `problem`'s trials (factors of Cov(η_0) and W).
    pub fn new(problem: &TriggerProblem) -> Result<NoiseSource> {
        Ok(NoiseSource {
            n: problem.n(),
            stages: problem.stages(),
            loss: problem.loss(),
            s_w: to_row_major(&psd_factor("W", problem.w())?),
            s_0: to_row_major(&psd_factor("eta0_cov", problem.eta0_cov())?),
        })
    }
    /// Fills `noise` (K·n: η_0, w_0, …, w_{K−2}) and `lost` (K) with trial
    /// `trial` of `seed`; `z` (n) is scratch.
    pub fn draw(
        &self,
        seed: u64,
        trial: usize,
        noise: &mut [f64],
        lost: &mut [bool],
        z: &mut [f64],
    ) {
        let n = self.n;
        let mut rng = trial_rng(seed, trial as u64);
        for j in 0..self.stages {
            for z in z.iter_mut() {
                *z = StandardNormal.sample(&mut rng);
            }
            let f = if j == 0 { &self.s_0 } else { &self.s_w };
            mat_vec(f, z, &mut noise[j * n..(j + 1) * n]);
        }
        for l in lost.iter_mut() {
            *l = self.loss > 0.0 && rng.random::<f64>() < self.loss;
        }
    }
}

/// Runs every entry (each with the θ charged for its sends) on the same
/// `cfg.trials` draws of η_0, w_0..w_{K−2} and the acknowledged losses of
/// the problem's channel; stops with [`Error::Interrupted`] soon after
/// `cancel` is set (checked once per trial).
pub fn run(
    problem: &TriggerProblem,
    entries: &[Entry],
    cfg: &McConfig,
    cancel: &AtomicBool,
) -> Result<TriggerRun> {
    if cfg.trials == 0 {
        return Err(Error::param("trials", 0, "must be at least 1"));
    }
    if entries.is_empty() {
        return Err(Error::param("policies", 0, "give at least one policy"));
    }
    for e in entries {
        crate::policy::check_real_theta(e.theta)?;
    }
    let n = problem.n();
    let stages = problem.stages();
    let a = to_row_major(problem.a());
    let source = NoiseSource::new(problem)?;
    let m: Vec<Vec<f64>> = (0..stages).map(|k| to_row_major(problem.m(k))).collect();
    let e_w = to_row_major(problem.mse_weight());
    struct Work {
        /// η_0, then w_0..w_{K−2}, each n.
        noise: Vec<f64>,
        lost: Vec<bool>,
        z: Vec<f64>,
        eta: Vec<f64>,
        next: Vec<f64>,
    }
    let new_work = || Work {
        noise: vec![0.0; stages * n],
        lost: vec![false; stages],
        z: vec![0.0; n],
        eta: vec![0.0; n],
        next: vec![0.0; n],
    };
    let totals: Vec<Vec<Totals>> = (0..cfg.trials)
        .into_par_iter()
        .map_init(new_work, |ws, trial| {
            if cancel.load(Ordering::Relaxed) {
                return Err(Error::Interrupted);
            }
            source.draw(cfg.seed, trial, &mut ws.noise, &mut ws.lost, &mut ws.z);
            Ok(entries
                .iter()
                .map(|e| {
                    ws.eta.copy_from_slice(&ws.noise[..n]);
                    let mut restart: Option<usize> = None;
                    let mut t = [0.0; 3];
                    for k in 0..stages {
                        let send = e.policy.decide(&SensorView {
                            k,
                            eta: &ws.eta,
                            since_send: restart.map(|s| k - s),
                        });
                        if send {
                            t[0] += e.theta;
                            t[1] += 1.0;
                        }
                        let delivered = send && !ws.lost[k];
                        if !delivered {
                            t[0] += quad_form(&m[k], &ws.eta);
                            t[2] += quad_form(&e_w, &ws.eta);
                        }
                        if k + 1 == stages {
                            break;
                        }
                        let w = &ws.noise[(k + 1) * n..(k + 2) * n];
                        if delivered {
                            restart = Some(k);
                            ws.eta.copy_from_slice(w);
                        } else {
                            mat_vec(&a, &ws.eta, &mut ws.next);
                            for (x, (y, wi)) in ws.eta.iter_mut().zip(ws.next.iter().zip(w)) {
                                *x = y + wi;
                            }
                        }
                    }
                    t
                })
                .collect::<Vec<Totals>>())
        })
        .collect::<Result<_>>()?;
    // Transpose to per entry.
    let mut out = vec![Vec::with_capacity(cfg.trials); entries.len()];
    for row in totals {
        for (o, t) in out.iter_mut().zip(row) {
            o.push(t);
        }
    }
    Ok(TriggerRun {
        trials: cfg.trials,
        seed: cfg.seed,
        totals: out,
    })
}
