//! Valuing a rule where the grid cannot: Monte Carlo with a value function
//! as control variate (MODEL.md §11).
//!
//! For a fixed rule π on the triggering problem, with stage cost c_k and
//! any functions V̂_k (the grid's optimal value, or the fitted one of
//! MODEL.md §10: anything with [`Penalty::value`]), the per-path estimate
//!
//! ```text
//! Ĵ = Σ_k c_k(η_k, π_k) − Σ_k z_k − z_init,
//! z_k = V̂_{k+1}(η_{k+1}) − Ê_k,   c_k = (1 − δ̄_k) A η_k,
//! z_init = V̂_0(η_0) − (1/J) Σ_j V̂_0(ξ′_j),   ξ′_j ~ η_0's law,
//! ```
//!
//! is unbiased for the rule's expected total cost when Ê_k has the mean
//! E[V̂_{k+1}(c_k + w)] ([`Expectation`]): exact, for a V̂ whose Gaussian
//! expectation is in closed form (the fitted family of MODEL.md §10:
//! Ê_k = e0 + ρ̂ of its [`Penalty`]), or the mean of V̂_{k+1} at J inner
//! draws c_k ± w′_j (antithetic pairs) independent of the path's own w_k
//! (their own random stream), for any V̂ — a grid's blurred table G_{k+1}
//! does not qualify, its error would be bias. Each z then has mean zero
//! given everything before it, whatever V̂ is. The variance is that of
//! V̂'s Bellman residuals along the path (zero for V̂ = V^π with exact
//! Ê) plus the inner draws' noise over J, so a V̂ close to the rule's
//! value makes a valuation to 0.05 % take far fewer paths than the plain
//! estimator Σ c_k. The paths are [`voi::montecarlo::trigger::run`]'s
//! (the same draws of a seed's trial: common random numbers), so the plain
//! estimate of the same trials comes with it and the two can be compared
//! (same mean, smaller se; `tests/control_variate.rs`).

use crate::certify::Penalty;
use crate::error::{Result, SolverError};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use voi::linalg::{mat_vec, psd_factor, quad_form, to_row_major};
use voi::montecarlo::trigger::NoiseSource;
use voi::montecarlo::{trial_rng, Estimate, McConfig};
use voi::policy::{Policy, SensorView};
use voi::problem::TriggerProblem;

/// Mixed into a trial's seed for its inner draws, so that they are a
/// stream of their own, independent of the path's draws.
pub const INNER_SEED: u64 = 0x5eed_c0de_0f11_0b5e;

/// How Ê_k, the conditional mean of V̂_{k+1}(η_{k+1}), is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Expectation {
    /// From the value's own closed form: Ê_k = e0(k) + ρ̂_k(η_k) when the
    /// error is kept, e0(k) when it was delivered ([`Penalty::e0`],
    /// [`Penalty::rho`]). Only for a V̂ whose Gaussian expectation these
    /// compute exactly (the fitted family); with a grid's they are its
    /// tables, and their error would be bias.
    Exact,
    /// The mean of V̂_{k+1} at this many inner draws (an even number:
    /// antithetic pairs c ± w′), independent of the path: for any V̂.
    Inner(usize),
}

/// The estimates of one rule's expected total cost on the same trials.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CvEstimate {
    /// The plain estimator, Σ_k c_k per path.
    pub plain: Estimate,
    /// With the control variate.
    pub cv: Estimate,
    /// Their paired difference (cv − plain), whose mean is zero when the
    /// control variate is unbiased.
    pub difference: Estimate,
    pub expectation: Expectation,
}

/// The control-variate estimate of `policy`'s expected total cost (the
/// triggering problem's, V_0 in MODEL.md §5's units: θ per send plus the
/// error terms) at price θ on `problem`'s lossless or lossy channel, with
/// `values` as V̂ and Ê_k formed by `expectation` (η_0's term always by
/// inner draws, 16 of them unless `expectation` says more).
pub fn cost(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
    values: &dyn Penalty,
    cfg: &McConfig,
    expectation: Expectation,
    cancel: &AtomicBool,
) -> Result<CvEstimate> {
    if cfg.trials < 2 {
        return Err(SolverError::Core(voi::Error::param(
            "trials",
            cfg.trials,
            "a standard error needs at least 2 trials",
        )));
    }
    let inner = match expectation {
        Expectation::Inner(j) if j == 0 || j % 2 == 1 => {
            return Err(SolverError::Core(voi::Error::param(
                "inner",
                j,
                "give an even number of inner draws a stage (antithetic pairs), at least 2",
            )))
        }
        Expectation::Inner(j) => j,
        Expectation::Exact => 16,
    };
    voi::policy::check_real_theta(theta)?;
    let (n, stages) = (problem.n(), problem.stages());
    let a = to_row_major(problem.a());
    let m: Vec<Vec<f64>> = (0..stages).map(|k| to_row_major(problem.m(k))).collect();
    let s_w = to_row_major(&psd_factor("W", problem.w())?);
    let s_0 = to_row_major(&psd_factor("eta0_cov", problem.eta0_cov())?);
    let source = NoiseSource::new(problem)?;
    struct Work {
        noise: Vec<f64>,
        lost: Vec<bool>,
        z: Vec<f64>,
        eta: Vec<f64>,
        centre: Vec<f64>,
        y: Vec<f64>,
        point: Vec<f64>,
    }
    let new_work = || Work {
        noise: vec![0.0; stages * n],
        lost: vec![false; stages],
        z: vec![0.0; n],
        eta: vec![0.0; n],
        centre: vec![0.0; n],
        y: vec![0.0; n],
        point: vec![0.0; n],
    };
    // The mean of V̂_k at `centre` ± (factor · standard normal), over
    // `inner` draws of `rng` (inner / 2 antithetic pairs).
    let inner_mean = |k: usize,
                      centre: &[f64],
                      factor: &[f64],
                      rng: &mut rand_xoshiro::Xoshiro256PlusPlus,
                      z: &mut [f64],
                      y: &mut [f64],
                      point: &mut [f64]| {
        let mut sum = 0.0;
        for _ in 0..inner / 2 {
            for zi in z.iter_mut() {
                *zi = StandardNormal.sample(rng);
            }
            mat_vec(factor, z, y);
            for sign in [1.0, -1.0] {
                for (p, (yi, ci)) in point.iter_mut().zip(y.iter().zip(centre)) {
                    *p = ci + sign * yi;
                }
                sum += values.value(k, point);
            }
        }
        sum / (2 * (inner / 2)) as f64
    };
    let per_trial: Vec<(f64, f64)> = (0..cfg.trials)
        .into_par_iter()
        .map_init(new_work, |ws, trial| {
            if cancel.load(Ordering::Relaxed) {
                return Err(SolverError::Interrupted);
            }
            source.draw(cfg.seed, trial, &mut ws.noise, &mut ws.lost, &mut ws.z);
            let mut rng = trial_rng(cfg.seed ^ INNER_SEED, trial as u64);
            ws.eta.copy_from_slice(&ws.noise[..n]);
            // z_init: V̂_0 at η_0 against its mean over η_0's law.
            ws.centre.iter_mut().for_each(|c| *c = 0.0);
            let mut penalty = values.value(0, &ws.eta)
                - inner_mean(
                    0,
                    &ws.centre,
                    &s_0,
                    &mut rng,
                    &mut ws.z,
                    &mut ws.y,
                    &mut ws.point,
                );
            let mut plain = 0.0;
            let mut restart: Option<usize> = None;
            for k in 0..stages {
                let send = policy.decide(&SensorView {
                    k,
                    eta: &ws.eta,
                    since_send: restart.map(|s| k - s),
                });
                if send {
                    plain += theta;
                }
                let delivered = send && !ws.lost[k];
                if !delivered {
                    plain += quad_form(&m[k], &ws.eta);
                }
                if k + 1 == stages {
                    break;
                }
                // Ê_k, then c_k = (1 − δ̄_k) A η_k; η_{k+1} = c_k + w_k.
                let exact = (expectation == Expectation::Exact).then(|| {
                    values.e0(k)
                        + if delivered {
                            0.0
                        } else {
                            values.rho(k, &ws.eta)
                        }
                });
                if delivered {
                    restart = Some(k);
                    ws.centre.iter_mut().for_each(|c| *c = 0.0);
                } else {
                    mat_vec(&a, &ws.eta, &mut ws.centre);
                }
                let expected = match exact {
                    Some(e) => e,
                    None => inner_mean(
                        k + 1,
                        &ws.centre,
                        &s_w,
                        &mut rng,
                        &mut ws.z,
                        &mut ws.y,
                        &mut ws.point,
                    ),
                };
                let w = &ws.noise[(k + 1) * n..(k + 2) * n];
                for (x, (c, wi)) in ws.eta.iter_mut().zip(ws.centre.iter().zip(w)) {
                    *x = c + wi;
                }
                penalty += values.value(k + 1, &ws.eta) - expected;
            }
            Ok((plain, plain - penalty))
        })
        .collect::<Result<_>>()?;
    let plain: Vec<f64> = per_trial.iter().map(|t| t.0).collect();
    let cv: Vec<f64> = per_trial.iter().map(|t| t.1).collect();
    let diff: Vec<f64> = per_trial.iter().map(|t| t.1 - t.0).collect();
    Ok(CvEstimate {
        plain: Estimate::of(&plain),
        cv: Estimate::of(&cv),
        difference: Estimate::of(&diff),
        expectation,
    })
}
