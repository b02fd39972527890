//! The reduction to an event-triggered problem (MODEL.md §4).
//!
//! With η_k the sensor-side error, `η_{k+1} = (1−δ_k) A η_k + w_k` and
//! `M_k = (A^τ)' Γ_{k+τ} A^τ`, the co-design problem is exactly
//!
//! ```text
//! minimise E Σ_{k=0}^{T−τ} [ θ δ_k + (1−δ_k) η_k' M_k η_k ]
//! ```
//!
//! and `(T+1) Ψ = C + E V_0(η_0)` with a policy-independent constant C.
//! [`TriggerProblem`] is that abstract problem (what the solver crate
//! consumes); [`NcsProblem`] builds it from a [`System`] and keeps what is
//! needed to turn its values back into Ψ, rate, mse and lqg cost.

use crate::channel::{Channel, Loss};
use crate::error::{Error, Result};
use crate::linalg::{all_finite, mat_pow, trace, trace_prod, Matrix};
use crate::lqg::{dare_of, Lqg};
use crate::model::System;
pub use crate::trigger::{check_loss, sigma_sequence, StageWeights, TriggerProblem, TriggerSpec};
use serde::{Deserialize, Serialize};

/// The four reported figures of MODEL.md §2, normalised by T+1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub rate: f64,
    pub mse: f64,
    pub lqg_cost: f64,
    pub total_cost: f64,
}

/// The stationary reduction of a plant (MODEL.md §4 with the DARE in
/// place of the Riccati recursion): the stage weight M = (A^τ)'ΓA^τ and
/// the policy-independent cost per step c = tr(PW) + tr(ΓΣ_τ), so that a
/// policy's average cost per step is c + g, g the average cost of the
/// triggering problem E[θδ + (1 − δ)η'Mη].
#[derive(Debug, Clone)]
pub struct StationaryReduction {
    pub weight: Matrix,
    pub constant: f64,
    pub dare: crate::lqg::Dare,
}

/// [`StationaryReduction`] of a system (its horizon, Qf and R0 unused).
pub fn stationary_reduction(sys: &System) -> Result<StationaryReduction> {
    let d = dare_of(sys)?;
    let tau = sys.delay;
    let a_tau = mat_pow(&sys.a, tau);
    let weight = crate::linalg::symmetrize(&(a_tau.transpose() * &d.gamma * &a_tau));
    let sigma = sigma_sequence(&sys.a, &sys.w, tau);
    let constant = trace_prod(&d.p, &sys.w) + trace_prod(&d.gamma, &sigma[tau]);
    Ok(StationaryReduction {
        weight,
        constant,
        dare: d,
    })
}

/// How the DP's problem for a channel relates to the channel
/// ([`NcsProblem::on_channel`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DpModel {
    /// The DP's values are the channel's (to the grid's resolution).
    Exact,
    /// The pmf-averaged stage weight of a random delay: an approximation.
    AveragedWeight,
}

/// A plant reduced to its triggering problem.
#[derive(Debug, Clone)]
pub struct NcsProblem {
    pub system: System,
    pub lqg: Lqg,
    pub trigger: TriggerProblem,
    /// A^τ.
    pub a_tau: Matrix,
    /// Σ_j for j = 0..=max(τ, T+1).
    pub sigma: Vec<Matrix>,
    /// The policy-independent constant C of MODEL.md §4.
    pub constant: f64,
    /// The policy-independent part of Σ_k E‖e_k‖².
    pub mse_constant: f64,
}

pub use crate::lqg::{check_reduction_memory, reduction_bytes};

impl NcsProblem {
    /// Builds the reduction of MODEL.md §4.
    pub fn new(system: &System) -> Result<NcsProblem> {
        NcsProblem::new_cancellable(system, None)
    }
    /// [`NcsProblem::new`], stopping with [`Error::Interrupted`] soon after
    /// `cancel` is set (its recursions look every
    /// [`crate::lqg::CANCEL_EVERY`] steps): a long horizon is then stopped
    /// by Ctrl-C within a second.
    pub fn new_cancellable(
        system: &System,
        cancel: Option<&std::sync::atomic::AtomicBool>,
    ) -> Result<NcsProblem> {
        // Lqg::finite_horizon checks the reduction's memory first.
        let lqg = Lqg::finite_horizon_cancellable(system, cancel)?;
        let t = system.horizon;
        let tau = system.delay;
        let a_tau = mat_pow(&system.a, tau);
        if !all_finite(&a_tau) {
            return Err(Error::Overflow {
                what: "A^τ".into(),
                stage: tau,
            });
        }
        // Σ_j, stopped at the first that overflows (not after a long
        // horizon of infinities).
        let jmax = tau.max(t + 1);
        let mut sigma = Vec::with_capacity(jmax + 1);
        let mut s_j = Matrix::zeros(system.n(), system.n());
        for j in 0..=jmax {
            if let Err(e) = crate::lqg::check_cancel(cancel, j) {
                crate::lqg::drop_in_background((lqg, sigma));
                return Err(e);
            }
            if !all_finite(&s_j) {
                return Err(Error::Overflow {
                    what: "noise covariance Σ_j".into(),
                    stage: j,
                });
            }
            let next = &system.a * &s_j * system.a.transpose() + &system.w;
            sigma.push(std::mem::replace(&mut s_j, next));
        }
        let k_stages = system.stages();
        let weights: Vec<Matrix> = (0..k_stages)
            .map(|k| crate::linalg::symmetrize(&(a_tau.transpose() * &lqg.gamma[k + tau] * &a_tau)))
            .collect();
        if let Some(k) = weights.iter().position(|m| !all_finite(m)) {
            return Err(Error::Overflow {
                what: "stage weight M_k".into(),
                stage: k,
            });
        }
        // C = tr(P_0 R0) + Σ_{k=0}^{T} tr(P_{k+1} W)
        //   + Σ_{k<min(τ,T+1)} tr(Γ_k (A^k R0 A^k' + Σ_k)) + Σ_{k=0}^{T−τ} tr(Γ_{k+τ} Σ_τ)
        let mut constant = trace_prod(&lqg.p[0], &system.r0);
        for k in 0..=t {
            constant += trace_prod(&lqg.p[k + 1], &system.w);
        }
        let mut mse_constant = 0.0;
        let mut ak = crate::linalg::eye(system.n());
        for k in 0..tau.min(t + 1) {
            let cov = &ak * &system.r0 * ak.transpose() + &sigma[k];
            constant += trace_prod(&lqg.gamma[k], &cov);
            mse_constant += trace(&cov);
            ak = &system.a * &ak;
        }
        for k in 0..k_stages {
            constant += trace_prod(&lqg.gamma[k + tau], &sigma[tau]);
            mse_constant += trace(&sigma[tau]);
        }
        if !constant.is_finite() {
            return Err(Error::Overflow {
                what: "cost constant C".into(),
                stage: t,
            });
        }
        let trigger = TriggerProblem {
            a: system.a.clone(),
            w: system.w.clone(),
            weights: StageWeights::Sequence(weights),
            stages: k_stages,
            eta0_cov: system.r0.clone(),
            mse_weight: crate::linalg::symmetrize(&(a_tau.transpose() * &a_tau)),
            loss: 0.0,
        };
        Ok(NcsProblem {
            system: system.clone(),
            lqg,
            trigger,
            a_tau,
            sigma,
            constant,
            mse_constant,
        })
    }

    /// Number of steps T+1 that the figures are normalised by.
    pub fn steps(&self) -> f64 {
        (self.system.horizon + 1) as f64
    }

    /// Turns the triggering problem's expected totals into the figures of
    /// MODEL.md §2: `cost` = E Σ[θδ + (1−δ)η'Mη], `sends` = E Σ δ,
    /// `mse_part` = E Σ (1−δ)η'(A^τ)'A^τη.
    pub fn metrics(&self, theta: f64, cost: f64, sends: f64, mse_part: f64) -> Metrics {
        let s = self.steps();
        let total = (self.constant + cost) / s;
        let rate = sends / s;
        Metrics {
            rate,
            mse: (self.mse_constant + mse_part) / s,
            lqg_cost: total - theta * rate,
            total_cost: total,
        }
    }

    /// The triggering problem the DP solves for `system` on `channel`, and
    /// how it relates to that channel (docs/channel.md):
    ///
    /// - a constant delay τ (the channel's, not the system's), no loss or
    ///   acknowledged i.i.d. loss p: the exact problem with delay τ and loss
    ///   p ([`DpModel::Exact`]);
    /// - a random delay without loss: each stage weight, the mse weight and
    ///   the constants averaged over the delay pmf ([`DpModel::AveragedWeight`],
    ///   an approximation: the true sensor state would need the packets in
    ///   flight);
    /// - anything else (loss without acknowledgements, bursty loss, loss
    ///   with random delay): refused; the simulator handles it.
    pub fn on_channel(system: &System, channel: &Channel) -> Result<(NcsProblem, DpModel)> {
        channel.check()?;
        let refuse = |why: &str| {
            Err(Error::param(
                "channel",
                format!("{channel:?}"),
                &format!("has no DP model ({why}); simulate it instead"),
            ))
        };
        match (&channel.delay[..], channel.loss, channel.acks) {
            ([(tau, _)], Loss::None, _) => {
                Ok((NcsProblem::new(&system.with_delay(*tau))?, DpModel::Exact))
            }
            ([(tau, _)], Loss::Bernoulli(p), true) => {
                let ncs = NcsProblem::new(&system.with_delay(*tau))?.with_loss(p)?;
                Ok((ncs, DpModel::Exact))
            }
            (_, Loss::Bernoulli(_), false) => refuse(
                "without acknowledgements the sensor does not know what the controller holds",
            ),
            (_, Loss::GilbertElliott { .. }, _) => {
                refuse("bursty loss needs the channel state in the DP's state")
            }
            (pmf, Loss::None, _) => Ok((Self::averaged(system, pmf)?, DpModel::AveragedWeight)),
            (_, Loss::Bernoulli(_), true) => refuse("loss together with a random delay"),
        }
    }

    /// The pmf-averaged problem of a random delay: the reduction of each
    /// delay d, its stage weights, mse weight and constants weighted by
    /// P(d) (over the longest horizon of stages).
    fn averaged(system: &System, pmf: &[(usize, f64)]) -> Result<NcsProblem> {
        let per: Vec<(f64, NcsProblem)> = pmf
            .iter()
            .map(|&(d, p)| Ok((p, NcsProblem::new(&system.with_delay(d))?)))
            .collect::<Result<_>>()?;
        let stages = per.iter().map(|(_, n)| n.trigger.stages).max().unwrap_or(1);
        let n = system.n();
        let mut out = per
            .iter()
            .max_by_key(|(_, x)| x.trigger.stages)
            .map(|(_, x)| x.clone())
            .ok_or_else(|| Error::param("delay_pmf", "{}", "give at least one delay"))?;
        let mut weights = vec![Matrix::zeros(n, n); stages];
        let mut mse_w = Matrix::zeros(n, n);
        let (mut c, mut mc) = (0.0, 0.0);
        for (p, x) in &per {
            for (k, w) in weights.iter_mut().enumerate().take(x.trigger.stages) {
                *w = &*w + x.trigger.m(k) * faer::Scale(*p);
            }
            mse_w = &mse_w + &x.trigger.mse_weight * faer::Scale(*p);
            c += p * x.constant;
            mc += p * x.mse_constant;
        }
        out.trigger.weights = StageWeights::Sequence(weights);
        out.trigger.mse_weight = mse_w;
        out.constant = c;
        out.mse_constant = mc;
        Ok(out)
    }

    /// The same plant on a channel that loses each sent packet with
    /// probability p, acknowledged: the triggering problem's loss
    /// ([`TriggerProblem::with_loss`]); the constants do not depend on it.
    pub fn with_loss(&self, p: f64) -> Result<NcsProblem> {
        Ok(NcsProblem {
            trigger: self.trigger.with_loss(p)?,
            ..self.clone()
        })
    }

    /// Stationary stage weight M = (A^τ)'Γ A^τ with the DARE's Γ.
    pub fn stationary_weight(&self) -> Result<Matrix> {
        Ok(stationary_reduction(&self.system)?.weight)
    }
}
