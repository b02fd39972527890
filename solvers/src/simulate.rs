//! One policy's Monte Carlo on a channel, as `simulate` runs it and
//! Python's `voi.simulate` returns it: the rule, which problem it was
//! built for, and the JSON record of `simulate --json`.

use crate::compare::{build, PolicyId};
use crate::dp::SolveOptions;
use crate::error::Result;
use std::sync::atomic::AtomicBool;
use voi::montecarlo::{run_with_channel, Channel, Entry, McConfig, PolicyReport};
use voi::{NcsProblem, System};

/// A simulated policy: its report and the problem its rule was built on.
#[derive(Debug, Clone)]
pub struct Simulated {
    pub report: PolicyReport,
    /// `rule_built_for` of the JSON record.
    pub built_for: &'static str,
}

/// Simulates `id` at θ on `channel`. The optimum and the loss-aware proxy
/// are rules of the channel: built on the DP's problem of the simulated
/// channel (exact for acknowledged loss, the pmf-averaged weight for a
/// random delay). The others are the paper's rules on the configured
/// system.
pub fn simulate_policy(
    ncs: &NcsProblem,
    id: PolicyId,
    theta: f64,
    channel: &Channel,
    cfg: &McConfig,
    opts: &SolveOptions,
    cancel: &AtomicBool,
) -> Result<Simulated> {
    let system = &ncs.system;
    let for_channel = matches!(id, PolicyId::Optimal | PolicyId::VoipLossAware)
        && *channel != Channel::constant(system.delay());
    let (built_on, built_for) = if for_channel {
        let (c, model) = NcsProblem::on_channel(system, channel)?;
        let what = match model {
            voi::problem::DpModel::Exact => "the simulated channel (exact DP model)",
            voi::problem::DpModel::AveragedWeight => {
                "the simulated channel (pmf-averaged stage weight, an approximation)"
            }
        };
        (std::borrow::Cow::Owned(c), what)
    } else {
        (
            std::borrow::Cow::Borrowed(ncs),
            "the configured system (constant delay, no loss)",
        )
    };
    let rule = build(&built_on.trigger, id, theta, opts)?;
    let policy = rule.as_policy();
    let res = run_with_channel(ncs, &[Entry { policy, theta }], cfg, channel, cancel)?;
    Ok(Simulated {
        report: res.reports[0].clone(),
        built_for,
    })
}

impl Simulated {
    /// The record `simulate --json` prints; `periodic` is (period, offset)
    /// of a periodic policy.
    pub fn record(
        &self,
        system: &System,
        channel: &Channel,
        seed: u64,
        periodic: Option<(usize, usize)>,
    ) -> serde_json::Value {
        let r = &self.report;
        serde_json::json!({
            "policy": r.policy,
            "theta": r.theta,
            "period": periodic.map(|p| p.0),
            "offset": periodic.map(|p| p.1),
            "trials": r.trials,
            "seed": seed,
            "rate": r.rate.mean,
            "rate_se": r.rate.se,
            "mse": r.mse.mean,
            "mse_se": r.mse.se,
            "lqg_cost": r.lqg_cost.mean,
            "lqg_cost_se": r.lqg_cost.se,
            "total_cost": r.total_cost.mean,
            "total_cost_se": r.total_cost.se,
            "ci95": {
                "rate": [r.rate.ci_low, r.rate.ci_high],
                "mse": [r.mse.ci_low, r.mse.ci_high],
                "lqg_cost": [r.lqg_cost.ci_low, r.lqg_cost.ci_high],
                "total_cost": [r.total_cost.ci_low, r.total_cost.ci_high],
            },
            "delay": system.delay(),
            "horizon": system.horizon(),
            "system": system.spec(),
            "channel": channel,
            "rule_built_for": self.built_for,
            "version": voi::VERSION,
        })
    }
}
