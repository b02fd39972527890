//! The front door of a solve: what is solved ([`Model`]), the checks a
//! sweep passes before anything is written ([`plan`]), and one θ's solve
//! together with its quality report ([`report`]: the policies' exact
//! values, the discretisation estimate, what the boxes are worth, the
//! warnings) — as data, so that `dp_solve` and the Python module only
//! parse their arguments and format what comes back.
//!
//! Every tuned constant of these checks lives here: the factor of the
//! box-convergence solve ([`LARGER_BOX`]), the share of VoIP's send rate
//! near a singular box's edge beyond which its valuation is flagged
//! ([`VOIP_MASS_SHARE`]), and the stopping rule of relative value
//! iteration ([`STATIONARY_TOLERANCE`], [`STATIONARY_MAX_ITERATIONS`]).

use crate::compare::{
    below_optimum, best_period, compare, discretisation_error, impossible_cost_warnings,
    resolution_warning, unresolved_rate_warnings, Comparison, Discretisation, PolicyId, Target,
};
use crate::dp::{self, Observer, Solution, SolveOptions, SolveParams};
use crate::error::{Result, SolverError};
use crate::stationary;
use serde::Serialize;
use std::borrow::Cow;
use std::sync::Arc;
use voi::problem::TriggerProblem;
use voi::{Metrics, NcsProblem};

/// The largest period of a best-period search unless one is given, for
/// every front end (`dp_solve`, `certify`, the specs, Python).
pub const DEFAULT_MAX_PERIOD: usize = 20;

/// The factor of the box-convergence solve's boxes (docs/singular.md).
pub const LARGER_BOX: f64 = 1.5;

/// VoIP's mass near a singular box's edge per stage, as a share of its
/// send rate, beyond which its grid valuation is flagged (measured: 7.9 % on
/// cart_pole at grid 17, whose VoIP rate the grid puts at 3.5 times the
/// simulated one; 1.6 % on the double integrator at grid 65, whose VoIP
/// cost agrees with Monte Carlo within 1.4 se).
pub const VOIP_MASS_SHARE: f64 = 0.05;

/// Relative value iteration stops when the span of T h − h is below this.
pub const STATIONARY_TOLERANCE: f64 = 1e-9;

/// … or after this many iterations (then [`SolverError::NotConverged`]).
pub const STATIONARY_MAX_ITERATIONS: usize = 200_000;

/// What is solved, owned: a plant (costs are Ψ per step) or an abstract
/// triggering problem (costs are V_0/K per stage).
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum Model {
    /// A plant, with its reduction to the triggering problem.
    Plant(NcsProblem),
    /// An abstract triggering problem.
    Abstract(TriggerProblem),
}

impl Model {
    /// The library's view: how totals become reported figures.
    pub fn target(&self) -> Target<'_> {
        match self {
            Model::Plant(n) => Target::Plant(n),
            Model::Abstract(t) => Target::Abstract(t),
        }
    }
    /// The triggering problem that is solved.
    pub fn trigger(&self) -> &TriggerProblem {
        self.target().trigger()
    }
    /// The same problem on a channel that loses each packet with
    /// probability `p`, acknowledged (borrowed when p = 0: nothing changes).
    pub fn with_loss(&self, p: f64) -> Result<Cow<'_, Model>> {
        voi::problem::check_loss(p)?;
        if p == 0.0 {
            return Ok(Cow::Borrowed(self));
        }
        Ok(Cow::Owned(match self {
            Model::Plant(n) => Model::Plant(n.with_loss(p)?),
            Model::Abstract(t) => Model::Abstract(t.with_loss(p)?),
        }))
    }
    /// Refuses a plant whose delay exceeds its horizon: no packet arrives
    /// in time, so no policy can matter.
    pub fn check_solvable(&self) -> Result<()> {
        if let Model::Plant(n) = self {
            let s = &n.system;
            if s.delay_exceeds_horizon() {
                return Err(SolverError::DelayExceedsHorizon {
                    delay: s.delay(),
                    horizon: s.horizon(),
                });
            }
        }
        Ok(())
    }
    /// The average-cost problem (a plant's through its DARE, per-step cost
    /// tr(P W) + tr(Γ Σ_τ) + g) and the constant its per-step cost adds.
    pub fn stationary_problem(&self) -> Result<(TriggerProblem, f64)> {
        Ok(match self {
            Model::Plant(n) => {
                let r = voi::problem::stationary_reduction(&n.system)?;
                (n.trigger.with_constant_weight(r.weight), r.constant)
            }
            Model::Abstract(t) => (t.clone(), 0.0),
        })
    }
    /// The average-cost optimum at θ by relative value iteration, in the
    /// model's cost units (the plant's constant added).
    pub fn solve_stationary(&self, theta: f64, opts: &SolveOptions) -> Result<StationaryReport> {
        let (tp, offset) = self.stationary_problem()?;
        let r = stationary::solve_stationary(
            &tp,
            theta,
            opts,
            STATIONARY_TOLERANCE,
            STATIONARY_MAX_ITERATIONS,
        )?;
        Ok(StationaryReport {
            theta,
            average_cost: r.average_cost + offset,
            iterations: r.iterations,
            lower: r.lower + offset,
            upper: r.upper + offset,
            tolerance: r.tolerance,
            threshold: r.threshold,
        })
    }
}

/// The average-cost optimum of [`Model::solve_stationary`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationaryReport {
    pub theta: f64,
    /// The average cost per step (plant) or per stage (abstract).
    pub average_cost: f64,
    pub iterations: usize,
    /// Odoni bounds on the average cost at the last iteration.
    pub lower: f64,
    pub upper: f64,
    /// Tolerance on the span of T h − h.
    pub tolerance: f64,
    /// For n = 1: the |η| at which sending becomes optimal.
    pub threshold: Option<f64>,
}

/// Which solver a [`plan`] is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The finite-horizon optimum; with `box_check`, also the
    /// box-convergence solve of [`report`] (boxes [`LARGER_BOX`] times as
    /// wide) where a stage weight is singular.
    FiniteHorizon { box_check: bool },
    /// The average-cost optimum (one stage, uniform grid).
    Stationary,
}

/// The settings a sweep solves with, checked before anything is written.
#[derive(Debug, Clone)]
pub struct Plan {
    pub opts: SolveOptions,
    /// The grids' dimension: n, less the directions no stage sees.
    pub grid_dim: usize,
    /// `Some(grid_dim)` when the exact reduction of MODEL.md §5b dropped
    /// directions.
    pub reduced_to: Option<usize>,
    /// The stages whose tables a solve holds (1 for the stationary solver).
    pub stages: usize,
}

impl Plan {
    /// Nodes of one stage's grid.
    pub fn nodes(&self) -> u64 {
        (self.opts.grid() as u64).pow(self.grid_dim as u32)
    }
    /// Refuses the sweep when a solve's memory (and `extra` bytes of the
    /// caller's, e.g. tables it writes) exceeds `max_memory` or what the
    /// machine has available; otherwise the bytes it needs.
    pub fn check_memory(&self, extra: u64) -> Result<u64> {
        let needed = dp::memory_needed(self.grid_dim, self.opts.grid(), self.stages) + extra;
        dp::check_memory(needed, &self.opts)?;
        Ok(needed)
    }
}

/// Every rule a sweep of `thetas` on `model` is checked by, without
/// building a grid: the model is solvable, every θ is a price, the grid and
/// grade default by the grids' dimension where not given, and every rule
/// of a solve (dimension, boxes, scale) holds at the first and the largest
/// θ (a θ > 0 also checks that every M_k is definite where it must be).
/// The memory is checked by [`Plan::check_memory`].
pub fn plan(
    model: &Model,
    thetas: &[f64],
    params: SolveParams,
    grid: Option<usize>,
    grade: Option<f64>,
    mode: Mode,
) -> Result<Plan> {
    model.check_solvable()?;
    let Some(&first) = thetas.first() else {
        return Err(voi::Error::param("theta", "[]", "give at least one θ").into());
    };
    voi::policy::check_thetas(thetas)?;
    let tp = model.trigger();
    let stationary = mode == Mode::Stationary;
    let (grid, grade) = if stationary {
        // Uniform grids, no reduction: the default is the state dimension's.
        (
            grid.unwrap_or(dp::default_grid(tp.n())),
            grade.unwrap_or(0.0),
        )
    } else {
        dp::grid_and_grade_for(tp, first, &params, grid, grade)?
    };
    let opts = SolveParams {
        grid,
        grade,
        ..params
    }
    .check()?;
    let top = thetas.iter().cloned().fold(first, f64::max);
    let mut grid_dim = tp.n();
    let mut reduced_to = None;
    for theta in [first, top] {
        match mode {
            Mode::Stationary => {
                stationary::check(&model.stationary_problem()?.0, theta, &opts)?;
            }
            Mode::FiniteHorizon { box_check } => {
                let checked = dp::check(tp, theta, &opts)?;
                reduced_to = checked.reduced_to;
                grid_dim = reduced_to.unwrap_or(grid_dim);
                if box_check && checked.singular && theta > 0.0 {
                    dp::check(tp, theta, &opts.with_larger_box(LARGER_BOX)?)?;
                }
            }
        }
    }
    Ok(Plan {
        opts,
        grid_dim,
        reduced_to,
        stages: if stationary { 1 } else { tp.stages() },
    })
}

/// What a [`report`] values besides the optimum, VoIP, AoI and the
/// age-optimal schedule. The default searches the best period up to
/// [`DEFAULT_MAX_PERIOD`] and values nothing else.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Periodic schedules to value (offset 0), besides the best one.
    pub periods: Vec<usize>,
    /// The largest period of the best-period search.
    pub max_period: usize,
    /// Refuse a θ whose boxes move the optimal cost by more than this
    /// share of it ([`SolverError::BoxTolerance`]).
    pub box_tolerance: Option<f64>,
    /// Value the tuned proxy too ([`PolicyId::VoipTuned`]: a search of
    /// about 15 valuations on the optimum's grids).
    pub tuned: bool,
    /// Value the fitted VoI trigger too ([`PolicyId::VoiFitted`]: a fit
    /// by fitted value iteration, then one valuation on the grids).
    pub fitted: bool,
    /// Further policies to value (after the others), e.g. a
    /// [`PolicyId::Custom`] one: each gets the summary keys of its name.
    pub extra: Vec<PolicyId>,
}

impl Default for ReportOptions {
    fn default() -> ReportOptions {
        ReportOptions {
            periods: Vec::new(),
            max_period: DEFAULT_MAX_PERIOD,
            box_tolerance: None,
            tuned: false,
            fitted: false,
            extra: Vec::new(),
        }
    }
}

impl ReportOptions {
    /// Every rule of these options, before any work: a best-period search
    /// over at least one period, named periods of at least 1, a positive
    /// box tolerance. [`report`] runs it first; a front end runs it
    /// before it writes anything.
    pub fn check(&self) -> Result<()> {
        if self.max_period == 0 {
            return Err(voi::Error::param("max_period", 0, "must be at least 1").into());
        }
        for &p in &self.periods {
            voi::policy::Periodic::new(p, 0)?;
        }
        if let Some(rel) = self.box_tolerance {
            if !(rel.is_finite() && rel > 0.0) {
                return Err(
                    voi::Error::param("box_tolerance", rel, "must be a positive number").into(),
                );
            }
        }
        Ok(())
    }
    /// The policies a report values on `problem`: [`PolicyId::STATE_AND_AGE`],
    /// the loss-aware proxy on a lossy channel, the tuned proxy when asked
    /// for, and the periods asked for.
    pub fn policies(&self, problem: &TriggerProblem) -> Vec<PolicyId> {
        let mut ids = PolicyId::STATE_AND_AGE.to_vec();
        if self.tuned {
            ids.push(PolicyId::VoipTuned);
        }
        if self.fitted {
            ids.push(PolicyId::VoiFitted);
        }
        if problem.loss() > 0.0 {
            ids.push(PolicyId::VoipLossAware);
        }
        ids.extend(self.periods.iter().map(|&p| PolicyId::periodic(p)));
        ids.extend(self.extra.iter().copied());
        ids
    }
}

/// The box-convergence solve of a singular problem.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LargerBox {
    /// The factor of the boxes' width ([`LARGER_BOX`]).
    pub scale: f64,
    /// Its nodes per axis (about the same spacing).
    pub grid: usize,
    /// Its optimal cost (backward pass).
    pub optimal_cost: f64,
    /// |its cost − the solve's|.
    pub change: f64,
}

/// What the boxes of a solve are worth (docs/singular.md): exact when every
/// stage weight is definite (every boundary node sends, checked) or θ ≤ 0;
/// for singular weights, the mass that leaves the box under the optimal
/// policy and under VoIP, the bound on the cost it implies, and the result
/// with boxes [`LARGER_BOX`] times as wide. Serialises as `dp_solve`'s
/// `box` object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoxReport {
    /// Which of the three cases, in words.
    pub model: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub singular_stages: Option<usize>,
    /// Expected stage-visits of the optimal policy's error outside the
    /// boxes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_leaving: Option<f64>,
    /// The same under VoIP.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub voip_mass_leaving: Option<f64>,
    /// The bound on the optimal cost's error that the leaving mass
    /// implies, in cost units.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value_bound: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub larger_box: Option<LargerBox>,
    /// The larger box moved the cost by at most twice the discretisation
    /// estimate or 0.1 %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub converged: Option<bool>,
    /// How the boxes were sized, when a pilot Monte Carlo sized them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sizing: Option<String>,
}

impl BoxReport {
    fn exact(model: &'static str) -> BoxReport {
        BoxReport {
            model,
            singular_stages: None,
            mass_leaving: None,
            voip_mass_leaving: None,
            value_bound: None,
            larger_box: None,
            converged: None,
            sizing: None,
        }
    }
}

/// One θ's solve and its quality report.
#[derive(Debug, Clone)]
pub struct ThetaReport {
    pub theta: f64,
    /// The policies of [`ReportOptions::policies`], valued exactly on the
    /// optimum's grids, with the optimum's solution.
    pub comparison: Comparison,
    /// The best period p ≤ `max_period` and its figures.
    pub best_period: (usize, Metrics),
    /// The solve's own E V_0 as a total cost (what the convergence checks
    /// compare against).
    pub backward_cost: f64,
    pub discretisation: Discretisation,
    pub boxes: BoxReport,
    /// Warnings, each one line with the fix: the boxes, a missing
    /// discretisation estimate, policies valued below the optimum.
    pub warnings: Vec<String>,
}

impl ThetaReport {
    /// The optimum's solution (tables, decisions).
    pub fn solution(&self) -> &Solution {
        self.comparison
            .solution
            .as_ref()
            .expect("a report solves the optimum")
    }
    /// The figures of a policy of the report.
    pub fn metrics(&self, id: PolicyId) -> Result<Metrics> {
        self.comparison.metrics(id).ok_or_else(|| {
            SolverError::Core(voi::Error::param(
                "policy",
                id.label(),
                "was not valued by this report",
            ))
        })
    }
    /// The optimum's total cost (its evaluation).
    pub fn optimal_cost(&self) -> f64 {
        self.comparison
            .optimal_cost()
            .expect("a report values the optimum")
    }
    /// (cost − optimum) / optimum.
    pub fn gap(&self, m: &Metrics) -> f64 {
        let o = self.optimal_cost();
        (m.total_cost - o) / o
    }
    /// Every valued policy's figures under keys derived from its name, as
    /// `dp_solve`'s summary.json writes them: `{name}_cost`, `{name}_rate`,
    /// `{name}_mse` and `gap_{name}`; for the optimum `optimal_lqg_cost`
    /// and no gap; for a policy with a search (the tuned proxy)
    /// `{name}_threshold` and `{name}_search`; the best period as
    /// `periodic_best` with `periodic_best_period`. The named periods of
    /// [`ReportOptions::periods`] are left to the caller (a list).
    pub fn keyed_figures(&self) -> serde_json::Map<String, serde_json::Value> {
        use serde_json::json;
        let mut out = serde_json::Map::new();
        let mut put = |name: &str, m: &Metrics, gap: Option<f64>| {
            out.insert(format!("{name}_cost"), json!(m.total_cost));
            out.insert(format!("{name}_rate"), json!(m.rate));
            out.insert(format!("{name}_mse"), json!(m.mse));
            if let Some(g) = gap {
                out.insert(format!("gap_{name}"), json!(g));
            }
        };
        for c in &self.comparison.results {
            match c.policy {
                PolicyId::Periodic { .. } => {}
                PolicyId::Optimal => put(c.policy.name(), &c.metrics, None),
                id => put(id.name(), &c.metrics, Some(self.gap(&c.metrics))),
            }
        }
        let (p, m) = self.best_period;
        put("periodic_best", &m, Some(self.gap(&m)));
        out.insert("periodic_best_period".into(), json!(p));
        if let Some(o) = self.comparison.metrics(PolicyId::Optimal) {
            out.insert("optimal_lqg_cost".into(), json!(o.lqg_cost));
        }
        for c in &self.comparison.results {
            if let Some(s) = c.tuned {
                let name = c.policy.name();
                out.insert(format!("{name}_threshold"), json!(s.threshold));
                out.insert(
                    format!("{name}_search"),
                    json!({
                        "bracket": [s.bracket.0, s.bracket.1],
                        "valuations": s.evaluations,
                        "what": crate::tuned::WHAT,
                    }),
                );
            }
        }
        out
    }
}

impl ThetaReport {
    /// `dp_solve`'s summary.json entry of this θ on a grid of `grid` nodes
    /// per axis: `theta`, `grid`, `discretisation_error`, `box`, every
    /// policy's figures ([`ThetaReport::keyed_figures`]), `warnings` when
    /// there are any, and the periodic schedules valued by name as
    /// `periodic` (a list of `period`, `cost`, `rate`, `mse`, `gap`, and
    /// `offset` when not 0), when there are any.
    pub fn summary(&self, grid: usize) -> serde_json::Value {
        use serde_json::json;
        let mut summary = json!({
            "theta": self.theta,
            "grid": grid,
            "discretisation_error": self.discretisation.error,
            "box": self.boxes,
        });
        if let Some(fields) = summary.as_object_mut() {
            fields.extend(self.keyed_figures());
        }
        if !self.warnings.is_empty() {
            summary["warnings"] = json!(self.warnings);
        }
        let named: Vec<serde_json::Value> = self
            .comparison
            .results
            .iter()
            .filter_map(|c| {
                let (period, offset) = c.policy.schedule()?;
                let m = &c.metrics;
                let mut e = json!({
                    "period": period,
                    "cost": m.total_cost,
                    "rate": m.rate,
                    "mse": m.mse,
                    "gap": self.gap(m),
                });
                if offset != 0 {
                    e["offset"] = json!(offset);
                }
                Some(e)
            })
            .collect();
        if !named.is_empty() {
            summary["periodic"] = json!(named);
        }
        summary
    }
}

/// Solves `model` at θ and reports: the policies of `ropts` valued exactly
/// on the optimum's grids (`observer` told of the optimum's solve only), the
/// best period, the discretisation estimate (a grid of half the
/// resolution), what the boxes are worth ([`BoxReport`]; refused beyond
/// `ropts.box_tolerance`), and the warnings.
pub fn report(
    model: &Model,
    theta: f64,
    ropts: &ReportOptions,
    opts: &SolveOptions,
    observer: Option<Observer>,
) -> Result<ThetaReport> {
    ropts.check()?;
    let t = model.target();
    let ids = ropts.policies(t.trigger());
    let comparison = compare(&t, theta, &ids, &opts.with_observer(observer))?;
    let sol = comparison
        .solution
        .as_ref()
        .expect("the optimum is among the policies");
    // The solve's own E V_0: what the convergence checks (coarse grid,
    // larger box) compare against solves of theirs. Every printed figure
    // of the optimum (cost, rate, mse) is its evaluation.
    let backward_cost = t.cost_of(sol.expected_cost);
    let metric = |id: PolicyId| {
        comparison
            .metrics(id)
            .expect("every policy of the report is compared")
    };
    let optimal_cost = metric(PolicyId::Optimal).total_cost;
    let voip_rate = metric(PolicyId::Voip).rate;
    let best = best_period(&t, theta, ropts.max_period)?.ok_or_else(|| {
        SolverError::Core(voi::Error::param(
            "max_period",
            ropts.max_period,
            "must be at least 1",
        ))
    })?;
    let d = discretisation_error(&t, theta, opts, backward_cost)?;
    let (boxes, mut warnings) = box_check(
        model,
        theta,
        sol,
        backward_cost,
        d.error,
        opts,
        ropts.box_tolerance,
        voip_rate,
    )?;
    if d.error.is_nan() {
        warnings.push(format!(
            "θ = {theta}: no discretisation estimate: the grid of half the resolution ({} nodes per axis, grade {}) is too coarse for this problem's boxes, so this result's resolution is unknown; compare it with a finer --grid",
            d.coarse_grid,
            opts.grade()
        ));
    }
    // A policy valued below the optimum by more than the resolution.
    let mut below = below_optimum(&comparison, d.error);
    if optimal_cost - best.1.total_cost > d.error {
        below.push((PolicyId::periodic(best.0), optimal_cost - best.1.total_cost));
    }
    if !below.is_empty() {
        warnings.push(resolution_warning(theta, optimal_cost, &below, d.error));
    }
    // First: a figure of the table was changed (a negative rate shown as
    // 0) or is impossible (a cost below the least possible).
    let mut first = impossible_cost_warnings(&t, &comparison);
    first.extend(unresolved_rate_warnings(&comparison));
    warnings.splice(0..0, first);
    Ok(ThetaReport {
        theta,
        comparison,
        best_period: best,
        backward_cost,
        discretisation: d,
        boxes,
        warnings,
    })
}

/// [`BoxReport`] of a solve whose backward cost is `optimal_cost`, with the
/// warnings when the box is not good enough.
#[allow(clippy::too_many_arguments)]
fn box_check(
    model: &Model,
    theta: f64,
    sol: &Solution,
    optimal_cost: f64,
    disc: f64,
    opts: &SolveOptions,
    box_tolerance: Option<f64>,
    voip_rate: f64,
) -> Result<(BoxReport, Vec<String>)> {
    let singular = sol.prep.singular.iter().filter(|&&s| s).count();
    if theta <= 0.0 {
        return Ok((
            BoxReport::exact(
                "exact: with θ ≤ 0 sending is optimal everywhere, the box does not matter",
            ),
            Vec::new(),
        ));
    }
    if singular == 0 {
        return Ok((
            BoxReport::exact(
                "exact: every stage weight is definite and every boundary node of every box sends (checked)",
            ),
            Vec::new(),
        ));
    }
    let t = model.target();
    let mass = sol.box_mass()?;
    // In the units of the costs (a difference of expected totals).
    let bound = t.cost_of(mass.value_bound) - t.cost_of(0.0);
    let scale = LARGER_BOX;
    let bigger = opts.with_larger_box(scale)?;
    // The solve's own boxes widened (not sized again): the same problem
    // on boxes `scale` times as wide at about the same spacing.
    let wide = Arc::new(sol.prep.with_larger_box(scale, &bigger)?);
    let big_cost = t.cost_of(dp::solve_cost(wide, theta, &bigger)?);
    let change = (big_cost - optimal_cost).abs();
    let tolerance = (2.0 * disc).max(1e-3 * optimal_cost.abs());
    let converged = change <= tolerance;
    if let Some(rel) = box_tolerance {
        let worst = change.max(bound);
        if worst > rel * optimal_cost.abs() {
            return Err(SolverError::BoxTolerance {
                theta,
                worst,
                tolerance: rel,
                limit: rel * optimal_cost.abs(),
            });
        }
    }
    let mut warnings = Vec::new();
    if !converged {
        warnings.push(format!(
            "θ = {theta}: the optimal cost changes by {change:.3e} (more than {tolerance:.3e}, twice the discretisation error or 0.1 %) with boxes {scale} times as wide: raise --margin or --grid"
        ));
    }
    // The proxy's error may go where the optimum's does not: the grid
    // values it as sending near and beyond a singular box's edge, which
    // the proxy does not do.
    let voip = voi::policy::Voip::new(t.trigger(), theta)?;
    let voip_mass = dp::policy_box_mass(sol.par, &sol.workspace, &sol.prep, &voip)?;
    let per_step = voip_mass / sol.stages() as f64;
    if per_step > VOIP_MASS_SHARE * voip_rate {
        warnings.push(format!(
            "θ = {theta}: VoIP's error reaches the edge of the grid's boxes, where the grid's valuation sends and VoIP does not, in {per_step:.2e} of its stages, against a valued send rate of {} a stage: its grid figures may be far off; simulate it (simulate --policy voip --theta {theta})",
            if voip_rate == 0.0 { "0".to_string() } else { format!("{voip_rate:.2e}") }
        ));
    }
    if bound > tolerance {
        warnings.push(format!(
            "θ = {theta}: {:.3e} of the error's mass leaves the box under the optimal policy, which can move its cost by up to {bound:.3e}: raise --margin",
            mass.total
        ));
    }
    let report = BoxReport {
        model: "singular stage weights: the grid's value is that of sending outside each box (docs/singular.md)",
        singular_stages: Some(singular),
        mass_leaving: Some(mass.total),
        voip_mass_leaving: Some(voip_mass),
        value_bound: Some(bound),
        larger_box: Some(LargerBox {
            scale,
            grid: bigger.grid(),
            optimal_cost: big_cost,
            change,
        }),
        converged: Some(converged),
        sizing: sol.prep.piloted.then(|| {
            format!(
                "boxes, strip axes and strip grading from a pilot Monte Carlo of VoIP ({} trials; docs/graded.md)",
                dp::PILOT_TRIALS
            )
        }),
    };
    Ok((report, warnings))
}
