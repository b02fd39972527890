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

use crate::error::{Error, Result};
use crate::linalg::{
    all_finite, check_psd, check_shape, from_rows, mat_pow, to_rows, trace, trace_prod, Matrix,
};
use crate::lqg::{dare_of, Lqg};
use crate::model::System;
use serde::{Deserialize, Serialize};

/// Stage weight of the triggering problem.
#[derive(Debug, Clone)]
pub enum StageWeights {
    /// One matrix for every stage (time-invariant problem).
    Constant(Matrix),
    /// M_k for k = 0..K−1.
    Sequence(Vec<Matrix>),
}

/// The abstract event-triggering problem of MODEL.md §5.
#[derive(Debug, Clone)]
pub struct TriggerProblem {
    /// Error dynamics A (n×n).
    pub a: Matrix,
    /// Noise covariance W (n×n, PSD).
    pub w: Matrix,
    /// Stage weights M_k.
    pub weights: StageWeights,
    /// Number of stages K (decisions k = 0..K−1).
    pub stages: usize,
    /// Covariance of η_0 (all zeros: η_0 = 0).
    pub eta0_cov: Matrix,
    /// Weight E of the "mse" functional E Σ (1−δ_k) η_k'Eη_k (identity for
    /// abstract problems, (A^τ)'A^τ for a plant).
    pub mse_weight: Matrix,
    /// Probability that a sent packet is lost (i.i.d.), the sensor learning
    /// it at once (acknowledgements): the error restarts only on delivery.
    /// 0 is the paper's channel. See docs/channel.md.
    pub loss: f64,
}

impl TriggerProblem {
    /// State dimension n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Stage weight M_k.
    pub fn m(&self, k: usize) -> &Matrix {
        match &self.weights {
            StageWeights::Constant(m) => m,
            StageWeights::Sequence(v) => &v[k],
        }
    }
    /// True when η_0 = 0.
    pub fn eta0_is_zero(&self) -> bool {
        crate::linalg::max_abs(&self.eta0_cov) == 0.0
    }
    /// Unconditional covariance of η_k for a sensor that never sent:
    /// A^k Cov(η_0) A^k' + Σ_k, for k = 0..=K.
    pub fn never_sent_covariances(&self) -> Vec<Matrix> {
        let mut out = Vec::with_capacity(self.stages + 1);
        let mut c = self.eta0_cov.clone();
        for _ in 0..=self.stages {
            out.push(c.clone());
            c = &self.a * &c * self.a.transpose() + &self.w;
        }
        out
    }
    /// Σ_j = Σ_{r<j} A^r W A^r' for j = 0..=jmax: the covariance of η after
    /// j steps without a send, starting from a send.
    pub fn sigmas(&self, jmax: usize) -> Vec<Matrix> {
        sigma_sequence(&self.a, &self.w, jmax)
    }
    /// A copy with i.i.d. packet loss `p` (acknowledged), checked.
    pub fn with_loss(&self, p: f64) -> Result<TriggerProblem> {
        check_loss(p)?;
        Ok(TriggerProblem {
            loss: p,
            ..self.clone()
        })
    }
    /// A copy with one constant stage weight, for a stationary solve.
    pub fn with_constant_weight(&self, m: Matrix) -> TriggerProblem {
        TriggerProblem {
            weights: StageWeights::Constant(m),
            ..self.clone()
        }
    }
}

/// A loss probability must lie in [0, 1): with certain loss no packet
/// ever arrives and sending is pointless.
pub fn check_loss(p: f64) -> Result<()> {
    if p.is_finite() && (0.0..1.0).contains(&p) {
        Ok(())
    } else {
        Err(Error::param(
            "loss",
            p,
            "must be a probability in [0, 1) (1 would lose every packet)",
        ))
    }
}

/// Σ_j = Σ_{r=0}^{j−1} A^r W A^r' for j = 0..=jmax.
pub fn sigma_sequence(a: &Matrix, w: &Matrix, jmax: usize) -> Vec<Matrix> {
    let n = a.nrows();
    let mut out = Vec::with_capacity(jmax + 1);
    let mut s = Matrix::zeros(n, n);
    out.push(s.clone());
    for _ in 0..jmax {
        s = a * &s * a.transpose() + w;
        out.push(s.clone());
    }
    out
}

/// The `[trigger]` table of a config (unchecked).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TriggerSpec {
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    #[serde(rename = "W")]
    pub w: Vec<Vec<f64>>,
    /// Constant stage weight M.
    #[serde(rename = "M")]
    pub m: Vec<Vec<f64>>,
    /// Number of stages K (ignored by stationary solves).
    pub stages: i64,
    /// Covariance of η_0; default zero (η_0 = 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta0_cov: Option<Vec<Vec<f64>>>,
}

impl TriggerSpec {
    /// Validates into a [`TriggerProblem`].
    pub fn check(&self) -> Result<TriggerProblem> {
        let a = from_rows("A", &self.a)?;
        let n = a.nrows();
        check_shape("A", &a, n, n)?;
        let w = from_rows("W", &self.w)?;
        check_shape("W", &w, n, n)?;
        let m = from_rows("M", &self.m)?;
        check_shape("M", &m, n, n)?;
        let eta0 = match &self.eta0_cov {
            Some(r) => from_rows("eta0_cov", r)?,
            None => Matrix::zeros(n, n),
        };
        check_shape("eta0_cov", &eta0, n, n)?;
        check_psd("W", &w)?;
        check_psd("M", &m)?;
        check_psd("eta0_cov", &eta0)?;
        if self.stages < 1 {
            return Err(Error::param("stages", self.stages, "must be at least 1"));
        }
        Ok(TriggerProblem {
            a,
            w,
            weights: StageWeights::Constant(m),
            stages: self.stages as usize,
            eta0_cov: eta0,
            mse_weight: crate::linalg::eye(n),
            loss: 0.0,
        })
    }
}

impl TriggerProblem {
    /// The spec of a constant-weight problem (for provenance records).
    pub fn spec(&self) -> Option<TriggerSpec> {
        match &self.weights {
            StageWeights::Constant(m) => Some(TriggerSpec {
                a: to_rows(&self.a),
                w: to_rows(&self.w),
                m: to_rows(m),
                stages: self.stages as i64,
                eta0_cov: Some(to_rows(&self.eta0_cov)),
            }),
            StageWeights::Sequence(_) => None,
        }
    }
}

/// The four reported figures of MODEL.md §2, normalised by T+1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub rate: f64,
    pub mse: f64,
    pub lqg_cost: f64,
    pub total_cost: f64,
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

impl NcsProblem {
    /// Builds the reduction of MODEL.md §4.
    pub fn new(system: &System) -> Result<NcsProblem> {
        let lqg = Lqg::finite_horizon(system)?;
        let t = system.horizon;
        let tau = system.delay;
        let a_tau = mat_pow(&system.a, tau);
        if !all_finite(&a_tau) {
            return Err(Error::Overflow {
                what: "A^τ".into(),
                stage: tau,
            });
        }
        let sigma = sigma_sequence(&system.a, &system.w, tau.max(t + 1));
        if let Some(j) = sigma.iter().position(|s| !all_finite(s)) {
            return Err(Error::Overflow {
                what: "noise covariance Σ_j".into(),
                stage: j,
            });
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

    /// Stationary stage weight M = (A^τ)'Γ A^τ with the DARE's Γ.
    pub fn stationary_weight(&self) -> Result<Matrix> {
        let d = dare_of(&self.system)?;
        Ok(crate::linalg::symmetrize(
            &(self.a_tau.transpose() * &d.gamma * &self.a_tau),
        ))
    }
}
