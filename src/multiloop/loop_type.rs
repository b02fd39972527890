//! One kind of loop: its matrices and its stationary reduction.

use super::*;
use crate::error::{Error, Result};
use crate::linalg::{mat_pow, psd_factor, symmetrize, to_row_major, Matrix};
use crate::model::System;
use crate::problem::{StageWeights, TriggerProblem};
use faer::Mat;

/// One kind of loop: the matrices its loops share.
#[derive(Debug, Clone)]
pub struct LoopType {
    /// State dimension n.
    pub n: usize,
    /// A, row-major n×n.
    pub a: Vec<f64>,
    /// W, row-major.
    pub w: Vec<f64>,
    /// S with S S' = W (symmetric PSD factor), row-major.
    pub w_factor: Vec<f64>,
    /// M = (A^τ)'Γ A^τ, row-major.
    pub m: Vec<f64>,
    /// tr(P W) + tr(Γ Σ_τ): the policy-independent cost per step.
    pub constant: f64,
    /// Delay τ.
    pub tau: usize,
    /// Spectral radius of A (< 1: stable open loop).
    pub spectral_radius: f64,
}

pub(super) fn from_row_major(n: usize, v: &[f64]) -> Matrix {
    Mat::from_fn(n, n, |i, j| v[i * n + j])
}

impl LoopType {
    /// The stationary loop type of a system (DARE of (A, B, Q, R); W; τ).
    /// The horizon, Qf and R0 of the system are not used.
    pub fn from_system(sys: &System) -> Result<LoopType> {
        let n = sys.n();
        if n == 0 || n > MAX_DIM {
            return Err(Error::param(
                "state dimension",
                n,
                &format!("the multi-loop simulator supports n = 1 to {MAX_DIM}"),
            ));
        }
        let tau = sys.delay;
        let crate::problem::StationaryReduction {
            weight: m,
            constant,
            ..
        } = crate::problem::stationary_reduction(sys)?;
        let m_rm = to_row_major(&m);
        if !constant.is_finite() || m_rm.iter().any(|x| !x.is_finite()) {
            return Err(Error::Overflow {
                what: "stage weight M = (A^τ)'Γ A^τ".into(),
                stage: tau,
            });
        }
        let s = psd_factor("W", &sys.w)?;
        let spectral_radius = sys
            .a
            .eigenvalues()
            .map_err(|_| Error::Eigen { field: "A".into() })?
            .iter()
            .map(|l| l.re.hypot(l.im))
            .fold(0.0, f64::max);
        Ok(LoopType {
            n,
            a: to_row_major(&sys.a),
            w: to_row_major(&sys.w),
            w_factor: to_row_major(&s),
            m: m_rm,
            constant,
            tau,
            spectral_radius,
        })
    }

    /// The stationary triggering problem of this type (constant weight M,
    /// η_0 = 0), for the solvers.
    pub fn trigger_problem(&self) -> TriggerProblem {
        let n = self.n;
        let a = from_row_major(n, &self.a);
        let a_tau = mat_pow(&a, self.tau);
        TriggerProblem {
            a,
            w: from_row_major(n, &self.w),
            weights: StageWeights::Constant(from_row_major(n, &self.m)),
            stages: 1,
            eta0_cov: Matrix::zeros(n, n),
            mse_weight: symmetrize(&(a_tau.transpose() * &a_tau)),
            loss: 0.0,
        }
    }

    /// tr(M Σ_a) for a = 0..=amax: the AoI score after a steps without a
    /// delivery.
    pub fn aoi_scores(&self, amax: usize) -> Vec<f64> {
        let mut t = AoiTable::new(self);
        while t.values.len() <= amax {
            t.extend(self);
        }
        t.values
    }
}
