//! Valuing and comparing policies: the one place that knows which exact
//! recursion values which policy.
//!
//! - [`evaluate`] sends a policy to the recursion that fits it: the grid
//!   recursion of [`dp`] for (k, η)-feedback policies, the schedule
//!   recursion of [`age`] for schedule-only ones.
//! - [`compare`] values a set of policies, named by [`PolicyId`], on one
//!   problem at one θ: it solves the optimum once (when a grid is needed),
//!   values every policy on the same grids by the same recursion (so gaps
//!   are exact, QuantEcon's `DiscreteDP` style), and turns the expected
//!   totals into the reported figures once ([`Target::metrics`]). Every
//!   binary, study and test that compares policies calls it.
//! - [`compare_on_channel`] does the same on a channel's DP problem, each
//!   rule built for the problem its definition names (the channel's, or
//!   the configured system's: [`BuiltFor`]).
//!
//! A policy is defined in [`crate::policies`]; nothing here names one
//! but the optimum, which a comparison solves once for all.

use crate::age;
use crate::dp::{self, Prepared, Solution, SolveOptions};
use crate::error::{Result, SolverError};
use crate::evaluation::Evaluation;
use crate::policies::Context;
pub use crate::policies::{build, BuiltFor, PolicyId, Rule};
use std::sync::Arc;
use voi::montecarlo::Channel;
use voi::policy::{Periodic, Policy, PolicyKind};
use voi::problem::{DpModel, TriggerProblem};
use voi::{Metrics, NcsProblem, System};

/// Exact evaluation of any policy: (k, η)-feedback policies on the grid,
/// schedule-only policies exactly over the schedule.
pub fn evaluate(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    match policy.kind() {
        PolicyKind::ScheduleOnly => age::evaluate_schedule(problem, theta, policy),
        PolicyKind::StateFeedback => {
            let prep = dp::prepare(problem, theta, opts)?;
            dp::evaluate_prepared(&prep, theta, policy, opts)
        }
    }
}

/// [`evaluate`] of a (k, η)-feedback rule built on another problem than
/// `problem` (e.g. the paper's rule with the configured delay's weights,
/// valued on a random delay's averaged problem): its no-send sets need not
/// lie inside the boxes sized for `problem`'s own rules, so the boxes are
/// widened, doubling up to [`MAX_WIDENING`] times, until every boundary
/// node sends.
pub fn evaluate_widening(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    let mut scale = 1.0;
    loop {
        let o = if scale == 1.0 {
            opts.clone()
        } else {
            opts.with_larger_box(scale)?
        };
        match evaluate(problem, theta, policy, &o) {
            Err(SolverError::BoxTooSmall { .. }) if scale < MAX_WIDENING => scale *= 2.0,
            r => return r,
        }
    }
}

/// The widest boxes [`evaluate_widening`] tries, as a factor of the
/// problem's own.
pub const MAX_WIDENING: f64 = 64.0;

/// What the expected totals of the triggering problem are reported as.
#[derive(Debug, Clone, Copy)]
pub enum Target<'a> {
    /// A plant: Ψ, rate, mse and lqg cost per step (MODEL.md §2).
    Plant(&'a NcsProblem),
    /// An abstract problem: totals per stage (V_0/K).
    Abstract(&'a TriggerProblem),
}

impl<'a> Target<'a> {
    /// The triggering problem that is solved.
    pub fn trigger(&self) -> &'a TriggerProblem {
        match self {
            Target::Plant(n) => &n.trigger,
            Target::Abstract(t) => t,
        }
    }
    /// The reported figures of an evaluation at price θ.
    pub fn metrics(&self, theta: f64, ev: &Evaluation) -> Metrics {
        match self {
            Target::Plant(n) => n.metrics(theta, ev.cost, ev.sends, ev.mse_part),
            Target::Abstract(t) => {
                let k = t.stages() as f64;
                Metrics {
                    rate: ev.sends / k,
                    mse: ev.mse_part / k,
                    lqg_cost: (ev.cost - theta * ev.sends) / k,
                    total_cost: ev.cost / k,
                }
            }
        }
    }
    /// The reported total cost of an expected E V_0.
    pub fn cost_of(&self, expected: f64) -> f64 {
        match self {
            Target::Plant(n) => (n.constant + expected) / n.steps(),
            Target::Abstract(t) => expected / t.stages() as f64,
        }
    }
}

/// One policy's exact values at the comparison's θ.
#[derive(Debug, Clone)]
pub struct Compared {
    pub policy: PolicyId,
    /// The problem its rule was built on (with `policy`, its identity).
    pub built_for: BuiltFor,
    /// The expected totals of the triggering problem.
    pub evaluation: Evaluation,
    /// The reported figures (θ applied once, here); a send rate that the
    /// grid valued below zero is reported as 0 ([`Compared::rate_below_zero`]).
    pub metrics: Metrics,
    /// The send rate as the grid valued it, when that came out below zero
    /// (a rate is a probability): the policy sends more rarely than the
    /// grid resolves ([`unresolved_rate_warnings`]).
    pub rate_below_zero: Option<f64>,
    /// The built rule, for a Monte Carlo of the same policy.
    pub rule: Rule,
    /// The tuned proxy's search ([`PolicyId::VoipTuned`] only): θ′, its
    /// bracket and the valuations it took.
    pub tuned: Option<crate::tuned::Search>,
}

/// The policies of one (problem, θ), valued exactly.
#[derive(Debug, Clone)]
pub struct Comparison {
    pub theta: f64,
    /// The optimum's tables (when [`PolicyId::Optimal`] was asked for).
    pub solution: Option<Solution>,
    /// The policies in the order asked for.
    pub results: Vec<Compared>,
}

impl Compared {
    /// The label of this result ([`PolicyId::label_for`] its
    /// [`Compared::built_for`]).
    pub fn label(&self) -> String {
        self.policy.label_for(self.built_for)
    }
}

impl Comparison {
    /// The result of `policy`, if it was compared.
    pub fn get(&self, policy: PolicyId) -> Option<&Compared> {
        self.results.iter().find(|c| c.policy == policy)
    }
    /// The reported figures of `policy`, if it was compared.
    pub fn metrics(&self, policy: PolicyId) -> Option<Metrics> {
        self.get(policy).map(|c| c.metrics)
    }
    /// The optimum's reported total cost: the evaluation of its decisions,
    /// the computation its rate and mse come from (the number every output
    /// prints as the optimum's cost).
    pub fn optimal_cost(&self) -> Option<f64> {
        self.metrics(PolicyId::Optimal).map(|m| m.total_cost)
    }
    /// The solve's own E V_0 as a total cost (not the evaluation's; the
    /// two agree to the grid's resolution): what the convergence checks
    /// set against other solves (a coarser grid, larger boxes).
    pub fn backward_cost(&self, target: &Target) -> Option<f64> {
        self.solution
            .as_ref()
            .map(|s| target.cost_of(s.expected_cost))
    }
}

/// One compared policy's figures, as Python's `voi.compare` returns them
/// (one dict per record).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Record {
    pub theta: f64,
    /// The policy's label ([`PolicyId::label`]).
    pub policy: String,
    /// The period and offset of a periodic schedule.
    pub period: Option<usize>,
    pub offset: Option<usize>,
    pub total_cost: f64,
    pub rate: f64,
    pub mse: f64,
    pub lqg_cost: f64,
    /// (total_cost − optimal)/optimal, when the optimum was compared.
    pub gap: Option<f64>,
}

impl Comparison {
    /// A record per compared policy, in the order compared.
    pub fn records(&self) -> Vec<Record> {
        let optimal = self.optimal_cost();
        self.results
            .iter()
            .map(|c| {
                let m = c.metrics;
                let schedule = c.policy.schedule();
                Record {
                    theta: self.theta,
                    policy: c.label(),
                    period: schedule.map(|s| s.0),
                    offset: schedule.map(|s| s.1),
                    total_cost: m.total_cost,
                    rate: m.rate,
                    mse: m.mse,
                    lqg_cost: m.lqg_cost,
                    gap: optimal.map(|o| (m.total_cost - o) / o),
                }
            })
            .collect()
    }
}

/// Values `policies` on `target`'s problem at price θ. The grid is prepared
/// once, the optimum solved once on it, and every (k, η)-feedback policy
/// valued on those same grids; schedule-only policies by the exact
/// schedule recursion.
pub fn compare(
    target: &Target,
    theta: f64,
    policies: &[PolicyId],
    opts: &SolveOptions,
) -> Result<Comparison> {
    compare_with(target, theta, policies, opts, None)
}

/// A comparison on a channel's DP problem ([`compare_on_channel`]).
#[derive(Debug, Clone)]
pub struct OnChannel {
    /// The channel's DP problem ([`NcsProblem::on_channel`]).
    pub ncs: NcsProblem,
    /// How its values relate to the channel's.
    pub model: DpModel,
    pub comparison: Comparison,
}

/// Values `policies` at price θ on the DP problem of `channel` for
/// `system` ([`NcsProblem::on_channel`]), as [`compare`] does, each rule
/// built for the problem its definition names
/// ([`crate::policies::PolicyDef::built_for_channel`]): the optima and the
/// channel-aware rules on the channel's problem, the others (the paper's
/// VoIP) on the configured system, valued on the channel's problem (with
/// boxes widened where their no-send sets leave the channel's,
/// [`evaluate_widening`]). On the configured channel itself this is
/// [`compare`] on the configured system.
pub fn compare_on_channel(
    system: &System,
    channel: &Channel,
    theta: f64,
    policies: &[PolicyId],
    opts: &SolveOptions,
) -> Result<OnChannel> {
    if *channel == Channel::constant(system.delay()) {
        let ncs = NcsProblem::new(system)?;
        let comparison = compare(&Target::Plant(&ncs), theta, policies, opts)?;
        return Ok(OnChannel {
            ncs,
            model: DpModel::Exact,
            comparison,
        });
    }
    let (ncs, model) = NcsProblem::on_channel(system, channel)?;
    let configured = NcsProblem::new(system)?;
    let comparison = compare_with(
        &Target::Plant(&ncs),
        theta,
        policies,
        opts,
        Some((&configured.trigger, model)),
    )?;
    Ok(OnChannel {
        ncs,
        model,
        comparison,
    })
}

/// [`compare`]; with `channel` = (the configured problem, the channel's
/// model), `target` is a channel's problem and the policies not built for
/// the channel are built on the configured problem.
fn compare_with(
    target: &Target,
    theta: f64,
    policies: &[PolicyId],
    opts: &SolveOptions,
    channel: Option<(&TriggerProblem, DpModel)>,
) -> Result<Comparison> {
    let tp = target.trigger();
    voi::policy::check_theta(theta)?;
    // A θ queued behind a cancelled one stops before it prepares a grid.
    opts.check_cancel()?;
    let wants_optimal = policies.contains(&PolicyId::Optimal);
    let prep: Option<Arc<Prepared>> = if policies.iter().any(PolicyId::needs_grid) {
        Some(Arc::new(dp::prepare(tp, theta, opts)?))
    } else {
        None
    };
    let solution = match (&prep, wants_optimal) {
        (Some(p), true) => Some(dp::solve_prepared(p.clone(), theta, opts)?),
        _ => None,
    };
    let mut results: Vec<Compared> = Vec::with_capacity(policies.len());
    // The valuations a later rule may reuse: those of rules built on the
    // compared problem.
    let mut valued: Vec<(PolicyId, Evaluation)> = Vec::with_capacity(policies.len());
    for &id in policies {
        let def = id.def();
        let (built_for, on_configured) = match channel {
            Some((_, model)) if def.built_for_channel() => (BuiltFor::Channel(model), None),
            Some((configured, _)) => (BuiltFor::Configured, Some(configured)),
            None => (BuiltFor::Configured, None),
        };
        let cx = match on_configured {
            // Nothing of the channel's problem serves a rule built on
            // another one.
            Some(configured) => Context::alone(id, configured, theta, opts),
            None => Context {
                id,
                problem: tp,
                theta,
                opts,
                prepared: prep.as_ref(),
                solution: solution.as_ref(),
                earlier: &valued,
            },
        };
        let built = def.build(&cx)?;
        // A rule whose building did not value it on the compared problem
        // is valued by the recursion of its kind, on the shared grids when
        // it is a (k, η)-feedback one.
        let own = built.evaluation.filter(|_| on_configured.is_none());
        let evaluation = match own {
            Some(ev) => ev,
            None => match built.rule.as_policy().kind() {
                PolicyKind::ScheduleOnly => {
                    age::evaluate_schedule(tp, theta, built.rule.as_policy())?
                }
                PolicyKind::StateFeedback => {
                    let p = prep.as_ref().ok_or_else(|| {
                        SolverError::Core(voi::Error::param(
                            "policy",
                            id.label(),
                            "its rule is a (k, η)-feedback one, but its definition says it needs no grid (PolicyDef::needs_grid)",
                        ))
                    })?;
                    let rule = built.rule.as_policy();
                    match dp::evaluate_prepared(p, theta, rule, opts) {
                        // A rule of another problem may send outside the
                        // boxes of this one's.
                        Err(SolverError::BoxTooSmall { .. }) if on_configured.is_some() => {
                            evaluate_widening(tp, theta, rule, opts)?
                        }
                        r => r?,
                    }
                }
            },
        };
        if on_configured.is_none() {
            valued.push((id, evaluation));
        }
        let mut metrics = target.metrics(theta, &evaluation);
        let rate_below_zero = (metrics.rate < 0.0).then_some(metrics.rate);
        if rate_below_zero.is_some() {
            metrics.rate = 0.0;
        }
        results.push(Compared {
            policy: id,
            built_for,
            metrics,
            rate_below_zero,
            evaluation,
            rule: built.rule,
            tuned: built.search,
        });
    }
    Ok(Comparison {
        theta,
        solution,
        results,
    })
}

/// The periods a search over 1..=max_period needs on K stages: every
/// period p ≥ K (offset 0) sends at stage 0 only, the schedule of p = K,
/// so the first period of least cost is at most K and the search stops
/// there (the same result, however large max_period is).
pub fn periods_searched(max_period: usize, stages: usize) -> usize {
    max_period.min(stages.max(1))
}

/// The period p ∈ 1..=max_period (offset 0) of least total cost at θ, and
/// its figures; the first such p on ties ([`periods_searched`]: no period
/// beyond the number of stages is valued).
pub fn best_period(
    target: &Target,
    theta: f64,
    max_period: usize,
) -> Result<Option<(usize, Metrics)>> {
    let tp = target.trigger();
    let rules: Vec<Periodic> = (1..=periods_searched(max_period, tp.stages()))
        .map(|p| Periodic::new(p, 0))
        .collect::<voi::Result<_>>()?;
    let refs: Vec<&dyn Policy> = rules.iter().map(|r| r as &dyn Policy).collect();
    let evs = age::evaluate_schedules(tp, theta, &refs)?;
    let mut best: Option<(usize, Metrics)> = None;
    for (i, ev) in evs.iter().enumerate() {
        let m = target.metrics(theta, ev);
        if best.is_none_or(|(_, b)| m.total_cost < b.total_cost) {
            best = Some((i + 1, m));
        }
    }
    Ok(best)
}

/// The discretisation estimate of a solve: how far the optimal cost moves
/// on a grid of half the resolution ((grid − 1)/2 + 1 nodes per axis, made
/// odd, at least [`dp::MIN_GRID`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretisation {
    /// |backward cost − the coarse grid's|, in the target's cost units;
    /// NaN when the coarse grid is itself unstable for the problem's boxes
    /// ([`SolverError::Unstable`]: a graded grid too coarse for them), so
    /// that no estimate exists.
    pub error: f64,
    /// The coarse grid's nodes per axis.
    pub coarse_grid: usize,
}

/// [`Discretisation`] of a solve at θ on `opts` whose backward pass gave
/// `backward_cost` (in the target's units, [`Target::cost_of`]).
pub fn discretisation_error(
    target: &Target,
    theta: f64,
    opts: &SolveOptions,
    backward_cost: f64,
) -> Result<Discretisation> {
    let c = (opts.grid() - 1) / 2 + 1;
    let c = if c.is_multiple_of(2) { c + 1 } else { c };
    let coarse = opts.with_grid(c.max(dp::MIN_GRID))?;
    let error = match dp::solve(target.trigger(), theta, &coarse) {
        Ok(sol) => (backward_cost - target.cost_of(sol.expected_cost)).abs(),
        Err(SolverError::Unstable { .. }) => f64::NAN,
        Err(e) => return Err(e),
    };
    Ok(Discretisation {
        error,
        coarse_grid: coarse.grid(),
    })
}

/// The policies of a comparison whose valued cost lies below the optimum's
/// by more than the discretisation estimate `error`: impossible for the
/// true costs, so the grid does not resolve them (each with its shortfall,
/// optimum − cost, in cost units).
pub fn below_optimum(cmp: &Comparison, error: f64) -> Vec<(PolicyId, f64)> {
    let Some(optimal) = cmp.optimal_cost() else {
        return Vec::new();
    };
    cmp.results
        .iter()
        .filter(|c| c.policy != PolicyId::Optimal)
        .map(|c| (c.policy, optimal - c.metrics.total_cost))
        .filter(|&(_, short)| short > error)
        .collect()
}

/// The resolution warning of a comparison, if it needs one: when some
/// policy is valued below the optimum at all, the discretisation estimate
/// is computed (a solve on half the grid, [`discretisation_error`]) and
/// the policies below the optimum by more than it are named
/// ([`resolution_warning`]). None when the optimum was not compared.
pub fn resolution_check(
    target: &Target,
    cmp: &Comparison,
    opts: &SolveOptions,
) -> Result<Option<String>> {
    let (Some(optimal), Some(backward)) = (cmp.optimal_cost(), cmp.backward_cost(target)) else {
        return Ok(None);
    };
    if below_optimum(cmp, 0.0).is_empty() {
        return Ok(None);
    }
    let d = discretisation_error(target, cmp.theta, opts, backward)?;
    let below = below_optimum(cmp, d.error);
    Ok((!below.is_empty()).then(|| resolution_warning(cmp.theta, optimal, &below, d.error)))
}

/// One warning per policy whose send rate the grid valued below zero
/// ([`Compared::rate_below_zero`], reported as 0). Why it happens: the
/// grid values a policy's expected number of sends as 1 + G(0) plus the
/// blur of D = G(Aη) − 1 − G(0) over its no-send set; where the policy
/// almost never sends, D is about −(1 + G(0)) on the whole box and the
/// count is the small difference of two numbers near one, which the
/// valuation's second-order corrections (the curvature-corrected
/// interpolation of G and the projection at the switching surface, whose
/// weights are not all positive) resolve only to about 1e-7 of a stage's
/// count on graded grids (docs/validation.md).
pub fn unresolved_rate_warnings(cmp: &Comparison) -> Vec<String> {
    cmp.results
        .iter()
        .filter_map(|c| {
            let r = c.rate_below_zero?;
            Some(format!(
                "θ = {}: the grid valued the send rate of {} at {r:.2e}, below zero: it sends more rarely than this grid resolves, so its rate is reported as 0; simulate it for an estimate with its standard error (simulate --policy {} --theta {})",
                cmp.theta,
                c.label(),
                c.policy.name(),
                cmp.theta
            ))
        })
        .collect()
}

/// One warning per policy whose total cost the grid valued below the
/// least any policy can cost at θ ≥ 0 — the policy-independent part
/// ([`Target::cost_of`] of a zero total: the error terms and θ per send
/// are never negative). Such a valuation is impossible, so the grid does
/// not resolve that policy at all (on a graded grid far beyond the θ its
/// boxes were sized for, say); the number is left as it came and the
/// warning says what it is.
pub fn impossible_cost_warnings(target: &Target, cmp: &Comparison) -> Vec<String> {
    let least = target.cost_of(0.0);
    if cmp.theta < 0.0 {
        return Vec::new();
    }
    cmp.results
        .iter()
        .filter(|c| c.metrics.total_cost < least - 1e-12 * least.abs())
        .map(|c| {
            format!(
                "θ = {}: the grid valued {}'s total cost at {:.6}, below {least:.6}, the least any policy can cost (the part no policy changes): this grid does not resolve {} at this θ; simulate it for an estimate with its standard error (simulate --policy {} --theta {})",
                cmp.theta,
                c.label(),
                c.metrics.total_cost,
                c.label(),
                c.policy.name(),
                cmp.theta
            )
        })
        .collect()
}

/// The warning of [`below_optimum`]'s policies, with the fix.
pub fn resolution_warning(
    theta: f64,
    optimal: f64,
    below: &[(PolicyId, f64)],
    error: f64,
) -> String {
    let which: Vec<String> = below
        .iter()
        .map(|(id, short)| format!("{} by {:.3} %", id.label(), 100.0 * short / optimal))
        .collect();
    format!(
        "θ = {theta}: valued below the optimum ({}), more than the solve's discretisation estimate ({:.3} %): the grid does not resolve these policies: use a graded grid (grade 3: --grade 3, grade=3) or a finer one (--grid, grid=)",
        which.join(", "),
        100.0 * error / optimal
    )
}
