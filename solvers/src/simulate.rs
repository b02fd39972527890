//! One policy's Monte Carlo on a channel, as `simulate` runs it and
//! Python's `voi.simulate` returns it: the rule, which problem it was
//! built for, and its figures as a [`Record`] (data; the front ends
//! serialise it).

use crate::dp::{self, SolveOptions, SolveParams};
use crate::error::Result;
use crate::policies::{BuiltFor, Context, GridSizing, PolicyId};
use std::sync::atomic::AtomicBool;
use voi::montecarlo::{run_with_channel, Channel, Entry, McConfig, PolicyReport};
use voi::problem::TriggerProblem;
use voi::{NcsProblem, System};

/// A simulated policy: its report and the problem its rule was built on.
#[derive(Debug, Clone)]
pub struct Simulated {
    pub report: PolicyReport,
    /// The policy simulated.
    pub policy: PolicyId,
    /// The problem its rule was built on (`rule_built_for` of the JSON
    /// record, [`BuiltFor::describe`]).
    pub built_for: BuiltFor,
    /// The tuned proxy's θ′ (`threshold` of the record), for
    /// [`PolicyId::VoipTuned`].
    pub threshold: Option<f64>,
}

/// How long a run may be estimated to take before [`simulate_policy`]
/// refuses it, and what it says of a long one.
#[derive(Debug, Clone, Copy)]
pub struct TimeLimit {
    /// Refuse a run estimated to take longer than this many seconds.
    pub max_seconds: f64,
    /// Hand the estimate, in words, to `say` when it is longer than this
    /// many seconds (before the run starts).
    pub say_above: f64,
    pub say: fn(&str),
}

/// The trials of the pilot that times a long run: 1 % of the run (so it
/// costs at most that), at least 1000, at most 10 000; runs of fewer than
/// [`PILOT_FROM`] trials are not timed.
fn pilot_trials(trials: usize) -> usize {
    (trials / 100).clamp(1000, 10_000)
}

/// The solver settings of `policy`'s rule at θ (only the optimum's rule
/// needs a grid): for the optimum, `dp_solve`'s grid and grade for the
/// grids' dimension where not given ([`dp::grid_and_grade_for`]), and so
/// for the tuned proxy where a grid holds the problem; for the others the
/// given ones or the defaults ([`dp::DEFAULT_GRID`], uniform), checked all
/// the same.
pub fn rule_options(
    problem: &TriggerProblem,
    policy: PolicyId,
    theta: f64,
    params: SolveParams,
    grid: Option<usize>,
    grade: Option<f64>,
) -> Result<SolveOptions> {
    let given = (grid.unwrap_or(dp::DEFAULT_GRID), grade.unwrap_or(0.0));
    let sized = || dp::grid_and_grade_for(problem, theta, &params, grid, grade);
    let (grid, grade) = match policy.def().grid_sizing() {
        GridSizing::ForDimension => sized()?,
        GridSizing::ForDimensionIfHeld => match sized() {
            Err(crate::SolverError::DimensionTooLarge { .. }) => given,
            r => r?,
        },
        GridSizing::Given => given,
    };
    SolveParams {
        grid,
        grade,
        ..params
    }
    .check()
}

pub use crate::tuned::{TUNE_SEED, TUNE_TRIALS};

/// Runs with at least this many trials are timed by a pilot first.
pub const PILOT_FROM: usize = 100_000;

/// A duration in words: seconds, minutes, hours, days or years.
pub fn human_duration(seconds: f64) -> String {
    match seconds {
        s if s < 120.0 => format!("{s:.0} s"),
        s if s < 7200.0 => format!("{:.0} min", s / 60.0),
        s if s < 172_800.0 => format!("{:.1} h", s / 3600.0),
        s if s < 3.0e7 => format!("{:.0} days", s / 86_400.0),
        s => format!("{:.2e} years", s / 3.156e7),
    }
}

/// Simulates `id` at θ on `channel`. The optimum and the loss-aware proxy
/// are rules of the channel: built on the DP's problem of the simulated
/// channel (exact for acknowledged loss, the pmf-averaged weight for a
/// random delay). The others are the paper's rules on the configured
/// system.
///
/// With `limit`, a run of at least [`PILOT_FROM`] trials is timed first by
/// a pilot of 1 % of its trials (the run's own first trials, so the
/// numbers do not change) and refused, with the estimate, when it would
/// take longer than `limit.max_seconds`.
// The problem, the rule, the channel, the run and its control: each a
// different thing, none a default of another.
#[allow(clippy::too_many_arguments)]
pub fn simulate_policy(
    ncs: &NcsProblem,
    id: PolicyId,
    theta: f64,
    channel: &Channel,
    cfg: &McConfig,
    opts: &SolveOptions,
    cancel: &AtomicBool,
    limit: Option<TimeLimit>,
) -> Result<Simulated> {
    // Before the rule's solve: trials whose results would not fit in memory.
    voi::montecarlo::check_trials(cfg.trials, 1)?;
    let system = &ncs.system;
    let def = id.def();
    let for_channel = def.built_for_channel() && *channel != Channel::constant(system.delay());
    let (built_on, built_for) = if for_channel {
        let (c, model) = NcsProblem::on_channel(system, channel)?;
        (std::borrow::Cow::Owned(c), BuiltFor::Channel(model))
    } else {
        (std::borrow::Cow::Borrowed(ncs), BuiltFor::Configured)
    };
    voi::policy::check_theta(theta)?;
    let built = match def.build(&Context::alone(id, &built_on.trigger, theta, opts)) {
        // Beyond the grid, the policy's own way if it has one.
        Err(e @ crate::SolverError::DimensionTooLarge { .. }) => {
            match def.beyond_grid(ncs, theta, channel, cfg, cancel) {
                Some(b) => b?,
                None => return Err(e),
            }
        }
        r => r?,
    };
    let rule = built.rule;
    let policy = rule.as_policy();
    let entries = [Entry { policy, theta }];
    if let Some(limit) = limit.filter(|_| cfg.trials >= PILOT_FROM) {
        let pilot = McConfig {
            trials: pilot_trials(cfg.trials),
            ..*cfg
        };
        let start = std::time::Instant::now();
        run_with_channel(ncs, &entries, &pilot, channel, cancel)?;
        let took = start.elapsed().as_secs_f64();
        let estimate = took * cfg.trials as f64 / pilot.trials as f64;
        if estimate > limit.max_seconds {
            return Err(voi::Error::param(
                "trials",
                cfg.trials,
                &format!(
                    "the run would take about {} (a pilot of {} trials took {took:.3} s), more than the limit of {}; run fewer trials (or several runs with different seeds, pooled)",
                    human_duration(estimate),
                    pilot.trials,
                    human_duration(limit.max_seconds)
                ),
            )
            .into());
        }
        if estimate > limit.say_above {
            (limit.say)(&format!(
                "about {} for {} trials (a pilot of {} took {took:.3} s); Ctrl-C stops it",
                human_duration(estimate),
                cfg.trials,
                pilot.trials
            ));
        }
    }
    let res = run_with_channel(ncs, &entries, cfg, channel, cancel)?;
    let threshold = built.search.map(|s| s.threshold);
    Ok(Simulated {
        report: res.reports[0].clone(),
        policy: id,
        built_for,
        threshold,
    })
}

/// One simulated policy's figures as data: what `simulate --json` prints
/// and Python's `voi.simulate` returns (one dict), through
/// [`Record::json`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct Record {
    /// The label that names the rule alone ([`PolicyId::label_for`]).
    pub policy: String,
    pub theta: f64,
    /// The period and offset of a periodic schedule.
    pub period: Option<usize>,
    pub offset: Option<usize>,
    pub trials: usize,
    pub seed: u64,
    pub rate: f64,
    pub rate_se: f64,
    pub mse: f64,
    pub mse_se: f64,
    pub lqg_cost: f64,
    pub lqg_cost_se: f64,
    pub total_cost: f64,
    pub total_cost_se: f64,
    /// The 95 % confidence intervals, [low, high] each.
    pub ci95: Ci95,
    pub delay: usize,
    pub horizon: usize,
    pub system: voi::model::SystemSpec,
    /// The channel simulated, in its inputs' words ([`channel_words`]).
    pub channel: serde_json::Value,
    /// [`BuiltFor::describe`] of the rule.
    pub rule_built_for: &'static str,
    /// The tuned proxy's θ′ (absent for the other policies).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
    pub version: &'static str,
}

/// The 95 % confidence intervals of a [`Record`].
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Ci95 {
    pub rate: [f64; 2],
    pub mse: [f64; 2],
    pub lqg_cost: [f64; 2],
    pub total_cost: [f64; 2],
}

impl Record {
    /// As JSON, keys in the order of their names (every object of it, as
    /// serde_json orders a map): the record of `simulate --json`.
    pub fn json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// The channel in the words its inputs use, so that the echo can be
/// given back as the input (Python's `channel=`): `delay_pmf` as
/// (delay, probability) pairs, `loss` the i.i.d. loss probability (null
/// without it), `gilbert_elliott` with its four keys (only for bursts) and
/// `acks`.
pub fn channel_words(channel: &Channel) -> serde_json::Value {
    use serde_json::json;
    use voi::montecarlo::Loss;
    let pmf: Vec<serde_json::Value> = channel.delay.iter().map(|&(d, p)| json!([d, p])).collect();
    let mut words = json!({
        "acks": channel.acks,
        "delay_pmf": pmf,
        "loss": serde_json::Value::Null,
    });
    match channel.loss {
        Loss::None => {}
        Loss::Bernoulli(p) => words["loss"] = json!(p),
        Loss::GilbertElliott {
            p_gb,
            p_bg,
            loss_good,
            loss_bad,
        } => {
            words["gilbert_elliott"] = json!({
                "p_gb": p_gb,
                "p_bg": p_bg,
                "loss_good": loss_good,
                "loss_bad": loss_bad,
            })
        }
    }
    words
}

impl Simulated {
    /// This simulation's [`Record`].
    pub fn record(&self, system: &System, channel: &Channel, seed: u64) -> Record {
        let r = &self.report;
        let periodic = self.policy.schedule();
        let channel_json = channel_words(channel);
        let ci = |e: &voi::montecarlo::Estimate| [e.ci_low, e.ci_high];
        Record {
            // Periodic with its period (and a non-zero offset), a rule of
            // the channel's problem by its name there: as `compare` and
            // the studies label it.
            policy: self.policy.label_for(self.built_for),
            theta: r.theta,
            period: periodic.map(|p| p.0),
            offset: periodic.map(|p| p.1),
            trials: r.trials,
            seed,
            rate: r.rate.mean,
            rate_se: r.rate.se,
            mse: r.mse.mean,
            mse_se: r.mse.se,
            lqg_cost: r.lqg_cost.mean,
            lqg_cost_se: r.lqg_cost.se,
            total_cost: r.total_cost.mean,
            total_cost_se: r.total_cost.se,
            ci95: Ci95 {
                rate: ci(&r.rate),
                mse: ci(&r.mse),
                lqg_cost: ci(&r.lqg_cost),
                total_cost: ci(&r.total_cost),
            },
            delay: system.delay(),
            horizon: system.horizon(),
            system: system.spec(),
            channel: channel_json,
            rule_built_for: self.built_for.describe(),
            threshold: self.threshold,
            version: voi::VERSION,
        }
    }
}
