//! Validation as a library capability: the grid's valuation of each
//! policy of a [`Comparison`] against a Monte Carlo of the same rules on
//! the abstract triggering problem ([`voi::montecarlo::trigger`]: the
//! conditional-expectation stage cost, common random numbers).
//!
//! For each policy and each reported figure (Ψ, rate, mse) it gives the
//! grid's value, the Monte Carlo estimate with its standard error, and
//! z = (DP − MC)/se; for each policy after the first, the same for its
//! gap to the first policy (usually the optimum), from the paired
//! per-trial differences, whose standard error is far smaller than
//! either cost's. A check has power against an error e only when its se
//! is well below e: [`Validation::max_se_relative`] says what a run could
//! see.

use crate::compare::{Comparison, PolicyId, Target};
use crate::error::Result;
use crate::evaluation::Evaluation;
use std::sync::atomic::AtomicBool;
use voi::montecarlo::{trigger, Entry, Estimate, McConfig};
use voi::Metrics;

/// One figure: the grid's value and the Monte Carlo's estimate of it.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Agreement {
    pub dp: f64,
    pub mc: Estimate,
}

impl Agreement {
    /// (DP − MC)/se; 0 when a figure that the rule fixes (a schedule's
    /// rate) is equal in both up to rounding, ±∞ when it differs.
    pub fn z(&self) -> f64 {
        let diff = self.dp - self.mc.mean;
        // A figure the rule fixes has a se of rounding only.
        if self.mc.se > 1e-12 * self.mc.mean.abs() {
            diff / self.mc.se
        } else if diff.abs() <= 1e-9 * (self.dp.abs() + self.mc.mean.abs()) {
            0.0
        } else {
            diff.signum() * f64::INFINITY
        }
    }
    /// (DP − MC)/|MC|.
    pub fn relative(&self) -> f64 {
        (self.dp - self.mc.mean) / self.mc.mean.abs()
    }
    /// The standard error relative to the figure, se/|MC|.
    pub fn se_relative(&self) -> f64 {
        self.mc.se / self.mc.mean.abs()
    }
}

/// The figures of one policy.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PolicyAgreement {
    #[serde(skip)]
    pub policy: PolicyId,
    /// The rule's name (with its parameters, e.g. `periodic:3`).
    pub name: String,
    /// True for a (k, η)-feedback rule, valued on the grid; false for a
    /// schedule-only rule, valued exactly by the schedule recursion (no
    /// grid error: its check tests the Monte Carlo).
    pub on_grid: bool,
    pub total_cost: Agreement,
    pub rate: Agreement,
    pub mse: Agreement,
    /// Ψ − θ·rate.
    pub lqg_cost: Agreement,
    /// Ψ of this policy minus Ψ of the first one, paired (None for the
    /// first).
    pub gap: Option<Agreement>,
}

impl PolicyAgreement {
    /// The largest |z| of its figures (and of its gap).
    pub fn max_abs_z(&self) -> f64 {
        let mut z = [self.total_cost, self.rate, self.mse]
            .iter()
            .map(|a| a.z().abs())
            .fold(0.0, f64::max);
        if let Some(g) = &self.gap {
            z = z.max(g.z().abs());
        }
        z
    }
}

/// The grid's valuations of a comparison against one Monte Carlo run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Validation {
    pub theta: f64,
    pub trials: usize,
    pub seed: u64,
    pub policies: Vec<PolicyAgreement>,
}

impl Validation {
    /// The largest |z| over every policy and figure.
    pub fn max_abs_z(&self) -> f64 {
        self.policies
            .iter()
            .map(PolicyAgreement::max_abs_z)
            .fold(0.0, f64::max)
    }
    /// True when every |z| is at most `z` (3 is the project's rule).
    pub fn agrees(&self, z: f64) -> bool {
        self.max_abs_z() <= z
    }
    /// The largest se of Ψ relative to Ψ over the policies: the smallest
    /// relative error in Ψ this run could have seen is a few times it.
    pub fn max_se_relative(&self) -> f64 {
        self.policies
            .iter()
            .map(|p| p.total_cost.se_relative())
            .fold(0.0, f64::max)
    }
    /// [`Validation::max_se_relative`] over the rules valued on the grid
    /// (0 when there are none).
    pub fn max_se_relative_on_grid(&self) -> f64 {
        self.policies
            .iter()
            .filter(|p| p.on_grid)
            .map(|p| p.total_cost.se_relative())
            .fold(0.0, f64::max)
    }
    /// The agreement of `policy`, if it was compared.
    pub fn get(&self, policy: PolicyId) -> Option<&PolicyAgreement> {
        self.policies.iter().find(|p| p.policy == policy)
    }
}

/// Runs the rules of `cmp` (built on `target`'s problem at `cmp.theta`)
/// in a Monte Carlo of the triggering problem and sets each figure beside
/// the grid's. Every rule is charged `cmp.theta` per send.
pub fn validate(
    target: &Target,
    cmp: &Comparison,
    cfg: &McConfig,
    cancel: &AtomicBool,
) -> Result<Validation> {
    let theta = cmp.theta;
    let entries: Vec<Entry> = cmp
        .results
        .iter()
        .map(|c| Entry {
            policy: c.rule.as_policy(),
            theta,
        })
        .collect();
    let run = trigger::run(target.trigger(), &entries, cfg, cancel)?;
    let metrics = |t: &trigger::Totals| {
        target.metrics(
            theta,
            &Evaluation {
                cost: t[0],
                sends: t[1],
                mse_part: t[2],
            },
        )
    };
    let policies = cmp
        .results
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let gap = (i > 0).then(|| Agreement {
                dp: c.metrics.total_cost - cmp.results[0].metrics.total_cost,
                mc: run.paired(i, 0, |t| metrics(t).total_cost),
            });
            // One figure of the grid's metrics against the same figure
            // of each trial's.
            let agree = |f: fn(&Metrics) -> f64| Agreement {
                dp: f(&c.metrics),
                mc: run.estimate(i, |t| f(&metrics(t))),
            };
            PolicyAgreement {
                policy: c.policy,
                name: c.rule.as_policy().name(),
                on_grid: c.rule.as_policy().kind() == voi::policy::PolicyKind::StateFeedback,
                total_cost: agree(|m| m.total_cost),
                rate: agree(|m| m.rate),
                mse: agree(|m| m.mse),
                lqg_cost: agree(|m| m.lqg_cost),
                gap,
            }
        })
        .collect();
    Ok(Validation {
        theta,
        trials: cfg.trials,
        seed: cfg.seed,
        policies,
    })
}
