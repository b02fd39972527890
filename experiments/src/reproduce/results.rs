//! The results of the `reproduce` experiment: the DP and Monte Carlo
//! points, the rows of the tables, the computed checks, the summary, and
//! how numbers and policies are written.

use crate::CliError;
use serde::Serialize;
use voi::montecarlo::{Estimate, PolicyReport};
use voi::policy::Policy;
use voi::Metrics;
use voi_solvers::{Comparison, PolicyId};

/// Palette slots, the same policy in the same colour in every figure.
pub(crate) const C_OPT: usize = 0;
pub(crate) const C_VOIP: usize = 1;
pub(crate) const C_AOI: usize = 2;
pub(crate) const C_PER: usize = 3;
pub(crate) const C_AGE: usize = 4;

/// DP values of one policy at one θ.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
pub struct DpPoint {
    pub rate: f64,
    pub mse: f64,
    pub lqg_cost: f64,
    pub total_cost: f64,
}

impl From<Metrics> for DpPoint {
    fn from(m: Metrics) -> Self {
        DpPoint {
            rate: m.rate,
            mse: m.mse,
            lqg_cost: m.lqg_cost,
            total_cost: m.total_cost,
        }
    }
}

/// Monte Carlo values of one policy at one point.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
pub struct McPoint {
    pub rate: Estimate,
    pub mse: Estimate,
    pub lqg_cost: Estimate,
    pub total_cost: Estimate,
}

impl From<&PolicyReport> for McPoint {
    fn from(r: &PolicyReport) -> Self {
        McPoint {
            rate: r.rate,
            mse: r.mse,
            lqg_cost: r.lqg_cost,
            total_cost: r.total_cost,
        }
    }
}

/// One policy at one parameter: DP prediction and Monte Carlo.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub policy: String,
    /// θ (threshold policies) or the period.
    pub parameter: f64,
    pub dp: DpPoint,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mc: Option<McPoint>,
}

/// One row of the equal-rate table.
#[derive(Debug, Clone, Serialize)]
pub struct EqualRateRow {
    pub target_rate: f64,
    pub policy: String,
    /// θ found by bisection, or the interpolated period for `periodic`.
    pub parameter: f64,
    /// Whether the DP rate is within the tolerance of the target.
    pub matched: bool,
    pub dp: DpPoint,
    pub mc: McPoint,
    /// lqg_cost + θ_r · rate with θ_r the VoIP θ of this rate: one price
    /// per row, so totals differ only by control cost and rate.
    pub total_at_common_price: f64,
}

/// One row of the delay sweep.
#[derive(Debug, Clone, Serialize)]
pub struct DelayRow {
    pub tau: usize,
    pub theta: f64,
    pub policy: String,
    /// The best period for `periodic`, θ otherwise.
    pub parameter: f64,
    pub dp: DpPoint,
}

/// A computed invariant, reported with its outcome.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Check {
    pub what: String,
    pub passed: bool,
    pub detail: String,
}

/// Everything `reproduce` computed (written as summary.json).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub experiment: String,
    pub seed: u64,
    pub trials: usize,
    pub grid: usize,
    pub version: String,
    pub thetas: Vec<f64>,
    pub points: Vec<Point>,
    pub equal_rate: Vec<EqualRateRow>,
    pub delay: Vec<DelayRow>,
    pub checks: Vec<Check>,
    pub files: Vec<String>,
}

/// The θ-directory-free name of a policy at a parameter, for tables.
pub(crate) fn label(policy: &str, parameter: f64) -> String {
    if policy == "periodic" {
        format!("periodic p = {parameter}")
    } else {
        format!("{policy} θ = {parameter}")
    }
}

/// The DP results at one θ.
pub(crate) struct ThetaDp {
    pub(crate) theta: f64,
    pub(crate) opt: DpPoint,
    pub(crate) voip: DpPoint,
    pub(crate) aoi: DpPoint,
    pub(crate) age: DpPoint,
    /// The comparison they come from (its rules run in the Monte Carlo).
    pub(crate) cmp: Comparison,
}

/// The figures of `id` in a comparison.
pub(crate) fn point(cmp: &Comparison, id: PolicyId) -> Result<DpPoint, CliError> {
    cmp.metrics(id)
        .map(DpPoint::from)
        .ok_or_else(|| CliError::internal(format!("{} was not compared", id.name())))
}

/// The rule of `id` in a comparison, for a Monte Carlo.
pub(crate) fn rule(cmp: &Comparison, id: PolicyId) -> Result<&dyn Policy, CliError> {
    cmp.get(id)
        .map(|c| c.rule.as_policy())
        .ok_or_else(|| CliError::internal(format!("{} was not compared", id.name())))
}
