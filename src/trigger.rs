//! The abstract event-triggering problem of MODEL.md §5, independent of
//! LQG: error dynamics A, noise W, stage weights M_k, K stages, the
//! distribution of η_0 and the channel's acknowledged loss.
//!
//! ```text
//! minimise E Σ_{k=0}^{K−1} [ θ δ_k + (1−δ_k) η_k' M_k η_k ]
//! s.t.     η_{k+1} = (1−δ_k) A η_k + w_k,   w_k ~ N(0, W)
//! ```
//!
//! [`TriggerProblem`] is what the solver crate consumes; a plant's instance
//! is built by [`crate::problem::NcsProblem`]; a config's `[trigger]` table
//! is a [`TriggerSpec`].

use crate::error::{Error, Result};
use crate::linalg::{check_psd, check_shape, from_rows, to_rows, Matrix};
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
    pub(crate) a: Matrix,
    /// Noise covariance W (n×n, PSD).
    pub(crate) w: Matrix,
    /// Stage weights M_k.
    pub(crate) weights: StageWeights,
    /// Number of stages K (decisions k = 0..K−1).
    pub(crate) stages: usize,
    /// Covariance of η_0 (all zeros: η_0 = 0).
    pub(crate) eta0_cov: Matrix,
    /// Weight E of the "mse" functional E Σ (1−δ_k) η_k'Eη_k (identity for
    /// abstract problems, (A^τ)'A^τ for a plant).
    pub(crate) mse_weight: Matrix,
    /// Probability that a sent packet is lost (i.i.d.), the sensor learning
    /// it at once (acknowledgements): the error restarts only on delivery.
    /// 0 is the paper's channel. See docs/channel.md.
    pub(crate) loss: f64,
}

impl TriggerProblem {
    /// Error dynamics A (n×n).
    pub fn a(&self) -> &Matrix {
        &self.a
    }
    /// Noise covariance W (n×n, PSD).
    pub fn w(&self) -> &Matrix {
        &self.w
    }
    /// The stage weights M_k (one constant, or one per stage).
    pub fn weights(&self) -> &StageWeights {
        &self.weights
    }
    /// Number of stages K (decisions k = 0..K−1).
    pub fn stages(&self) -> usize {
        self.stages
    }
    /// Covariance of η_0 (all zeros: η_0 = 0).
    pub fn eta0_cov(&self) -> &Matrix {
        &self.eta0_cov
    }
    /// Weight E of the "mse" functional E Σ (1−δ_k) η_k'Eη_k.
    pub fn mse_weight(&self) -> &Matrix {
        &self.mse_weight
    }
    /// Probability that a sent packet is lost (acknowledged, i.i.d.).
    pub fn loss(&self) -> f64 {
        self.loss
    }
    /// A copy with K stages (the first K weights of a sequence, the constant
    /// weight otherwise); K ≥ 1, and at most the sequence's length.
    pub fn with_stages(&self, stages: usize) -> Result<TriggerProblem> {
        let have = match &self.weights {
            StageWeights::Constant(_) => usize::MAX,
            StageWeights::Sequence(v) => v.len(),
        };
        if stages == 0 || stages > have {
            return Err(Error::param(
                "stages",
                stages,
                "must be at least 1 and at most the number of stage weights",
            ));
        }
        let weights = match &self.weights {
            StageWeights::Constant(m) => StageWeights::Constant(m.clone()),
            StageWeights::Sequence(v) => StageWeights::Sequence(v[..stages].to_vec()),
        };
        Ok(TriggerProblem {
            weights,
            stages,
            ..self.clone()
        })
    }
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
    /// The problem of the coordinates z₁ = P₁η when η = L₁z₁ + L₂z₂ and
    /// span(L₂) is a subspace that A maps into itself and no stage weight
    /// sees (M_k L₂ = 0): MODEL.md §5b's exact reduction. z₁ then evolves
    /// on its own, z₁' = (P₁AL₁)z₁ + P₁w, and every stage cost depends on
    /// z₁ alone (L₁'M_kL₁), so the cost and the sends of any policy that
    /// reads z₁ are those of this smaller problem. The mse weight becomes
    /// L₁'EL₁: the part of the mse that z₁ carries (the solver adds z₂'s).
    /// `p1` is r×n, `l1` n×r with P₁L₁ = I; the caller guarantees the
    /// invariance (this is not checked here).
    pub fn restricted(&self, p1: &Matrix, l1: &Matrix) -> TriggerProblem {
        let sym = crate::linalg::symmetrize;
        let weights = match &self.weights {
            StageWeights::Constant(m) => StageWeights::Constant(sym(&(l1.transpose() * m * l1))),
            StageWeights::Sequence(v) => {
                StageWeights::Sequence(v.iter().map(|m| sym(&(l1.transpose() * m * l1))).collect())
            }
        };
        TriggerProblem {
            a: p1 * &self.a * l1,
            w: sym(&(p1 * &self.w * p1.transpose())),
            weights,
            stages: self.stages,
            eta0_cov: sym(&(p1 * &self.eta0_cov * p1.transpose())),
            mse_weight: sym(&(l1.transpose() * &self.mse_weight * l1)),
            loss: self.loss,
        }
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
