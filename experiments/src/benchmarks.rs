//! The benchmark-plant study (`[benchmarks]` specs, issue 14 item 4): on
//! each benchmark plant the exact optimum against the paper's VoI proxy
//! (VoIP), the AoI-based rule, the best period and the age-optimal
//! schedule, on the lossless constant-delay channel of the plant's preset;
//! gaps against θ and at equal send rates, and Monte Carlo checks of the
//! DP's predictions (docs/benchmarks.md).
//!
//! ```toml
//! [benchmarks]
//! name = "benchmarks"
//! seed = 14
//! trials = 20000       # pilot Monte Carlo trials of each DP-vs-MC check
//! mc_se = 0.0005       # then enough trials for se(Ψ) ≤ 0.05 % of Ψ ...
//! max_trials = 1000000 # ... but at most these
//! max_period = 20      # periods tried for "periodic, best period"
//! near_optimal = 0.01  # a max gap below this counts as near-optimal
//!
//! [[benchmarks.plant]]
//! preset = "paper"
//! grid = 65
//! thetas = [0.01, 0.03, 0.1, 0.3]
//! mc_thetas = [0.3]    # where the DP is checked by Monte Carlo
//! ```
//!
//! The work is one cell per (plant, θ), which is what `reproduce --shard`
//! splits; the equal-rate comparison, the figures and the REPORT are
//! computed from the rows alone, so a merge of shards is the single run.
//!
//! Certified gaps (MODEL.md §10, docs/certify.md): with `certify_trials`
//! set, each plant with `certify = true` and each `[[benchmarks.beyond_grid]]`
//! plant (no grid: Monte Carlo and bound only) gets one more cell per θ,
//! after the grid cells: `voi_solvers::certify` — the information-relaxation
//! bound and VoIP, the tuned proxy, the fitted VoI trigger, AoI, the best
//! period and the age-optimal schedule on its trials — as rows of kind
//! `certified` (`certified.csv`, the REPORT's section on certified gaps).
//!
//! ```toml
//! certify_trials = 4000
//! [[benchmarks.beyond_grid]]
//! preset = "mass_chain_6"
//! thetas = [0.3, 1.0, 3.0]
//! ```

use crate::reproduce::{Check, DpPoint, McPoint};
use crate::shard::Cells;
use crate::CliError;
use serde::{Deserialize, Serialize};
use std::path::Path;
use voi::montecarlo::McConfig;
use voi::{NcsProblem, System};
use voi_solvers::{best_period, compare, dp, PolicyId, SolveOptions, SolveParams, Target};

/// One plant of the study.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// A `voi::preset` name.
    pub preset: String,
    /// DP grid nodes per axis (odd).
    pub grid: usize,
    /// Grading of the DP's grids (0: uniform; dp_solve's --grade,
    /// docs/graded.md).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub grade: f64,
    /// Prices θ of the sweep.
    pub thetas: Vec<f64>,
    /// The θ (among `thetas`) at which the optimum and VoIP are simulated.
    #[serde(default)]
    pub mc_thetas: Vec<f64>,
    /// Certify every θ too (the spec's `certify_trials`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub certify: bool,
}

/// A plant beyond the grid: certified at its θ (Monte Carlo and bound).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeyondSpec {
    pub preset: String,
    pub thetas: Vec<f64>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn is_zero_usize(x: &usize) -> bool {
    *x == 0
}

impl PlantSpec {
    /// The grid as the REPORT and the figure name it: "21", or "21,
    /// grade 3" on a graded grid.
    /// ", graded (α = 3, docs/graded.md)" on a graded grid, else "".
    pub fn grade_note(&self) -> String {
        if self.grade > 0.0 {
            format!(", graded (α = {}, docs/graded.md)", self.grade)
        } else {
            String::new()
        }
    }
    pub fn grid_label(&self) -> String {
        if self.grade > 0.0 {
            format!("{}, grade {}", self.grid, self.grade)
        } else {
            self.grid.to_string()
        }
    }
}

/// The `[benchmarks]` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchSpec {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub seed: u64,
    /// Monte Carlo trials of each DP-vs-MC check: the pilot run; more
    /// are run when its standard error of Ψ is above `mc_se`.
    pub trials: usize,
    /// The standard error of Ψ, relative to Ψ, that every policy's check
    /// must reach: the pilot's se sets the trials of the check (at most
    /// `max_trials`).
    #[serde(default = "default_mc_se")]
    pub mc_se: f64,
    #[serde(default = "default_max_trials")]
    pub max_trials: usize,
    #[serde(default = "default_max_period")]
    pub max_period: usize,
    /// The proxy is called near-optimal on a plant when its largest gap
    /// over the θ sweep is below this (relative).
    #[serde(default = "default_near")]
    pub near_optimal: f64,
    pub plant: Vec<PlantSpec>,
    /// Monte Carlo trials of each certified cell (0: none).
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub certify_trials: usize,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beyond_grid: Vec<BeyondSpec>,
}

fn default_mc_se() -> f64 {
    5e-4
}
fn default_max_trials() -> usize {
    1_000_000
}
fn default_max_period() -> usize {
    voi_solvers::DEFAULT_MAX_PERIOD
}
fn default_near() -> f64 {
    0.01
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    benchmarks: BenchSpec,
}

/// A checked study.
#[derive(Debug, Clone)]
pub struct Study {
    pub spec: BenchSpec,
    pub systems: Vec<System>,
    /// (plant index, θ index) of each cell.
    cells: Vec<(usize, usize)>,
    /// The systems of `beyond_grid`.
    pub beyond_systems: Vec<System>,
    /// The certified cells, after the grid cells: (plant, θ).
    certified: Vec<(Certifiable, f64)>,
    /// The policies a grid cell values, the optimum first:
    /// [`PolicyId::STATE_AND_AGE`]; each gives a `theta` row named by its
    /// label (a caller may add its own, [`PolicyId::Custom`]).
    pub policies: Vec<PolicyId>,
}

/// Which plant a certified cell is of.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Certifiable {
    Grid(usize),
    Beyond(usize),
}

fn bad(field: &str, why: impl std::fmt::Display) -> CliError {
    CliError::input(format!("spec: benchmarks.{field}: {why}"))
}

/// Parses and checks a `[benchmarks]` spec.
pub fn parse(text: &str) -> Result<Study, CliError> {
    let file: File = crate::parse_toml(text)?;
    let s = file.benchmarks;
    if s.name.trim().is_empty() {
        return Err(bad("name", "must not be empty"));
    }
    if s.trials < 2 {
        return Err(bad("trials", format!("{} (need at least 2)", s.trials)));
    }
    if !(s.mc_se > 0.0 && s.mc_se.is_finite()) {
        return Err(bad(
            "mc_se",
            format!("{} (need a positive number)", s.mc_se),
        ));
    }
    if s.max_trials < s.trials {
        return Err(bad(
            "max_trials",
            format!("{} (need at least trials = {})", s.max_trials, s.trials),
        ));
    }
    if s.max_period == 0 {
        return Err(bad("max_period", "must be at least 1"));
    }
    if !(s.near_optimal > 0.0 && s.near_optimal.is_finite()) {
        return Err(bad(
            "near_optimal",
            format!("{}; must be > 0", s.near_optimal),
        ));
    }
    if s.plant.is_empty() {
        return Err(bad("plant", "give at least one [[benchmarks.plant]]"));
    }
    let mut systems = Vec::new();
    let mut cells = Vec::new();
    for (i, p) in s.plant.iter().enumerate() {
        let f = |x: &str| format!("plant[{i}].{x}");
        if s.plant[..i].iter().any(|q| q.preset == p.preset) {
            return Err(bad(&f("preset"), format!("`{}` given twice", p.preset)));
        }
        let sys = voi::preset(&p.preset)?;
        if sys.delay_exceeds_horizon() {
            return Err(bad(&f("preset"), "the delay exceeds the horizon"));
        }
        SolveParams {
            grid: p.grid,
            ..SolveParams::default()
        }
        .check()
        .map_err(|e| bad(&f("grid"), e))?;
        SolveParams {
            grade: p.grade,
            ..SolveParams::default()
        }
        .check()
        .map_err(|e| bad(&f("grade"), e))?;
        if p.thetas.is_empty() {
            return Err(bad(&f("thetas"), "give at least one θ"));
        }
        for &t in &p.thetas {
            voi::policy::check_theta(t).map_err(|e| bad(&f("thetas"), e))?;
        }
        if p.thetas.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(&f("thetas"), "must be increasing"));
        }
        if let Some(t) = p.mc_thetas.iter().find(|t| !p.thetas.contains(t)) {
            return Err(bad(&f("mc_thetas"), format!("{t} is not one of thetas")));
        }
        systems.push(sys);
        cells.extend((0..p.thetas.len()).map(|j| (i, j)));
    }
    let wants = s.plant.iter().any(|p| p.certify) || !s.beyond_grid.is_empty();
    if wants && s.certify_trials < 2 {
        return Err(bad(
            "certify_trials",
            format!(
                "{} (certified plants need at least 2 trials)",
                s.certify_trials
            ),
        ));
    }
    let mut certified = Vec::new();
    for (i, p) in s.plant.iter().enumerate().filter(|(_, p)| p.certify) {
        if let Some(t) = p.thetas.iter().find(|&&t| t <= 0.0) {
            return Err(bad(
                &format!("plant[{i}].thetas"),
                format!("{t}: certify needs θ > 0"),
            ));
        }
        certified.extend(p.thetas.iter().map(|&t| (Certifiable::Grid(i), t)));
    }
    let mut beyond_systems = Vec::new();
    for (i, b) in s.beyond_grid.iter().enumerate() {
        let f = |x: &str| format!("beyond_grid[{i}].{x}");
        if s.plant.iter().any(|q| q.preset == b.preset)
            || s.beyond_grid[..i].iter().any(|q| q.preset == b.preset)
        {
            return Err(bad(&f("preset"), format!("`{}` given twice", b.preset)));
        }
        let sys = voi::preset(&b.preset)?;
        if b.thetas.is_empty() {
            return Err(bad(&f("thetas"), "give at least one θ"));
        }
        if let Some(t) = b.thetas.iter().find(|&&t| !(t.is_finite() && t > 0.0)) {
            return Err(bad(&f("thetas"), format!("{t}: certify needs θ > 0")));
        }
        if b.thetas.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(&f("thetas"), "must be increasing"));
        }
        certified.extend(b.thetas.iter().map(|&t| (Certifiable::Beyond(i), t)));
        beyond_systems.push(sys);
    }
    Ok(Study {
        spec: s,
        systems,
        cells,
        beyond_systems,
        certified,
        policies: PolicyId::STATE_AND_AGE.to_vec(),
    })
}

/// Monte Carlo of a policy beside its DP prediction: (DP − MC)/se of each
/// figure.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct McCheck {
    pub mc: McPoint,
    /// The trials of the check (the pilot's, or as many as `mc_se` asked).
    #[serde(default)]
    pub trials: usize,
    pub z_total: Option<f64>,
    pub z_rate: Option<f64>,
    pub z_mse: Option<f64>,
}

/// One policy on one plant: at a θ (`kind` = "theta"), or one period of
/// the periodic curve (`kind` = "period", θ-free: its rate and lqg cost).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    pub plant: String,
    pub grid: usize,
    pub kind: String,
    /// The price θ (0 for "period" rows).
    pub theta: f64,
    /// optimal, voip, aoi, age_optimal, periodic_best (theta rows);
    /// periodic (period rows).
    pub policy: String,
    /// The period of periodic_best and periodic rows (0 otherwise).
    pub period: usize,
    /// The DP's exact valuation of the policy on the grid.
    pub dp: DpPoint,
    /// (Ψ − Ψ_opt)/Ψ_opt at this θ, Ψ_opt the optimum's valuation on the
    /// same grid (theta rows).
    pub gap: Option<f64>,
    /// |Ψ*_grid − Ψ*_coarse| of the optimum's solve value against a grid
    /// of half the resolution (dp_solve's discretisation_error).
    pub discretisation_error: f64,
    /// discretisation_error + |Ψ_opt(evaluation) − Ψ*(solve)|: how far
    /// below another policy the optimum's reported cost can be by grid
    /// error alone.
    pub tolerance: f64,
    #[serde(default)]
    pub mc: Option<McCheck>,
    /// An "equal_rate" row: how the rule was matched to the optimum's
    /// rate at θ (its figures are those of the matched rule or mixture).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matched: Option<Matched>,
    /// A "certified" row: the policy against the information-relaxation
    /// bound on the same trials (its figures in `dp` are by `method`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certified: Option<CertifiedRow>,
}

/// One policy of a certified cell ([`voi_solvers::certify`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CertifiedRow {
    /// `monte_carlo` (on the bound's trials) or `exact`.
    pub method: String,
    pub cost_se: f64,
    pub lower_bound: f64,
    pub lower_bound_se: f64,
    /// (cost − bound)/bound and its se (paired differences).
    pub gap_to_bound: f64,
    pub gap_to_bound_se: f64,
    /// The cell's best policy (as its row names it) and its cost.
    pub best: String,
    pub best_cost: f64,
    /// The tuned proxy's θ′.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
    pub trials: usize,
}

/// How an equal-rate row's rule meets the optimum's rate
/// ([`voi_solvers::equal_rate::match_rate`]): the rule at θ′ = `theta_lo`
/// with weight `weight_lo` and the rule at `theta_hi` with the rest (one
/// rule when the weight is 0 or 1).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Matched {
    pub theta_lo: f64,
    pub theta_hi: f64,
    pub weight_lo: f64,
    /// |rate − the optimum's rate|.
    pub residual: f64,
    /// Valuations the search took (each one T_σ pass or schedule
    /// recursion, never a solve).
    pub evaluations: usize,
}

impl Matched {
    /// θ′ of the single rule, or None for a mixture.
    pub fn single_theta(&self) -> Option<f64> {
        if self.weight_lo == 1.0 {
            Some(self.theta_lo)
        } else if self.weight_lo == 0.0 {
            Some(self.theta_hi)
        } else {
            None
        }
    }
}

impl Study {
    /// The solver options of plant i (its grid and grade).
    pub fn opts(&self, i: usize) -> Result<SolveOptions, CliError> {
        Ok(SolveParams {
            grid: self.spec.plant[i].grid,
            grade: self.spec.plant[i].grade,
            cancel: Some(crate::interrupt_flag()),
            ..SolveParams::default()
        }
        .check()?)
    }

    /// Checks what can fail before long work (grids, boxes).
    pub fn precheck(&self) -> Result<(), CliError> {
        for (i, p) in self.spec.plant.iter().enumerate() {
            let ncs = NcsProblem::new(&self.systems[i])?;
            dp::prepare(&ncs.trigger, p.thetas[0], &self.opts(i)?)?;
        }
        Ok(())
    }

    fn cell(&self, c: usize) -> Result<Vec<Row>, CliError> {
        let (i, j) = self.cells[c];
        let p = &self.spec.plant[i];
        let theta = p.thetas[j];
        let opts = self.opts(i)?;
        let ncs = NcsProblem::new(&self.systems[i])?;
        let target = Target::Plant(&ncs);
        let ids = &self.policies;
        if ids.first() != Some(&PolicyId::Optimal) {
            return Err(CliError::internal(
                "a benchmark cell values the optimum first (Study::policies)",
            ));
        }
        let cmp = compare(&target, theta, ids, &opts)?;
        let solve_cost = cmp
            .backward_cost(&target)
            .ok_or_else(|| CliError::internal("the optimum was not solved"))?;
        let (best_p, best_m) = best_period(&target, theta, self.spec.max_period)?
            .ok_or_else(|| CliError::internal("no period evaluated"))?;
        // Discretisation error as dp_solve estimates it: the optimum's
        // value against a grid of half the resolution.
        let disc = voi_solvers::discretisation_error(&target, theta, &opts, solve_cost)?.error;
        let opt = cmp
            .metrics(PolicyId::Optimal)
            .ok_or_else(|| CliError::internal("optimal not compared"))?;
        let tolerance = disc + (opt.total_cost - solve_cost).abs();
        // Every compared policy against a Monte Carlo of the same rules
        // (the triggering problem with the conditional-expectation stage
        // cost, common random numbers: voi_solvers::validate).
        // A pilot of `trials`; then as many trials as bring the se of Ψ of
        // every rule valued on the grid to `mc_se` of Ψ (the se falls as
        // 1/√trials), at most `max_trials`. Schedule-only rules, valued
        // exactly without a grid, are checked at the same trials.
        let mc: Option<Vec<McCheck>> = if p.mc_thetas.contains(&theta) {
            let run = |trials: usize| {
                let cfg = McConfig {
                    trials,
                    seed: self.spec.seed,
                    trace_trial: None,
                };
                voi_solvers::validate(&target, &cmp, &cfg, &crate::interrupt_flag())
            };
            let mut v = run(self.spec.trials)?;
            let worst = v.max_se_relative_on_grid();
            if worst > self.spec.mc_se {
                let more = self.spec.trials as f64 * (worst / self.spec.mc_se).powi(2) * 1.05;
                v = run((more.ceil() as usize).min(self.spec.max_trials))?;
            }
            let z = |a: &voi_solvers::validate::Agreement| Some(a.z());
            Some(
                v.policies
                    .iter()
                    .map(|a| McCheck {
                        mc: McPoint {
                            rate: a.rate.mc,
                            mse: a.mse.mc,
                            lqg_cost: a.lqg_cost.mc,
                            total_cost: a.total_cost.mc,
                        },
                        trials: v.trials,
                        z_total: z(&a.total_cost),
                        z_rate: z(&a.rate),
                        z_mse: z(&a.mse),
                    })
                    .collect(),
            )
        } else {
            None
        };
        let mut rows = Vec::new();
        let row = |policy: &str, period: usize, m: voi::Metrics, mc: Option<McCheck>| Row {
            plant: p.preset.clone(),
            grid: p.grid,
            kind: "theta".into(),
            theta,
            policy: policy.into(),
            period,
            dp: DpPoint::from(m),
            gap: Some((m.total_cost - opt.total_cost) / opt.total_cost),
            discretisation_error: disc,
            tolerance,
            mc,
            matched: None,
            certified: None,
        };
        for (k, &id) in ids.iter().enumerate() {
            let m = cmp
                .metrics(id)
                .ok_or_else(|| CliError::internal("not compared"))?;
            let mcp = mc.as_ref().and_then(|v| v.get(k).cloned());
            rows.push(row(&id.label(), 0, m, mcp));
        }
        rows.push(row("periodic_best", best_p, best_m, None));
        // Equal rate: VoIP, AoI and the age-optimal schedule at the
        // optimum's rate, each search step one exact valuation
        // (voi_solvers::equal_rate; VoIP on this comparison's grids).
        for id in [PolicyId::Voip, PolicyId::Aoi, PolicyId::AgeOptimal] {
            let Some(m) = voi_solvers::equal_rate::match_rate(&target, &cmp, id, opt.rate, &opts)?
            else {
                continue;
            };
            rows.push(Row {
                plant: p.preset.clone(),
                grid: p.grid,
                kind: "equal_rate".into(),
                theta,
                policy: id.name().into(),
                period: 0,
                dp: DpPoint {
                    rate: m.rate(),
                    mse: m.mse(),
                    lqg_cost: m.lqg_cost(),
                    total_cost: m.lqg_cost() + theta * m.rate(),
                },
                gap: Some((m.lqg_cost() - opt.lqg_cost) / opt.lqg_cost),
                discretisation_error: disc,
                tolerance,
                mc: None,
                certified: None,
                matched: Some(Matched {
                    theta_lo: m.lo.theta,
                    theta_hi: m.hi.theta,
                    weight_lo: m.weight_lo,
                    residual: m.residual(),
                    evaluations: m.evaluations,
                }),
            });
        }
        // The periodic curve (θ-free) once per plant, with its first θ.
        if j == 0 {
            let periods = voi_solvers::compare::periods_searched(
                self.spec.max_period,
                target.trigger().stages(),
            );
            for per in 1..=periods {
                let id = PolicyId::periodic(per);
                let m = compare(&target, 0.0, &[id], &opts)?
                    .metrics(id)
                    .ok_or_else(|| CliError::internal("not compared"))?;
                rows.push(Row {
                    plant: p.preset.clone(),
                    grid: p.grid,
                    kind: "period".into(),
                    theta: 0.0,
                    policy: "periodic".into(),
                    period: per,
                    dp: DpPoint::from(m),
                    gap: None,
                    discretisation_error: 0.0,
                    tolerance: 0.0,
                    mc: None,
                    matched: None,
                    certified: None,
                });
            }
        }
        Ok(rows)
    }
}

impl Study {
    /// A certified cell: the bound and every implementable policy at θ.
    fn certified_cell(&self, which: Certifiable, theta: f64) -> Result<Vec<Row>, CliError> {
        let (system, preset, grid) = match which {
            Certifiable::Grid(i) => (
                &self.systems[i],
                &self.spec.plant[i].preset,
                self.spec.plant[i].grid,
            ),
            Certifiable::Beyond(i) => {
                (&self.beyond_systems[i], &self.spec.beyond_grid[i].preset, 0)
            }
        };
        let ncs = NcsProblem::new(system)?;
        let opts = voi_solvers::certify::CertifyOptions {
            trials: self.spec.certify_trials,
            seed: self.spec.seed,
            max_period: self.spec.max_period,
            ..Default::default()
        };
        let c = voi_solvers::certify::certify(
            &Target::Plant(&ncs),
            theta,
            &opts,
            &crate::interrupt_flag(),
        )?;
        let best_cost = c
            .policies
            .iter()
            .map(|p| p.cost)
            .fold(f64::INFINITY, f64::min);
        let mut rows = c
            .policies
            .iter()
            .map(|p| Row {
                plant: preset.clone(),
                grid,
                kind: "certified".into(),
                theta,
                policy: if p.period.is_some() {
                    "periodic_best".into()
                } else {
                    p.name.clone()
                },
                period: p.period.unwrap_or(0),
                dp: DpPoint {
                    rate: p.rate,
                    mse: p.mse,
                    lqg_cost: p.cost - theta * p.rate,
                    total_cost: p.cost,
                },
                gap: None,
                discretisation_error: 0.0,
                tolerance: 0.0,
                mc: None,
                matched: None,
                certified: Some(CertifiedRow {
                    method: p.method.into(),
                    cost_se: p.cost_se,
                    lower_bound: c.lower_bound,
                    lower_bound_se: c.lower_bound_se,
                    gap_to_bound: p.gap_relative,
                    gap_to_bound_se: p.gap_se / c.lower_bound,
                    best: String::new(),
                    best_cost,
                    threshold: p.threshold,
                    trials: c.trials,
                }),
            })
            .collect::<Vec<Row>>();
        // The best policy as the rows name it (`periodic_best`, not the
        // label `periodic:P`), so that a row can be matched to it.
        let best = rows
            .iter()
            .min_by(|a, b| a.dp.total_cost.total_cmp(&b.dp.total_cost))
            .map(|r| r.policy.clone())
            .unwrap_or_default();
        for r in &mut rows {
            if let Some(c) = r.certified.as_mut() {
                c.best = best.clone();
            }
        }
        Ok(rows)
    }
}

impl Cells for Study {
    type Row = Row;
    fn count(&self) -> usize {
        self.cells.len() + self.certified.len()
    }
    fn run(&self, j: usize) -> Result<Vec<Row>, CliError> {
        match j.checked_sub(self.cells.len()) {
            None => self.cell(j),
            Some(c) => {
                let (which, theta) = self.certified[c];
                self.certified_cell(which, theta)
            }
        }
    }
}

/// One policy at one plant's target rate: the equal-rate comparison.
#[derive(Debug, Clone, Serialize)]
pub struct EqualRateRow {
    pub plant: String,
    /// The optimum's DP send rate at `theta` (the target rate).
    pub rate: f64,
    /// The θ of the optimum whose rate this is.
    pub theta: f64,
    pub policy: String,
    /// The policy's lqg cost J = Ψ − θ′·rate per step at that rate: of
    /// the rule at the θ′ whose exact rate meets it (VoIP), or of the
    /// mixture (one rule drawn per run) of the two adjacent rules whose
    /// rates bracket it (AoI and the age-optimal schedule at the step of
    /// their rate in θ′; periodic: two adjacent periods), which is exact
    /// for that mixture.
    pub lqg_cost: f64,
    /// How: "θ′ = …" or "mixture of θ′ …" / "mixture of periods p, p+1".
    pub how: String,
    /// The optimum's lqg cost at its own rate.
    pub optimal_lqg_cost: f64,
    /// (J − J_opt)/J_opt.
    pub gap: f64,
    /// The optimum's tolerance at θ over J_opt: by Lagrangian duality no
    /// policy with the optimum's rate has J below J_opt − tolerance.
    pub tolerance_rel: f64,
    /// The error of `gap`: tolerance_rel plus the relative rate residual
    /// of the match (J changes with the rate by about as much, relatively).
    pub gap_error: f64,
}

/// A line of benchmarks.csv: a [`Row`] other than a certified one, its
/// Monte Carlo check's figures empty where it has none.
#[derive(Serialize, Default)]
struct BenchCsv<'a> {
    plant: &'a str,
    grid: usize,
    kind: &'a str,
    theta: f64,
    policy: &'a str,
    period: usize,
    dp_total_cost: f64,
    dp_lqg_cost: f64,
    dp_rate: f64,
    dp_mse: f64,
    gap: Option<f64>,
    discretisation_error: f64,
    tolerance: f64,
    mc_total_cost: Option<f64>,
    mc_total_cost_se: Option<f64>,
    mc_rate: Option<f64>,
    mc_rate_se: Option<f64>,
    mc_mse: Option<f64>,
    mc_mse_se: Option<f64>,
    z_total: Option<f64>,
    z_rate: Option<f64>,
    z_mse: Option<f64>,
    mc_trials: Option<usize>,
}

impl<'a> BenchCsv<'a> {
    fn of(r: &'a Row) -> BenchCsv<'a> {
        let m = r.mc.as_ref();
        BenchCsv {
            plant: &r.plant,
            grid: r.grid,
            kind: &r.kind,
            theta: r.theta,
            policy: &r.policy,
            period: r.period,
            dp_total_cost: r.dp.total_cost,
            dp_lqg_cost: r.dp.lqg_cost,
            dp_rate: r.dp.rate,
            dp_mse: r.dp.mse,
            gap: r.gap,
            discretisation_error: r.discretisation_error,
            tolerance: r.tolerance,
            mc_total_cost: m.map(|m| m.mc.total_cost.mean),
            mc_total_cost_se: m.map(|m| m.mc.total_cost.se),
            mc_rate: m.map(|m| m.mc.rate.mean),
            mc_rate_se: m.map(|m| m.mc.rate.se),
            mc_mse: m.map(|m| m.mc.mse.mean),
            mc_mse_se: m.map(|m| m.mc.mse.se),
            z_total: m.and_then(|m| m.z_total),
            z_rate: m.and_then(|m| m.z_rate),
            z_mse: m.and_then(|m| m.z_mse),
            mc_trials: m.map(|m| m.trials),
        }
    }
}

/// A line of equal_rate.csv.
#[derive(Serialize, Default)]
struct EqualRateCsv<'a> {
    plant: &'a str,
    rate: f64,
    theta: f64,
    policy: &'a str,
    lqg_cost: f64,
    optimal_lqg_cost: f64,
    gap: f64,
    tolerance_rel: f64,
    gap_error: f64,
    how: &'a str,
}

impl<'a> EqualRateCsv<'a> {
    fn of(r: &'a EqualRateRow) -> EqualRateCsv<'a> {
        EqualRateCsv {
            plant: &r.plant,
            rate: r.rate,
            theta: r.theta,
            policy: &r.policy,
            lqg_cost: r.lqg_cost,
            optimal_lqg_cost: r.optimal_lqg_cost,
            gap: r.gap,
            tolerance_rel: r.tolerance_rel,
            gap_error: r.gap_error,
            how: &r.how,
        }
    }
}

/// A point of the gap figure (gap_vs_theta.csv): the gap in %.
#[derive(Serialize, Default)]
struct GapCsv<'a> {
    plant: &'a str,
    theta: f64,
    policy: &'a str,
    gap_pct: f64,
}

/// A line of certified.csv: a certified rule's cost, the bound below the
/// optimum and the gaps.
#[derive(Serialize, Default)]
struct CertifiedCsv<'a> {
    plant: &'a str,
    grid: usize,
    theta: f64,
    policy: &'a str,
    period: usize,
    method: &'a str,
    cost: f64,
    cost_se: f64,
    rate: f64,
    mse: f64,
    lower_bound: f64,
    lower_bound_se: f64,
    gap_to_bound: f64,
    gap_to_bound_se: f64,
    gap_to_best: f64,
    optimal_exact: Option<f64>,
    gap_exact: Option<f64>,
    trials: usize,
}

/// The shown θ policies: name, palette slot, label.
const THETA_POLICIES: [(&str, usize, &str); 4] = [
    ("voip", 1, "VoIP (paper's proxy)"),
    ("aoi", 2, "AoI-based"),
    ("periodic_best", 3, "periodic, best period"),
    ("age_optimal", 4, "age-optimal"),
];

/// The equal-rate rows of the study: VoIP, AoI and age-optimal from the
/// cells' "equal_rate" rows, periodic from its curve (the mixture of the
/// two adjacent periods whose rates bracket the optimum's).
pub fn equal_rate(rows: &[Row], plants: &[String]) -> Vec<EqualRateRow> {
    let mut out = Vec::new();
    for plant in plants {
        let mut periodic: Vec<(f64, f64, usize)> = rows
            .iter()
            .filter(|r| &r.plant == plant && r.policy == "periodic" && r.kind == "period")
            .map(|r| (r.dp.rate, r.dp.lqg_cost, r.period))
            .collect();
        periodic.sort_by(|a, b| a.0.total_cmp(&b.0));
        let opts = rows
            .iter()
            .filter(|r| &r.plant == plant && r.kind == "theta" && r.policy == "optimal");
        for o in opts {
            let tolerance_rel = o.tolerance / o.dp.lqg_cost;
            let mut push = |policy: &str, j: f64, how: String, residual: f64| {
                out.push(EqualRateRow {
                    plant: plant.clone(),
                    rate: o.dp.rate,
                    theta: o.theta,
                    policy: policy.to_string(),
                    lqg_cost: j,
                    how,
                    optimal_lqg_cost: o.dp.lqg_cost,
                    gap: (j - o.dp.lqg_cost) / o.dp.lqg_cost,
                    tolerance_rel,
                    gap_error: tolerance_rel + residual / o.dp.rate,
                });
            };
            for pol in ["voip", "aoi", "age_optimal"] {
                let Some(e) = rows.iter().find(|r| {
                    &r.plant == plant
                        && r.kind == "equal_rate"
                        && r.policy == pol
                        && r.theta == o.theta
                }) else {
                    continue;
                };
                let Some(m) = &e.matched else { continue };
                let how = match m.single_theta() {
                    Some(t) => format!("θ′ = {t:.6e}"),
                    None => format!(
                        "mixture of the rules either side of the step at θ′ = {:.6e} (weight {:.3} on the lower θ′)",
                        0.5 * (m.theta_lo + m.theta_hi),
                        m.weight_lo
                    ),
                };
                push(pol, e.dp.lqg_cost, how, m.residual);
            }
            if let Some(w) = periodic
                .windows(2)
                .find(|w| (w[0].0 - o.dp.rate) * (w[1].0 - o.dp.rate) <= 0.0)
            {
                let t = if w[1].0 == w[0].0 {
                    0.0
                } else {
                    (o.dp.rate - w[0].0) / (w[1].0 - w[0].0)
                };
                let j = w[0].1 + t * (w[1].1 - w[0].1);
                let how = format!("mixture of periods {} and {}", w[0].2, w[1].2);
                push("periodic", j, how, 0.0);
            }
        }
    }
    out
}

/// Per plant: what the REPORT's verdict is computed from.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    pub plant: String,
    /// Largest VoIP gap over the θ sweep, and its θ.
    pub voip_max_gap: f64,
    pub voip_max_gap_theta: f64,
    /// Largest VoIP gap at equal rate (None when no rate matched).
    pub voip_max_equal_rate_gap: Option<f64>,
    /// voip_max_gap < near_optimal.
    pub near_optimal: bool,
    /// Largest |z| of the plant's DP-vs-MC checks.
    pub max_abs_z: Option<f64>,
}

/// What `reproduce` writes as summary.json for a benchmark study.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub experiment: String,
    pub kind: &'static str,
    pub version: String,
    pub seed: u64,
    pub trials: usize,
    pub max_period: usize,
    pub near_optimal: f64,
    pub channel: String,
    pub rows: Vec<Row>,
    pub equal_rate: Vec<EqualRateRow>,
    pub verdicts: Vec<Verdict>,
    pub checks: Vec<Check>,
    pub files: Vec<String>,
}

fn pct(x: f64) -> String {
    format!("{:+.3} %", 100.0 * x)
}

fn zs(z: Option<f64>) -> String {
    z.map_or("—".into(), |z| format!("{z:+.2}"))
}

impl crate::study::Study for Study {
    const KIND: &'static str = "benchmarks";
    type Summary = Summary;
    fn from_spec(text: &str) -> Result<Study, CliError> {
        let study = parse(text)?;
        study.precheck()?;
        Ok(study)
    }
    fn render(&self, text: &str, rows: Vec<Row>, dir: &Path) -> Result<Summary, CliError> {
        render(self, text, rows, dir)
    }
}

/// Writes the figures, CSVs, REPORT.md and summary.json of the rows (cell
/// order) into `dir`; a single run and a merge of shards both end here.
pub fn render(study: &Study, text: &str, rows: Vec<Row>, dir: &Path) -> Result<Summary, CliError> {
    use crate::plot::{Legend, Mark, Panel, Series};
    let s = &study.spec;
    let plants: Vec<String> = s.plant.iter().map(|p| p.preset.clone()).collect();
    let channel = |i: usize| {
        format!(
            "lossless, constant delay τ = {} steps, horizon {}",
            study.systems[i].delay(),
            study.systems[i].horizon()
        )
    };
    let mut out = crate::outputs::Outputs::new(dir);
    out.file("spec.toml", text.as_bytes())?;
    // Every row.
    let csv: Vec<BenchCsv> = rows
        .iter()
        .filter(|r| r.kind != "certified")
        .map(BenchCsv::of)
        .collect();
    out.csv("benchmarks.csv", &crate::table::Csv::of(&csv))?;
    let eq = equal_rate(&rows, &plants);
    let csv: Vec<EqualRateCsv> = eq.iter().map(EqualRateCsv::of).collect();
    out.csv("equal_rate.csv", &crate::table::Csv::of(&csv))?;
    // The largest |DP − MC|/se of a plant's checks.
    let zmax_of = |plant: &str| {
        rows.iter()
            .filter(|r| r.plant == plant)
            .filter_map(|r| r.mc.as_ref())
            .flat_map(|m| [m.z_total, m.z_rate, m.z_mse])
            .flatten()
            .map(f64::abs)
            .reduce(f64::max)
    };
    // The figure: one panel per plant, gap in % against θ; and its CSV.
    let theta_rows = |plant: &str, pol: &str| -> Vec<&Row> {
        rows.iter()
            .filter(|r| r.plant == plant && r.kind == "theta" && r.policy == pol)
            .collect()
    };
    let mut fig_csv = Vec::new();
    let mut panels = Vec::new();
    for (i, plant) in plants.iter().enumerate() {
        let mut series = Vec::new();
        for (pol, color, label) in THETA_POLICIES {
            let pts: Vec<(f64, f64)> = theta_rows(plant, pol)
                .iter()
                .filter_map(|r| r.gap.map(|g| (r.theta, 100.0 * g)))
                .collect();
            fig_csv.extend(pts.iter().map(|&(theta, gap_pct)| GapCsv {
                plant,
                theta,
                policy: pol,
                gap_pct,
            }));
            series.push(Series::new(label, Mark::Line, color, pts.clone()));
            series.push(Series::new("", Mark::Points, color, pts));
        }
        // The optimum's grid tolerance, as a band edge below zero.
        let tol: Vec<(f64, f64)> = theta_rows(plant, "optimal")
            .iter()
            .map(|r| (r.theta, -100.0 * r.tolerance / r.dp.total_cost))
            .collect();
        series.push(Series::new("− grid tolerance", Mark::Dashed, 0, tol));
        // A plant whose DP Monte Carlo does not confirm says so on its panel.
        let title = match zmax_of(plant) {
            Some(z) if z > 3.0 => format!(
                "{plant} (grid {}, lossless, τ = {}): UNVERIFIED, DP off Monte Carlo by ≤ {z:.0} se",
                s.plant[i].grid_label(),
                study.systems[i].delay(),
            ),
            // Short enough for the panel's width with a graded grid's label.
            _ => format!(
                "{plant} (grid {}; lossless, delay τ = {}, horizon {}): gap (Ψ − Ψ_opt)/Ψ_opt",
                s.plant[i].grid_label(),
                study.systems[i].delay(),
                study.systems[i].horizon()
            ),
        };
        let mut panel = Panel::new(
            title,
            "price θ per transmission",
            "gap over the optimum, %",
            series,
        );
        panel.y_from_zero = true;
        panel.headroom = 0.35;
        panel.legend = Legend::UpperLeft;
        panels.push(panel);
    }
    out.figure("benchmarks_gap", &panels, 900, 340)?;
    out.csv("benchmarks_gap.csv", &crate::table::Csv::of(&fig_csv))?;

    // Verdicts and checks.
    let mut verdicts = Vec::new();
    for plant in &plants {
        let v = theta_rows(plant, "voip");
        let (g, t) = v.iter().filter_map(|r| r.gap.map(|g| (g, r.theta))).fold(
            (f64::NEG_INFINITY, 0.0),
            |a, b| if b.0 > a.0 { b } else { a },
        );
        let eqg = eq
            .iter()
            .filter(|r| &r.plant == plant && r.policy == "voip")
            .map(|r| r.gap)
            .reduce(f64::max);
        let zmax = zmax_of(plant);
        verdicts.push(Verdict {
            plant: plant.clone(),
            voip_max_gap: g,
            voip_max_gap_theta: t,
            voip_max_equal_rate_gap: eqg,
            near_optimal: g < s.near_optimal,
            max_abs_z: zmax,
        });
    }
    let mut checks = Vec::new();
    let below: Vec<String> = rows
        .iter()
        .filter(|r| r.kind == "theta")
        .filter(|r| {
            r.gap
                .is_some_and(|g| g * rows_opt_cost(&rows, r) < -r.tolerance)
        })
        .map(|r| format!("{} {} θ = {}", r.plant, r.policy, r.theta))
        .collect();
    checks.push(Check {
        what: "the optimum's DP total cost is at most every other policy's + the grid tolerance, at every θ".into(),
        passed: below.is_empty(),
        detail: if below.is_empty() {
            format!(
                "{} policy-θ pairs",
                rows.iter().filter(|r| r.kind == "theta").count()
            )
        } else {
            format!("below the optimum by more than the tolerance: {}", below.join(", "))
        },
    });
    let eq_below: Vec<String> = eq
        .iter()
        .filter(|r| r.gap < -r.tolerance_rel)
        .map(|r| format!("{} {} rate {:.4}", r.plant, r.policy, r.rate))
        .collect();
    checks.push(Check {
        what: "at equal rate no policy's lqg cost is below the optimum's by more than the grid tolerance".into(),
        passed: eq_below.is_empty(),
        detail: if eq_below.is_empty() {
            format!("{} policy-rate pairs", eq.len())
        } else {
            eq_below.join(", ")
        },
    });
    let flagged: Vec<String> = rows
        .iter()
        .filter_map(|r| r.mc.as_ref().map(|m| (r, m)))
        .flat_map(|(r, m)| {
            [("Ψ", m.z_total), ("rate", m.z_rate), ("mse", m.z_mse)]
                .into_iter()
                .filter(|(_, z)| z.is_some_and(|z| z.abs() > 3.0))
                .map(move |(w, z)| {
                    format!(
                        "{} {} θ = {} {w}: {:+.2} se",
                        r.plant,
                        r.policy,
                        r.theta,
                        z.unwrap_or(0.0)
                    )
                })
        })
        .collect();
    let n_mc = rows.iter().filter(|r| r.mc.is_some()).count();
    checks.push(Check {
        what: "the DP's predicted Ψ, rate and mse agree with Monte Carlo of the same policy (|DP − MC| ≤ 3 se)".into(),
        passed: flagged.is_empty(),
        detail: if flagged.is_empty() {
            format!(
                "{n_mc} policy-θ pairs, 3 figures each, largest |z| {:.2}",
                verdicts
                    .iter()
                    .filter_map(|v| v.max_abs_z)
                    .fold(0.0, f64::max)
            )
        } else {
            format!("beyond 3 se: {}", flagged.join("; "))
        },
    });

    // Certified gaps: each policy's gap to the optimum lies between its gap
    // to the best policy (the optimum costs at most that) and its gap to
    // the bound (the optimum costs at least that).
    let cert: Vec<&Row> = rows.iter().filter(|r| r.kind == "certified").collect();
    let optimum_of = |plant: &str, theta: f64| {
        rows.iter()
            .find(|o| {
                o.plant == plant && o.kind == "theta" && o.policy == "optimal" && o.theta == theta
            })
            .map(|o| (o.dp.total_cost, o.tolerance))
    };
    let gap_range = |r: &Row| {
        let c = r.certified.as_ref().expect("a certified row");
        (
            ((r.dp.total_cost - c.best_cost) / c.best_cost).max(0.0),
            c.gap_to_bound,
        )
    };
    let mut cert_cells: Vec<(String, f64)> = Vec::new();
    for r in &cert {
        if !cert_cells
            .iter()
            .any(|(p, t)| *p == r.plant && *t == r.theta)
        {
            cert_cells.push((r.plant.clone(), r.theta));
        }
    }
    let cell_rows = |plant: &str, theta: f64| -> Vec<&Row> {
        cert.iter()
            .copied()
            .filter(|r| r.plant == plant && r.theta == theta)
            .collect()
    };
    if !cert.is_empty() {
        let csv: Vec<CertifiedCsv> = cert
            .iter()
            .map(|r| {
                let c = r.certified.as_ref().expect("a certified row");
                let (gap_to_best, _) = gap_range(r);
                let exact = optimum_of(&r.plant, r.theta);
                CertifiedCsv {
                    plant: &r.plant,
                    grid: r.grid,
                    theta: r.theta,
                    policy: &r.policy,
                    period: r.period,
                    method: &c.method,
                    cost: r.dp.total_cost,
                    cost_se: c.cost_se,
                    rate: r.dp.rate,
                    mse: r.dp.mse,
                    lower_bound: c.lower_bound,
                    lower_bound_se: c.lower_bound_se,
                    gap_to_bound: c.gap_to_bound,
                    gap_to_bound_se: c.gap_to_bound_se,
                    gap_to_best,
                    optimal_exact: exact.map(|e| e.0),
                    gap_exact: exact.map(|e| (r.dp.total_cost - e.0) / e.0),
                    trials: c.trials,
                }
            })
            .collect();
        out.csv("certified.csv", &crate::table::Csv::of(&csv))?;
        // On grid plants the interval must hold the exact optimum.
        let mut outside = Vec::new();
        let mut checked = 0;
        for (plant, theta) in &cert_cells {
            let Some((opt, tol)) = optimum_of(plant, *theta) else {
                continue;
            };
            checked += 1;
            let cr = cell_rows(plant, *theta);
            let c = cr[0].certified.as_ref().expect("a certified row");
            let best = best_of(&cr);
            let best_se = best.certified.as_ref().map_or(0.0, |b| b.cost_se);
            if c.lower_bound > opt + 3.0 * c.lower_bound_se + tol
                || opt > best.dp.total_cost + 3.0 * best_se + tol
            {
                outside.push(format!(
                    "{plant} θ = {theta}: optimum {opt} outside [{}, {}]",
                    c.lower_bound, best.dp.total_cost
                ));
            }
        }
        checks.push(Check {
            what: "the certified interval [bound, best policy] holds the exact optimum (within 3 se and the grid tolerance) at every certified θ of a grid plant".into(),
            passed: outside.is_empty(),
            detail: if outside.is_empty() {
                format!("{checked} plant-θ pairs")
            } else {
                outside.join("; ")
            },
        });
    }

    // REPORT.md.
    let mut r = format!(
        "# {}\n\n{}\n\nGenerated by `reproduce`, version {}. Seed {}; Monte Carlo of each checked θ: a pilot of {} trials, then as many as bring the se of Ψ of every grid-valued policy to {} % of Ψ (at most {}; the trials of each θ are in its DP-vs-MC table); periodic = the best period p ≤ {}.\n\n",
        s.name,
        s.description,
        voi::VERSION,
        s.seed,
        s.trials,
        100.0 * s.mc_se,
        s.max_trials,
        s.max_period
    );
    r.push_str(
        "Definitions. Channel: each plant's preset channel, lossless with a constant delay τ (given per plant). Ψ = total cost per step (MODEL.md §2) at price θ per transmission; J = Ψ − θ·rate (lqg cost per step); rate = transmissions per step; mse = mean squared estimation error per step. Policies: `optimal` = the exact optimum of the grid DP (its evaluation on the grid); `voip` = the paper's VoI proxy, send iff η'M_kη > θ (ρ_k := 0); `aoi` = send iff tr(M_k C_k) > θ; `age_optimal` = the best schedule-only policy (DP over the age); `periodic_best` = the period p ≤ max_period of least Ψ at that θ. All DP figures are exact valuations on the plant's grid. Gap at θ = (Ψ − Ψ_opt)/Ψ_opt. Gap at equal rate = (J − J_opt)/J_opt at the optimum's DP rate at θ: VoIP's J at the price θ′ whose exact DP rate meets that rate to 1e-4 (regula falsi, each step one valuation on the optimum's grids); AoI's and the age-optimal schedule's J of the mixture (one rule drawn per run) of the two adjacent rules on either side of the step where their rate crosses it (bisection on θ′), periodic's of the mixture of two adjacent periods: exact for that mixture. Its error (±) is the optimum's tolerance over J_opt plus the relative rate residual of the match (`equal_rate.csv`, `gap_error`, `how`). Tolerance = discretisation error (|Ψ*| of the solve against a grid of half the resolution) + |Ψ_opt(evaluation) − Ψ*(solve)|.\n\n",
    );
    r.push_str("## Verdict\n\n");
    let near: Vec<String> = verdicts
        .iter()
        .filter(|v| v.near_optimal)
        .map(|v| {
            format!(
                "{} (max gap {}{})",
                v.plant,
                pct(v.voip_max_gap),
                unverified(v)
            )
        })
        .collect();
    let far: Vec<String> = verdicts
        .iter()
        .filter(|v| !v.near_optimal)
        .map(|v| {
            format!(
                "{} (max gap {} at θ = {}{})",
                v.plant,
                pct(v.voip_max_gap),
                v.voip_max_gap_theta,
                unverified(v)
            )
        })
        .collect();
    r.push_str(&format!(
        "VoIP (the paper's proxy) is near-optimal — largest gap at θ over each plant's θ sweep below {} — on: {}. It is not on: {}.\n\n",
        pct(s.near_optimal),
        if near.is_empty() { "none".into() } else { near.join(", ") },
        if far.is_empty() { "none".into() } else { far.join(", ") },
    ));
    r.push_str("| plant | channel | grid | VoIP max gap at θ (θ) | VoIP max gap at equal rate | largest \\|DP − MC\\|/se |\n|---|---|---|---|---|---|\n");
    for (i, v) in verdicts.iter().enumerate() {
        r.push_str(&format!(
            "| {} | {} | {} | {} ({}) | {} | {} |\n",
            v.plant,
            channel(i),
            s.plant[i].grid_label(),
            pct(v.voip_max_gap),
            v.voip_max_gap_theta,
            v.voip_max_equal_rate_gap.map_or("—".into(), pct),
            v.max_abs_z.map_or("—".into(), |z| format!("{z:.2}"))
        ));
    }
    for (i, plant) in plants.iter().enumerate() {
        r.push_str(&format!(
            "\n## {plant}\n\nChannel: {}. Grid {} nodes per axis{}.\n\n### Gap against θ (DP)\n\n| θ | Ψ_opt | rate_opt | tolerance | VoIP gap | AoI gap | periodic (best p) gap | age-optimal gap |\n|---|---|---|---|---|---|---|---|\n",
            channel(i),
            s.plant[i].grid,
            s.plant[i].grade_note()
        ));
        for t in &s.plant[i].thetas {
            let get = |pol: &str| {
                rows.iter().find(|r| {
                    &r.plant == plant && r.kind == "theta" && r.policy == pol && r.theta == *t
                })
            };
            let (Some(opt), Some(v), Some(a), Some(pb), Some(ag)) = (
                get("optimal"),
                get("voip"),
                get("aoi"),
                get("periodic_best"),
                get("age_optimal"),
            ) else {
                continue;
            };
            let g = |r: &Row| r.gap.map_or("—".into(), pct);
            r.push_str(&format!(
                "| {t} | {:.6} | {:.4} | {:.2e} | {} | {} | {} (p = {}) | {} |\n",
                opt.dp.total_cost,
                opt.dp.rate,
                opt.tolerance,
                g(v),
                g(a),
                g(pb),
                pb.period,
                g(ag)
            ));
        }
        r.push_str("\n### Gap at equal rate (DP lqg cost J at the optimum's rate)\n\n| rate (optimum's at θ) | J_opt | VoIP | AoI | periodic | age-optimal |\n|---|---|---|---|---|---|\n");
        for o in rows
            .iter()
            .filter(|r| &r.plant == plant && r.kind == "theta" && r.policy == "optimal")
        {
            let cell = |pol: &str| {
                eq.iter()
                    .find(|e| &e.plant == plant && e.theta == o.theta && e.policy == pol)
                    .map_or("outside its rates".into(), |e| {
                        format!("{} ± {:.3} %", pct(e.gap), 100.0 * e.gap_error)
                    })
            };
            r.push_str(&format!(
                "| {:.4} (θ = {}) | {:.6} | {} | {} | {} | {} |\n",
                o.dp.rate,
                o.theta,
                o.dp.lqg_cost,
                cell("voip"),
                cell("aoi"),
                cell("periodic"),
                cell("age_optimal")
            ));
        }
        let mc: Vec<&Row> = rows
            .iter()
            .filter(|r| &r.plant == plant && r.mc.is_some())
            .collect();
        if !mc.is_empty() {
            r.push_str(&format!("\n### DP against Monte Carlo (the triggering problem: the same rules, the conditional-expectation stage cost, common random numbers; trials chosen so that the se of every grid-valued policy's Ψ is at most {} % of it, at most {})\n\n| θ | policy | trials | DP Ψ | MC Ψ ± se | z Ψ | Ψ rel | DP rate | MC rate ± se | z rate | DP mse | MC mse ± se | z mse |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n", 100.0 * s.mc_se, s.max_trials));
            for row in mc {
                let m = row.mc.as_ref().expect("filtered");
                let flag = |z: Option<f64>| {
                    let t = zs(z);
                    if z.is_some_and(|z| z.abs() > 3.0) {
                        format!("**{t}** (> 3)")
                    } else {
                        t
                    }
                };
                r.push_str(&format!(
                    "| {} | {} | {} | {:.6} | {:.6} ± {:.1e} | {} | {} | {:.4} | {:.4} ± {:.1e} | {} | {:.6} | {:.6} ± {:.1e} | {} |\n",
                    row.theta,
                    row.policy,
                    m.trials,
                    row.dp.total_cost,
                    m.mc.total_cost.mean,
                    m.mc.total_cost.se,
                    flag(m.z_total),
                    pct((row.dp.total_cost - m.mc.total_cost.mean) / m.mc.total_cost.mean),
                    row.dp.rate,
                    m.mc.rate.mean,
                    m.mc.rate.se,
                    flag(m.z_rate),
                    row.dp.mse,
                    m.mc.mse.mean,
                    m.mc.mse.se,
                    flag(m.z_mse)
                ));
            }
            r.push_str(
                "\nz = (DP − MC)/se, se the Monte Carlo standard error; |z| > 3 is flagged.\n",
            );
        }
    }
    if !cert.is_empty() {
        r.push_str(&format!(
            "\n## Certified gaps (MODEL.md §10)\n\nPer θ, the information-relaxation lower bound on the optimal Ψ with a fitted value function as penalty, and every implementable policy on the same {} Monte Carlo trials (VoIP, the tuned proxy, the fitted VoI trigger; AoI, the best period and the age-optimal schedule exactly): `voi_solvers::certify`, docs/certify.md. A policy's gap to the optimum lies in [its gap to the best policy, its gap to the bound] (the first relative to the best policy's cost, the second to the bound); on grid plants the exact optimum is beside it. Numbers in `certified.csv`.\n\n",
            s.certify_trials
        ));
        r.push_str("| plant | θ | bound ± se | exact optimum | best | width | VoIP gap | tuned proxy gap | fitted trigger gap |\n|---|---|---|---|---|---|---|---|---|\n");
        let range = |cr: &[&Row], pol: &str| {
            cr.iter().find(|r| r.policy == pol).map_or("—".into(), |r| {
                let (lo, hi) = gap_range(r);
                format!("{:.2}–{:.2} %", 100.0 * lo, 100.0 * hi)
            })
        };
        for (plant, theta) in &cert_cells {
            let cr = cell_rows(plant, *theta);
            let c = cr[0].certified.as_ref().expect("a certified row");
            let best = best_of(&cr);
            r.push_str(&format!(
                "| {plant} | {theta} | {:.6} ± {:.1e} | {} | {} | {:.3} % | {} | {} | {} |\n",
                c.lower_bound,
                c.lower_bound_se,
                optimum_of(plant, *theta).map_or("— (no grid)".into(), |e| format!("{:.6}", e.0)),
                best.policy,
                100.0 * (best.dp.total_cost - c.lower_bound) / c.lower_bound,
                range(&cr, "voip"),
                range(&cr, "voip_tuned"),
                range(&cr, "voi_fitted"),
            ));
        }
        // How much of each policy's gap is certified: the lower end over
        // the upper, in the cells where the policy is not the best and its
        // gap to the bound is resolved (above 3 se; below, both ends are
        // within the noise and their ratio says nothing).
        r.push_str("\nHow much of each policy's gap is certified: the lower end of its interval over the upper end (100 % would be the exact gap), in the cells where it is not the best policy and its gap to the bound exceeds 3 se:\n\n");
        for (pol, what) in [
            ("voip", "VoIP"),
            ("voip_tuned", "the tuned proxy"),
            ("voi_fitted", "the fitted VoI trigger"),
            ("aoi", "the AoI-based rule"),
            ("periodic_best", "the best period"),
            ("age_optimal", "the age-optimal schedule"),
        ] {
            let of: Vec<&Row> = cert.iter().copied().filter(|r| r.policy == pol).collect();
            if of.is_empty() {
                continue;
            }
            let hi_max = of.iter().map(|r| gap_range(r).1).fold(f64::MIN, f64::max);
            let is_best = |r: &Row| r.certified.as_ref().is_some_and(|c| c.best == r.policy);
            let best_in = of.iter().filter(|r| is_best(r)).count();
            let shares: Vec<f64> = of
                .iter()
                .filter(|r| !is_best(r))
                .filter(|r| {
                    let c = r.certified.as_ref().expect("a certified row");
                    c.gap_to_bound > 3.0 * c.gap_to_bound_se
                })
                .map(|r| {
                    let (lo, hi) = gap_range(r);
                    lo / hi
                })
                .collect();
            let (smin, smax) = shares
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            let mut parts = vec![format!(
                "gap at most {:.2} % (its largest upper end)",
                100.0 * hi_max
            )];
            if best_in > 0 {
                parts.push(format!(
                    "the best policy in {best_in} of {} cells (there its gap is at most the interval's width)",
                    of.len()
                ));
            }
            if !shares.is_empty() {
                parts.push(format!(
                    "{:.0}–{:.0} % of it certain in {} cells",
                    100.0 * smin,
                    100.0 * smax,
                    shares.len()
                ));
            }
            r.push_str(&format!("- {what}: {}\n", parts.join("; ")));
        }
    }
    r.push_str("\n## Checks\n\n");
    for c in &checks {
        r.push_str(&format!(
            "- {} {}: {}\n",
            if c.passed { "ok" } else { "FAIL" },
            c.what,
            c.detail
        ));
    }
    r.push_str("\nFigure `benchmarks_gap.{png,svg}` (numbers in `benchmarks_gap.csv`): one panel per plant, each policy's gap at θ in %, with the optimum's grid tolerance below zero dashed.\n");
    out.file("REPORT.md", r.as_bytes())?;
    out.add("summary.json");
    let summary = Summary {
        experiment: s.name.clone(),
        kind: "benchmarks",
        version: voi::VERSION.to_string(),
        seed: s.seed,
        trials: s.trials,
        max_period: s.max_period,
        near_optimal: s.near_optimal,
        channel: "each plant's preset: lossless, constant delay".into(),
        rows,
        equal_rate: eq,
        verdicts,
        checks,
        files: out.into_files(),
    };
    crate::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// A verdict's caveat when the plant's DP is not confirmed by its Monte
/// Carlo checks.
fn unverified(v: &Verdict) -> String {
    match v.max_abs_z {
        Some(z) if z > 3.0 => format!(
            "; unverified: the DP's predictions miss Monte Carlo by up to {z:.1} se on this grid"
        ),
        _ => String::new(),
    }
}

/// The optimum's valuation at a theta row's plant and θ.
/// The row of a certified cell's best policy.
fn best_of<'a>(cr: &[&'a Row]) -> &'a Row {
    let c = cr[0].certified.as_ref().expect("a certified row");
    cr.iter()
        .copied()
        .find(|r| r.policy == c.best)
        .expect("the best policy is among its cell's rows")
}

fn rows_opt_cost(rows: &[Row], r: &Row) -> f64 {
    rows.iter()
        .find(|o| {
            o.plant == r.plant && o.kind == "theta" && o.policy == "optimal" && o.theta == r.theta
        })
        .map_or(f64::NAN, |o| o.dp.total_cost)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(grade: &str) -> String {
        format!(
            "[benchmarks]\nname = \"g\"\nseed = 1\ntrials = 10\nmax_period = 2\nnear_optimal = 0.01\n\n\
             [[benchmarks.plant]]\npreset = \"paper\"\ngrid = 33\n{grade}thetas = [0.1]\n"
        )
    }

    /// A plant's `grade` reaches its solves and its labels; left out, the
    /// grids are uniform and the spec serialises as before (no `grade`
    /// key); out of range, the spec is refused naming the field.
    #[test]
    fn a_plants_grade_reaches_its_solves_and_labels() {
        let s = parse(&spec("grade = 3.0\n")).unwrap();
        assert_eq!(s.opts(0).unwrap().grade(), 3.0);
        assert_eq!(s.spec.plant[0].grid_label(), "33, grade 3");
        let u = parse(&spec("")).unwrap();
        assert_eq!(u.opts(0).unwrap().grade(), 0.0);
        assert_eq!(u.spec.plant[0].grid_label(), "33");
        assert!(!serde_json::to_string(&u.spec).unwrap().contains("grade"));
        let e = format!("{:?}", parse(&spec("grade = 9.0\n")).unwrap_err());
        assert!(e.contains("benchmarks.plant[0].grade"), "{e}");
    }
}
