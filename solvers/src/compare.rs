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
//!
//! A new policy is added here: a [`PolicyId`] variant, its name, how it is
//! built ([`Rule`]) and valued (the match in [`compare`]).

use crate::age::{self, FixedSchedule};
use crate::dp::{self, ExactVoi, Prepared, Solution, SolveOptions};
use crate::error::{Result, SolverError};
use crate::evaluation::Evaluation;
use std::sync::Arc;
use voi::policy::{Always, Aoi, Never, Periodic, Policy, PolicyKind, Voip};
use voi::problem::TriggerProblem;
use voi::{Metrics, NcsProblem};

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

/// The policies the toolkit compares (MODEL.md §6), by what defines them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PolicyId {
    /// The exact optimum of the problem's channel (§5).
    Optimal,
    /// The paper's VoI proxy on every channel: ρ_k := 0, send iff
    /// η'M_kη > θ.
    Voip,
    /// The loss-aware proxy: send iff (1 − p)·η'M_kη > θ under acknowledged
    /// loss p (the paper's rule when p = 0).
    VoipLossAware,
    /// The tuned proxy (MODEL.md §10): send iff η'M_kη > θ′, charged θ,
    /// θ′ ≤ θ the minimiser of its own exact cost ([`crate::tuned`]).
    VoipTuned,
    /// The fitted VoI trigger (MODEL.md §10): the greedy rule of a fitted
    /// value function ([`crate::fitted`]), any dimension.
    VoiFitted,
    /// The AoI-based rule: send iff tr(M_k C_k) > θ.
    Aoi,
    /// The best schedule-only policy (a DP over the age).
    AgeOptimal,
    /// Send iff k ≡ offset (mod period).
    Periodic { period: usize, offset: usize },
    /// Send at every step.
    Always,
    /// Never send.
    Never,
}

impl PolicyId {
    /// The name every output uses.
    pub fn name(&self) -> &'static str {
        match self {
            PolicyId::Optimal => "optimal",
            PolicyId::Voip => "voip",
            PolicyId::VoipLossAware => "voip_loss_aware",
            PolicyId::VoipTuned => "voip_tuned",
            PolicyId::VoiFitted => "voi_fitted",
            PolicyId::Aoi => "aoi",
            PolicyId::AgeOptimal => "age_optimal",
            PolicyId::Periodic { .. } => "periodic",
            PolicyId::Always => "always",
            PolicyId::Never => "never",
        }
    }
    /// The label that names this policy alone and that
    /// [`PolicyId::from_label`] reads back: [`PolicyId::name`], and for a
    /// periodic schedule `periodic:P` (`periodic:P:OFFSET` when the offset
    /// is not 0).
    pub fn label(&self) -> String {
        match *self {
            PolicyId::Periodic { period, offset: 0 } => format!("periodic:{period}"),
            PolicyId::Periodic { period, offset } => format!("periodic:{period}:{offset}"),
            _ => self.name().to_string(),
        }
    }
    /// The policy of a label ([`PolicyId::label`]): a name, or
    /// `periodic:P` / `periodic:P:OFFSET` (integers P ≥ 1, OFFSET ≥ 0).
    pub fn from_label(s: &str) -> voi::Result<PolicyId> {
        if let Some(rest) = s.strip_prefix("periodic:") {
            let bad = || {
                voi::Error::param(
                    "policy",
                    s,
                    "give periodic:P or periodic:P:OFFSET with integers P ≥ 1 and OFFSET ≥ 0",
                )
            };
            let mut it = rest.split(':');
            let period: usize = it.next().and_then(|p| p.parse().ok()).ok_or_else(bad)?;
            let offset: usize = match it.next() {
                Some(o) => o.parse().map_err(|_| bad())?,
                None => 0,
            };
            if it.next().is_some() {
                return Err(bad());
            }
            voi::policy::Periodic::new(period, offset)?;
            return Ok(PolicyId::Periodic { period, offset });
        }
        if s == "periodic" {
            return Err(voi::Error::param(
                "policy",
                s,
                "give the period, e.g. periodic:4 (send iff k ≡ 0 mod 4) or periodic:4:1 (offset 1)",
            ));
        }
        PolicyId::parse(s, 1, 0)
    }
    /// Every policy, periodic with this period and offset, in the order
    /// help texts list them.
    pub fn all(period: usize, offset: usize) -> [PolicyId; 10] {
        [
            PolicyId::Optimal,
            PolicyId::Voip,
            PolicyId::VoipLossAware,
            PolicyId::VoipTuned,
            PolicyId::VoiFitted,
            PolicyId::Aoi,
            PolicyId::AgeOptimal,
            PolicyId::Periodic { period, offset },
            PolicyId::Always,
            PolicyId::Never,
        ]
    }
    /// The policy of a name; `period` and `offset` serve `periodic` (and
    /// are checked when it is built).
    pub fn parse(name: &str, period: usize, offset: usize) -> voi::Result<PolicyId> {
        let all = Self::all(period, offset);
        all.iter()
            .copied()
            .find(|id| id.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = all.iter().map(PolicyId::name).collect();
                voi::Error::param(
                    "policy",
                    name,
                    &format!("unknown policy; allowed: {}", names.join(", ")),
                )
            })
    }
    /// True when the rule itself depends on the price θ (not only its cost).
    pub fn needs_theta(&self) -> bool {
        matches!(
            self,
            PolicyId::Optimal
                | PolicyId::Voip
                | PolicyId::VoipLossAware
                | PolicyId::VoipTuned
                | PolicyId::VoiFitted
                | PolicyId::Aoi
                | PolicyId::AgeOptimal
        )
    }
    /// The θ-driven policies of the mission, in the order outputs list them.
    pub const STATE_AND_AGE: [PolicyId; 4] = [
        PolicyId::Optimal,
        PolicyId::Voip,
        PolicyId::Aoi,
        PolicyId::AgeOptimal,
    ];
    /// Periodic with period p and offset 0.
    pub fn periodic(period: usize) -> PolicyId {
        PolicyId::Periodic { period, offset: 0 }
    }
    /// True when the policy needs the grid (a (k, η)-feedback rule).
    pub fn needs_grid(&self) -> bool {
        matches!(
            self,
            PolicyId::Optimal
                | PolicyId::Voip
                | PolicyId::VoipLossAware
                | PolicyId::VoipTuned
                | PolicyId::VoiFitted
        )
    }
}

/// A built policy: the rule a Monte Carlo runs.
#[derive(Debug, Clone)]
pub enum Rule {
    Optimal(ExactVoi),
    Voip(Voip),
    Fitted(crate::fitted::Fitted),
    Aoi(Aoi),
    AgeOptimal(FixedSchedule),
    Periodic(Periodic),
    Always(Always),
    Never(Never),
}

impl Rule {
    /// The rule behind the [`Policy`] trait.
    pub fn as_policy(&self) -> &dyn Policy {
        match self {
            Rule::Optimal(p) => p,
            Rule::Voip(p) => p,
            Rule::Fitted(p) => p,
            Rule::Aoi(p) => p,
            Rule::AgeOptimal(p) => p,
            Rule::Periodic(p) => p,
            Rule::Always(p) => p,
            Rule::Never(p) => p,
        }
    }
}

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
    /// The expected totals of the triggering problem.
    pub evaluation: Evaluation,
    /// The reported figures (θ applied once, here).
    pub metrics: Metrics,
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
    let mut results = Vec::with_capacity(policies.len());
    for &id in policies {
        let mut search = None;
        let (evaluation, rule) = match id {
            // The optimum of this very grid, and the age-optimal rule with
            // the value its own DP gives.
            PolicyId::Optimal => {
                let sol = solution.as_ref().expect("solved when asked for");
                (sol.evaluate(opts)?, Rule::Optimal(sol.policy()))
            }
            PolicyId::AgeOptimal => {
                let (ev, rule) = age::age_optimal(tp, theta)?;
                (ev, Rule::AgeOptimal(rule))
            }
            // The search on the shared grids, VoIP's own valuation reused
            // when it was compared first.
            PolicyId::VoipTuned => {
                let p = prep.as_ref().expect("prepared for a grid policy");
                let voip = results
                    .iter()
                    .find(|c: &&Compared| c.policy == PolicyId::Voip)
                    .map(|c| c.evaluation);
                let t = crate::tuned::tune(tp, p, theta, voip, opts)?;
                search = Some(t.search);
                (t.evaluation, Rule::Voip(t.rule))
            }
            // The others are built as for a simulation and valued by the
            // recursion of their kind, on the shared grid when it is one.
            _ => {
                let rule = build(tp, id, theta, opts)?;
                let ev = match rule.as_policy().kind() {
                    PolicyKind::ScheduleOnly => {
                        age::evaluate_schedule(tp, theta, rule.as_policy())?
                    }
                    PolicyKind::StateFeedback => {
                        let p = prep.as_ref().expect("prepared for a grid policy");
                        dp::evaluate_prepared(p, theta, rule.as_policy(), opts)?
                    }
                };
                (ev, rule)
            }
        };
        results.push(Compared {
            policy: id,
            metrics: target.metrics(theta, &evaluation),
            evaluation,
            rule,
            tuned: search,
        });
    }
    Ok(Comparison {
        theta,
        solution,
        results,
    })
}

/// The rule of `policy` on `problem` at price θ, for a simulation (the
/// optimum is solved first, on a grid of `opts`).
pub fn build(
    problem: &TriggerProblem,
    policy: PolicyId,
    theta: f64,
    opts: &SolveOptions,
) -> Result<Rule> {
    voi::policy::check_theta(theta)?;
    Ok(match policy {
        PolicyId::Optimal => Rule::Optimal(dp::solve(problem, theta, opts)?.policy()),
        PolicyId::Voip => Rule::Voip(Voip::new(problem, theta)?),
        PolicyId::VoipLossAware => Rule::Voip(Voip::loss_aware(problem, theta)?),
        PolicyId::VoipTuned => {
            let prep = dp::prepare(problem, theta, opts)?;
            Rule::Voip(crate::tuned::tune(problem, &prep, theta, None, opts)?.rule)
        }
        PolicyId::VoiFitted => {
            let idle = std::sync::atomic::AtomicBool::new(false);
            let cancel = opts.cancel().map_or(&idle, |c| c.as_ref());
            let values = crate::fitted::fit(problem, theta, &Default::default(), cancel)?;
            Rule::Fitted(Arc::new(values).policy())
        }
        PolicyId::Aoi => Rule::Aoi(Aoi::new(problem, theta)?),
        PolicyId::AgeOptimal => Rule::AgeOptimal(age::age_optimal(problem, theta)?.1),
        PolicyId::Periodic { period, offset } => Rule::Periodic(Periodic::new(period, offset)?),
        PolicyId::Always => Rule::Always(Always),
        PolicyId::Never => Rule::Never(Never),
    })
}

/// The period p ∈ 1..=max_period (offset 0) of least total cost at θ, and
/// its figures; the first such p on ties.
pub fn best_period(
    target: &Target,
    theta: f64,
    max_period: usize,
) -> Result<Option<(usize, Metrics)>> {
    let tp = target.trigger();
    let rules: Vec<Periodic> = (1..=max_period)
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
