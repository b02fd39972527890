//! Every policy the toolkit compares, each defined once.
//!
//! A policy is a [`PolicyId`] (its identity and parameters) and a
//! [`PolicyDef`] (everything else): its name, whether its rule needs the
//! grid or depends on θ, which problem its rule is built for on a
//! simulated channel, how its grid is sized, and how its rule is built
//! ([`PolicyDef::build`]). Every output derives from these: the label and
//! the summary keys of `dp_solve` from the name
//! ([`crate::ThetaReport::keyed_figures`]), `compare`'s records
//! ([`crate::Comparison::records`]) and the studies' rows from the label,
//! the valuation from the rule's [`PolicyKind`](voi::policy::PolicyKind) ([`crate::compare()`]).
//!
//! **Adding a policy.** A built-in one is a [`PolicyId`] variant, a unit
//! struct implementing [`PolicyDef`], its arm in [`PolicyId::def`] and its
//! place in [`PolicyId::all`], all in this module. A policy of your own
//! needs no change here: implement [`PolicyDef`] on a `static` and name it
//! [`PolicyId::Custom`]; `compare`, `report` (through
//! [`crate::ReportOptions::extra`]) and the benchmark study value it like
//! any other (`experiments/tests/toy_policy.rs` does this).

use crate::age;
use crate::dp::{self, ExactVoi, Prepared, Solution, SolveOptions};
use crate::error::{Result, SolverError};
use crate::evaluation::Evaluation;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use voi::montecarlo::{Channel, McConfig};
use voi::policy::{Always, Aoi, Never, Periodic, Policy, Voip};
use voi::problem::{DpModel, TriggerProblem};
use voi::NcsProblem;

/// The policies the toolkit compares (MODEL.md §6), by what defines them;
/// [`PolicyId::def`] holds the rest of each definition.
#[derive(Clone, Copy)]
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
    /// A policy defined outside this module (its name must differ from
    /// every built-in one's: policies are told apart by name).
    Custom(&'static dyn PolicyDef),
}

impl PartialEq for PolicyId {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (
                PolicyId::Periodic { period, offset },
                PolicyId::Periodic {
                    period: p,
                    offset: o,
                },
            ) => period == p && offset == o,
            (PolicyId::Periodic { .. }, _) | (_, PolicyId::Periodic { .. }) => false,
            (a, b) => a.name() == b.name(),
        }
    }
}
impl Eq for PolicyId {}

impl std::hash::Hash for PolicyId {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.label().hash(state);
    }
}

impl std::fmt::Debug for PolicyId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PolicyId::Periodic { period, offset } => f
                .debug_struct("Periodic")
                .field("period", period)
                .field("offset", offset)
                .finish(),
            PolicyId::Custom(d) => f.debug_tuple("Custom").field(&d.name()).finish(),
            _ => f.write_str(self.def().variant()),
        }
    }
}

impl PolicyId {
    /// The definition of this policy.
    pub fn def(&self) -> &'static dyn PolicyDef {
        match self {
            PolicyId::Optimal => &OptimalDef,
            PolicyId::Voip => &VoipDef,
            PolicyId::VoipLossAware => &VoipLossAwareDef,
            PolicyId::VoipTuned => &VoipTunedDef,
            PolicyId::VoiFitted => &VoiFittedDef,
            PolicyId::Aoi => &AoiDef,
            PolicyId::AgeOptimal => &AgeOptimalDef,
            PolicyId::Periodic { .. } => &PeriodicDef,
            PolicyId::Always => &AlwaysDef,
            PolicyId::Never => &NeverDef,
            PolicyId::Custom(d) => *d,
        }
    }
    /// Every built-in policy, periodic with this period and offset, in the
    /// order help texts list them.
    pub fn all(period: usize, offset: usize) -> Vec<PolicyId> {
        vec![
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
    /// The name every output uses ([`PolicyDef::name`]).
    pub fn name(&self) -> &'static str {
        self.def().name()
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
    /// The name of this policy's rule built for `built`: [`PolicyId::name`]
    /// but where the definition names the rule of a channel's DP problem
    /// otherwise ([`PolicyDef::name_for`]: the loss-aware proxy under a
    /// random delay is `voip_avg_delay`, the rule with the pmf-averaged
    /// weight).
    pub fn name_for(&self, built: BuiltFor) -> &'static str {
        match built {
            BuiltFor::Channel(model) => self.def().name_for(model),
            BuiltFor::Configured => self.name(),
        }
    }
    /// [`PolicyId::label`] with [`PolicyId::name_for`] `built`.
    pub fn label_for(&self, built: BuiltFor) -> String {
        match self.schedule() {
            Some(_) => self.label(),
            None => self.name_for(built).to_string(),
        }
    }
    /// (period, offset) of a periodic schedule.
    pub fn schedule(&self) -> Option<(usize, usize)> {
        match *self {
            PolicyId::Periodic { period, offset } => Some((period, offset)),
            _ => None,
        }
    }
    /// The built-in policy of a label ([`PolicyId::label`]): a name, or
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
            Periodic::new(period, offset)?;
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
    /// The built-in policy of a name; `period` and `offset` serve
    /// `periodic` (and are checked when it is built).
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
        self.def().needs_theta()
    }
    /// True when the policy needs the grid (a (k, η)-feedback rule).
    pub fn needs_grid(&self) -> bool {
        self.def().needs_grid()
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
}

/// The problem a policy's rule was built on: with the policy, its
/// identity in a comparison ([`crate::compare::Compared::built_for`]) and
/// a simulation ([`crate::simulate::Simulated::built_for`]). Which one a
/// policy takes on a channel other than the configured one is its
/// definition's [`PolicyDef::built_for_channel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltFor {
    /// The configured system (constant delay, no loss), or the abstract
    /// problem given.
    Configured,
    /// The DP problem of the channel compared or simulated
    /// ([`NcsProblem::on_channel`]), exact or pmf-averaged.
    Channel(DpModel),
}

impl BuiltFor {
    /// In words (`rule_built_for` of `simulate --json`).
    pub fn describe(&self) -> &'static str {
        match self {
            BuiltFor::Configured => "the configured system (constant delay, no loss)",
            BuiltFor::Channel(DpModel::Exact) => "the simulated channel (exact DP model)",
            BuiltFor::Channel(DpModel::AveragedWeight) => {
                "the simulated channel (pmf-averaged stage weight, an approximation)"
            }
        }
    }
}

/// How a simulation sizes the grid of a policy's rule
/// (`simulate::rule_options`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridSizing {
    /// The grid given, or the default.
    Given,
    /// `dp_solve`'s grid and grade for the grids' dimension where not
    /// given ([`dp::grid_and_grade_for`]).
    ForDimension,
    /// As `ForDimension` where a grid holds the problem, else the given
    /// one (the rule has a way beyond the grid, [`PolicyDef::beyond_grid`]).
    ForDimensionIfHeld,
}

/// What building a rule may use. In a comparison the grids are prepared
/// once and the optimum solved once for every policy; for a simulation
/// nothing is given and each rule builds what it needs.
#[derive(Clone, Copy)]
pub struct Context<'a> {
    /// The policy (with its parameters).
    pub id: PolicyId,
    pub problem: &'a TriggerProblem,
    pub theta: f64,
    pub opts: &'a SolveOptions,
    /// The comparison's grids (when some policy needs them).
    pub prepared: Option<&'a Arc<Prepared>>,
    /// The optimum solved on them (when compared).
    pub solution: Option<&'a Solution>,
    /// The policies of the comparison valued before this one, with their
    /// valuations.
    pub earlier: &'a [(PolicyId, Evaluation)],
}

impl<'a> Context<'a> {
    /// The context of a simulation's rule: nothing prepared.
    pub fn alone(
        id: PolicyId,
        problem: &'a TriggerProblem,
        theta: f64,
        opts: &'a SolveOptions,
    ) -> Context<'a> {
        Context {
            id,
            problem,
            theta,
            opts,
            prepared: None,
            solution: None,
            earlier: &[],
        }
    }
    /// The comparison's grids, or grids of this context's own.
    pub fn grids(&self) -> Result<Arc<Prepared>> {
        match self.prepared {
            Some(p) => Ok(p.clone()),
            None => Ok(Arc::new(dp::prepare(self.problem, self.theta, self.opts)?)),
        }
    }
    /// The valuation of `id` among the earlier policies, if it was valued.
    pub fn earlier(&self, id: PolicyId) -> Option<Evaluation> {
        self.earlier
            .iter()
            .find(|(p, _)| *p == id)
            .map(|&(_, ev)| ev)
    }
}

/// A built rule, with what building it computed.
#[derive(Debug, Clone)]
pub struct Built {
    pub rule: Rule,
    /// Its exact valuation, when building it computed one (the optimum,
    /// the age-optimal schedule, the tuned proxy's search); else
    /// [`crate::compare()`] values the rule by the recursion of its kind.
    pub evaluation: Option<Evaluation>,
    /// The tuned proxy's search: θ′, its bracket and the valuations it took
    /// (`{name}_threshold` and `{name}_search` of the summary).
    pub search: Option<crate::tuned::Search>,
}

impl Built {
    /// A rule alone.
    pub fn rule(rule: Rule) -> Built {
        Built {
            rule,
            evaluation: None,
            search: None,
        }
    }
}

/// Everything about a policy but its identity.
pub trait PolicyDef: Send + Sync {
    /// The name every output uses (summary keys `{name}_cost`, …; rows'
    /// `policy`).
    fn name(&self) -> &'static str;
    /// The Rust variant's name, for `Debug` (built-in policies).
    fn variant(&self) -> &'static str {
        "Custom"
    }
    /// The rule is a (k, η)-feedback one, valued on the grid.
    fn needs_grid(&self) -> bool;
    /// The rule itself depends on θ (not only its cost).
    fn needs_theta(&self) -> bool {
        true
    }
    /// On a channel other than the configured one (simulated, or compared
    /// by [`crate::compare::compare_on_channel`]), the rule is built on the
    /// DP problem of that channel (the optima and the rules that read the
    /// channel: the loss-aware proxy, the AoI rule's delivery discount of
    /// docs/channel.md); else on the configured system (the paper's VoIP on
    /// every channel).
    fn built_for_channel(&self) -> bool {
        false
    }
    /// The name of the rule built on a channel's DP problem of this
    /// `model`; [`PolicyDef::name`] unless the definition says otherwise.
    fn name_for(&self, _model: DpModel) -> &'static str {
        self.name()
    }
    /// How a simulation sizes its grid.
    fn grid_sizing(&self) -> GridSizing {
        GridSizing::Given
    }
    /// The rule at `cx.theta` on `cx.problem`.
    fn build(&self, cx: &Context) -> Result<Built>;
    /// The rule for a simulation of a plant whose grid would not fit
    /// (`build` failed with [`SolverError::DimensionTooLarge`]); None when
    /// the policy has no such way.
    fn beyond_grid(
        &self,
        _ncs: &NcsProblem,
        _theta: f64,
        _channel: &Channel,
        _cfg: &McConfig,
        _cancel: &AtomicBool,
    ) -> Option<Result<Built>> {
        None
    }
}

/// A built policy: the rule a Monte Carlo runs.
#[derive(Debug, Clone)]
pub enum Rule {
    Optimal(ExactVoi),
    Voip(Voip),
    Fitted(crate::fitted::Fitted),
    Aoi(Aoi),
    AgeOptimal(age::FixedSchedule),
    Periodic(Periodic),
    Always(Always),
    Never(Never),
    /// The rule of a [`PolicyId::Custom`] policy.
    Custom(CustomRule),
}

/// The rule of a policy defined outside this module.
#[derive(Clone)]
pub struct CustomRule(pub Arc<dyn Policy>);

impl std::fmt::Debug for CustomRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("CustomRule").field(&self.0.name()).finish()
    }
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
            Rule::Custom(p) => &*p.0,
        }
    }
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
    Ok(policy
        .def()
        .build(&Context::alone(policy, problem, theta, opts))?
        .rule)
}

/// §5: the optimum of the grid DP.
struct OptimalDef;
impl PolicyDef for OptimalDef {
    fn name(&self) -> &'static str {
        "optimal"
    }
    fn variant(&self) -> &'static str {
        "Optimal"
    }
    fn needs_grid(&self) -> bool {
        true
    }
    fn built_for_channel(&self) -> bool {
        true
    }
    fn grid_sizing(&self) -> GridSizing {
        GridSizing::ForDimension
    }
    /// In a comparison, the optimum of its grids valued by the evaluation
    /// of its decisions; alone, a solve of its own.
    fn build(&self, cx: &Context) -> Result<Built> {
        Ok(match cx.solution {
            Some(sol) => Built {
                evaluation: Some(sol.evaluate(cx.opts)?),
                ..Built::rule(Rule::Optimal(sol.policy()))
            },
            None => Built::rule(Rule::Optimal(
                dp::solve(cx.problem, cx.theta, cx.opts)?.policy(),
            )),
        })
    }
}

struct VoipDef;
impl PolicyDef for VoipDef {
    fn name(&self) -> &'static str {
        "voip"
    }
    fn variant(&self) -> &'static str {
        "Voip"
    }
    fn needs_grid(&self) -> bool {
        true
    }
    fn build(&self, cx: &Context) -> Result<Built> {
        Ok(Built::rule(Rule::Voip(Voip::new(cx.problem, cx.theta)?)))
    }
}

struct VoipLossAwareDef;
impl PolicyDef for VoipLossAwareDef {
    fn name(&self) -> &'static str {
        "voip_loss_aware"
    }
    fn variant(&self) -> &'static str {
        "VoipLossAware"
    }
    fn needs_grid(&self) -> bool {
        true
    }
    fn built_for_channel(&self) -> bool {
        true
    }
    /// Under a random delay (no loss) the proxy of the channel's DP problem
    /// is the rule with the pmf-averaged weight, no longer loss-aware.
    fn name_for(&self, model: DpModel) -> &'static str {
        match model {
            DpModel::Exact => self.name(),
            DpModel::AveragedWeight => "voip_avg_delay",
        }
    }
    fn build(&self, cx: &Context) -> Result<Built> {
        Ok(Built::rule(Rule::Voip(Voip::loss_aware(
            cx.problem, cx.theta,
        )?)))
    }
}

struct VoipTunedDef;
impl PolicyDef for VoipTunedDef {
    fn name(&self) -> &'static str {
        "voip_tuned"
    }
    fn variant(&self) -> &'static str {
        "VoipTuned"
    }
    fn needs_grid(&self) -> bool {
        true
    }
    fn built_for_channel(&self) -> bool {
        true
    }
    fn grid_sizing(&self) -> GridSizing {
        GridSizing::ForDimensionIfHeld
    }
    /// The search on the comparison's grids, VoIP's own valuation reused
    /// when it was valued before.
    fn build(&self, cx: &Context) -> Result<Built> {
        let prep = cx.grids()?;
        let t = crate::tuned::tune(
            cx.problem,
            &prep,
            cx.theta,
            cx.earlier(PolicyId::Voip),
            cx.opts,
        )?;
        Ok(Built {
            rule: Rule::Voip(t.rule),
            evaluation: Some(t.evaluation),
            search: Some(t.search),
        })
    }
    /// Beyond the grid θ′ is found by Monte Carlo (paired over θ′, on
    /// other noise paths than the run's).
    fn beyond_grid(
        &self,
        ncs: &NcsProblem,
        theta: f64,
        channel: &Channel,
        cfg: &McConfig,
        cancel: &AtomicBool,
    ) -> Option<Result<Built>> {
        let tune = McConfig {
            trials: crate::tuned::TUNE_TRIALS,
            seed: cfg.seed ^ crate::tuned::TUNE_SEED,
            trace_trial: None,
        };
        Some(
            crate::tuned::tune_mc(ncs, theta, channel, &tune, cancel).map(|t| Built {
                rule: Rule::Voip(t.rule),
                evaluation: None,
                search: Some(t.search),
            }),
        )
    }
}

struct VoiFittedDef;
impl PolicyDef for VoiFittedDef {
    fn name(&self) -> &'static str {
        "voi_fitted"
    }
    fn variant(&self) -> &'static str {
        "VoiFitted"
    }
    fn needs_grid(&self) -> bool {
        true
    }
    fn build(&self, cx: &Context) -> Result<Built> {
        let idle = AtomicBool::new(false);
        let cancel = cx.opts.cancel().map_or(&idle, |c| c.as_ref());
        let values = crate::fitted::fit(cx.problem, cx.theta, &Default::default(), cancel)?;
        Ok(Built::rule(Rule::Fitted(Arc::new(values).policy())))
    }
}

struct AoiDef;
impl PolicyDef for AoiDef {
    fn name(&self) -> &'static str {
        "aoi"
    }
    fn variant(&self) -> &'static str {
        "Aoi"
    }
    fn needs_grid(&self) -> bool {
        false
    }
    fn built_for_channel(&self) -> bool {
        true
    }
    fn build(&self, cx: &Context) -> Result<Built> {
        Ok(Built::rule(Rule::Aoi(Aoi::new(cx.problem, cx.theta)?)))
    }
}

struct AgeOptimalDef;
impl PolicyDef for AgeOptimalDef {
    fn name(&self) -> &'static str {
        "age_optimal"
    }
    fn variant(&self) -> &'static str {
        "AgeOptimal"
    }
    fn needs_grid(&self) -> bool {
        false
    }
    fn built_for_channel(&self) -> bool {
        true
    }
    /// The age DP's rule with the value it gives.
    fn build(&self, cx: &Context) -> Result<Built> {
        let (ev, rule) = age::age_optimal(cx.problem, cx.theta)?;
        Ok(Built {
            evaluation: Some(ev),
            ..Built::rule(Rule::AgeOptimal(rule))
        })
    }
}

struct PeriodicDef;
impl PolicyDef for PeriodicDef {
    fn name(&self) -> &'static str {
        "periodic"
    }
    fn variant(&self) -> &'static str {
        "Periodic"
    }
    fn needs_grid(&self) -> bool {
        false
    }
    fn needs_theta(&self) -> bool {
        false
    }
    fn build(&self, cx: &Context) -> Result<Built> {
        let (period, offset) = cx.id.schedule().ok_or_else(|| {
            SolverError::Core(voi::Error::param(
                "policy",
                cx.id.label(),
                "the periodic definition builds periodic policies only",
            ))
        })?;
        Ok(Built::rule(Rule::Periodic(Periodic::new(period, offset)?)))
    }
}

struct AlwaysDef;
impl PolicyDef for AlwaysDef {
    fn name(&self) -> &'static str {
        "always"
    }
    fn variant(&self) -> &'static str {
        "Always"
    }
    fn needs_grid(&self) -> bool {
        false
    }
    fn needs_theta(&self) -> bool {
        false
    }
    fn build(&self, _: &Context) -> Result<Built> {
        Ok(Built::rule(Rule::Always(Always)))
    }
}

struct NeverDef;
impl PolicyDef for NeverDef {
    fn name(&self) -> &'static str {
        "never"
    }
    fn variant(&self) -> &'static str {
        "Never"
    }
    fn needs_grid(&self) -> bool {
        false
    }
    fn needs_theta(&self) -> bool {
        false
    }
    fn build(&self, _: &Context) -> Result<Built> {
        Ok(Built::rule(Rule::Never(Never)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_label_reads_back_and_names_differ() {
        let all = PolicyId::all(3, 1);
        for id in &all {
            assert_eq!(PolicyId::from_label(&id.label()).unwrap(), *id);
        }
        let mut names: Vec<&str> = all.iter().map(PolicyId::name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len());
    }

    #[test]
    fn periodic_policies_differ_by_their_schedule() {
        assert_ne!(PolicyId::periodic(2), PolicyId::periodic(3));
        assert_ne!(
            PolicyId::periodic(2),
            PolicyId::Periodic {
                period: 2,
                offset: 1
            }
        );
        assert_eq!(
            PolicyId::periodic(4),
            PolicyId::from_label("periodic:4").unwrap()
        );
        assert_eq!(format!("{:?}", PolicyId::VoipTuned), "VoipTuned");
    }
}
