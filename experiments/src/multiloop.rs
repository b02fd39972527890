//! The "many loops, one channel" experiment (issue 7): N loops from a
//! list of systems or a random family share a channel of capacity c; for
//! every c and every scheduler one run (common random numbers across
//! schedulers), written as a CSV, a JSON summary and figures.
//!
//! ```toml
//! [multiloop]
//! name = "multiloop"
//! seed = 2026
//! steps = 2000
//! loops = 2000                       # with a family
//! family = { types = 8, seed = 11 }  # or systems = ["paper", { A = ..., ... }]
//! # loops_per_system = 100           # with systems
//! capacities = [40, 100, 200, 400, 667]
//! schedulers = ["voip", "exact", "aoi", "round_robin", "random", "price"]
//! grid = 33                          # DP grid of the exact scheduler
//! ```
//!
//! The price θ_c of each capacity is calibrated by bisection on its own
//! seed (the run's seed with a salt) so that the mean send-attempt rate is
//! c/N; the price scheme and the exact-VoI scheduler `exact` (whose
//! per-type average-cost DP is solved at θ_c) use it.
//!
//! Every capacity also gets the Lagrangian lower bound of MODEL.md §9
//! ([`voi_solvers::lagrange`]): per-type stationary DPs at a price λ,
//! maximised over λ; every scheduler's mean cost is reported against it,
//! and `exact_lagrange` is the exact-VoI index priced at the bound's λ*.

use crate::plot::{Legend, Mark, Panel, Series};
use crate::CliError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;
use voi::model::SystemSpec;
use voi::multiloop::{
    calibrate_price, simulate_after_burn_in, FamilySpec, LoopType, PriceCalibration, PriceOptions,
    RunSummary, Scheduler,
};
use voi_solvers::dp::SolveParams;
use voi_solvers::lagrange::{lagrangian_bound_near, LagrangeBound, LoopClass};
use voi_solvers::stationary::{solve_stationary_tables, StationaryTables};
use voi_solvers::SolverError;

/// How far (relative) the price scheme's attempt rate may be from c/N
/// before the study warns.
pub const PRICE_RATE_TOLERANCE: f64 = 0.01;

/// Salt of the calibration runs' seed.
const CALIBRATION_SALT: u64 = 0x7072_6963_6521;
/// Seeds of the replications: the spec's seed xor r times this.
const REPLICATION_SALT: u64 = 0x9e37_79b9_7f4a_7c15;

/// The schedulers a spec can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SchedulerName {
    Voip,
    Exact,
    ExactLagrange,
    Aoi,
    RoundRobin,
    Random,
    Price,
}

impl SchedulerName {
    pub const ALL: [SchedulerName; 7] = [
        SchedulerName::Voip,
        SchedulerName::Exact,
        SchedulerName::ExactLagrange,
        SchedulerName::Aoi,
        SchedulerName::RoundRobin,
        SchedulerName::Random,
        SchedulerName::Price,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            SchedulerName::Voip => "voip",
            SchedulerName::Exact => "exact",
            SchedulerName::ExactLagrange => "exact_lagrange",
            SchedulerName::Aoi => "aoi",
            SchedulerName::RoundRobin => "round_robin",
            SchedulerName::Random => "random",
            SchedulerName::Price => "price",
        }
    }
    fn label(self) -> &'static str {
        match self {
            SchedulerName::Voip => "top-c VoIP",
            SchedulerName::Exact => "top-c exact VoI at θ_c (myopic price)",
            SchedulerName::ExactLagrange => "top-c exact VoI at λ* (bound's price)",
            SchedulerName::Aoi => "top-c AoI",
            SchedulerName::RoundRobin => "round robin",
            SchedulerName::Random => "random",
            SchedulerName::Price => "price (decentralised)",
        }
    }
    fn color(self) -> usize {
        match self {
            SchedulerName::Exact => 0,
            SchedulerName::ExactLagrange => 5,
            SchedulerName::Voip => 1,
            SchedulerName::Aoi => 2,
            SchedulerName::RoundRobin => 3,
            SchedulerName::Random => 7,
            SchedulerName::Price => 4,
        }
    }
}

/// A system of the list: a preset name or an inline table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum SystemEntry {
    Preset(String),
    Table(SystemSpec),
}

/// The `[multiloop]` table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MultiSpec {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    pub seed: u64,
    /// Steps per run.
    pub steps: usize,
    /// Number of loops N (with a family).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loops: Option<usize>,
    /// A random family of loop types (exclusive with `systems`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<FamilySpec>,
    /// An explicit list of systems (exclusive with `family`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub systems: Option<Vec<SystemEntry>>,
    /// Loops per system (with `systems`): N = loops_per_system × systems.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loops_per_system: Option<usize>,
    /// Channel capacities c (packets per step), each 1 ≤ c < N.
    pub capacities: Vec<usize>,
    /// Schedulers to run (default all six).
    #[serde(default = "all_schedulers")]
    pub schedulers: Vec<SchedulerName>,
    /// DP grid nodes per axis of the exact scheduler (odd).
    #[serde(default = "default_grid")]
    pub grid: usize,
    /// DP box margin in noise standard deviations.
    #[serde(default = "default_margin")]
    pub margin: f64,
    /// First grid of the Lagrangian bound's refinement (its stationary
    /// DPs; `exact_lagrange` runs on the converged one) (odd; default 129 for 1-D and 2-D loops,
    /// `grid` for 3-D ones: at 2-D, grid 33 misses g(λ) by up to 25 % at
    /// the prices of small capacities, 65 by 0.3 %, 129 by 0.02 %).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound_grid: Option<usize>,
    /// The bound's grid is refined (g → 2g − 1, from `bound_grid`) until
    /// the bound moves by less than this, relative (default 10⁻³), or the
    /// grid reaches `max_bound_grid`; the last move is reported as the
    /// bound's error.
    #[serde(default = "default_bound_tol")]
    pub bound_tol: f64,
    /// The finest grid of the bound's refinement (default 513 for 1-D and
    /// 2-D loops, 65 for 3-D ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_bound_grid: Option<usize>,
    /// Steps run before the averages start (default steps / 4): every loop
    /// starts at η = 0, cheaper than the stationary regime the bound is
    /// about.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burn_in: Option<usize>,
    /// Independent runs (seeds apart) of every scheduler at every c: the
    /// standard error of its mean cost, and of its distance to the bound,
    /// is theirs (default 3).
    #[serde(default = "default_replications")]
    pub replications: usize,
    /// Steps of each price-calibration run (default: `steps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_steps: Option<usize>,
    /// Loops of the calibration runs (default: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_loops: Option<usize>,
    /// Relative tolerance of the calibrated rate.
    #[serde(default = "default_rate_tolerance")]
    pub rate_tolerance: f64,
}

fn all_schedulers() -> Vec<SchedulerName> {
    SchedulerName::ALL.to_vec()
}
fn default_grid() -> usize {
    33
}
fn default_margin() -> f64 {
    4.0
}
fn default_rate_tolerance() -> f64 {
    1e-3
}
fn default_bound_tol() -> f64 {
    1e-3
}
fn default_replications() -> usize {
    3
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MultiFile {
    multiloop: MultiSpec,
}

/// The default spec, shipped with the toolkit.
pub const MULTILOOP_SPEC: &str = include_str!("../specs/multiloop.toml");

fn bad(field: &str, why: impl std::fmt::Display) -> CliError {
    CliError::input(format!("spec: multiloop.{field}: {why}"))
}

/// The loop types and the assignment of a spec.
pub struct Population {
    pub types: Vec<LoopType>,
    pub assignment: Vec<u32>,
}

impl Population {
    /// The number of loops of each type.
    pub fn counts(&self) -> Vec<usize> {
        let mut counts = vec![0usize; self.types.len()];
        for &t in &self.assignment {
            counts[t as usize] += 1;
        }
        counts
    }
}

impl MultiSpec {
    /// Number of loops N.
    pub fn n_loops(&self) -> usize {
        match (&self.systems, self.loops_per_system) {
            (Some(s), Some(l)) => s.len() * l,
            _ => self.loops.unwrap_or(0),
        }
    }

    /// Checks the spec (one-line errors) without building the types.
    pub fn check(&self) -> Result<(), CliError> {
        if self.name.trim().is_empty() {
            return Err(bad("name", "must not be empty"));
        }
        if self.steps == 0 || self.steps > u32::MAX as usize {
            return Err(bad("steps", format!("{}; must be at least 1", self.steps)));
        }
        match (&self.family, &self.systems) {
            (Some(_), Some(_)) => {
                return Err(bad("family", "give either family or systems, not both"))
            }
            (None, None) => return Err(bad("family", "give a family or a list of systems")),
            (Some(f), None) => {
                f.check()?;
                if self.loops_per_system.is_some() {
                    return Err(bad("loops_per_system", "only with systems; use loops"));
                }
                match self.loops {
                    None => return Err(bad("loops", "a family needs the number of loops")),
                    Some(0) => return Err(bad("loops", "0; give at least one loop")),
                    _ => {}
                }
            }
            (None, Some(s)) => {
                if s.is_empty() {
                    return Err(bad("systems", "give at least one system"));
                }
                if self.loops.is_some() {
                    return Err(bad("loops", "with systems give loops_per_system"));
                }
                match self.loops_per_system {
                    None | Some(0) => {
                        return Err(bad("loops_per_system", "give at least 1 loop per system"))
                    }
                    _ => {}
                }
            }
        }
        let n = self.n_loops();
        if n > u32::MAX as usize {
            return Err(bad("loops", format!("{n}; at most 2^32 − 1")));
        }
        if self.capacities.is_empty() {
            return Err(bad("capacities", "give at least one capacity"));
        }
        for (i, &c) in self.capacities.iter().enumerate() {
            if c == 0 || c >= n {
                return Err(bad(
                    "capacities",
                    format!("entry {i} is {c}; each capacity must satisfy 1 ≤ c < N = {n}"),
                ));
            }
        }
        if self.schedulers.is_empty() {
            return Err(bad("schedulers", "give at least one scheduler"));
        }
        for (i, s) in self.schedulers.iter().enumerate() {
            if self.schedulers[..i].contains(s) {
                return Err(bad("schedulers", format!("{} is listed twice", s.as_str())));
            }
        }
        if self.grid < voi_solvers::dp::MIN_GRID || self.grid.is_multiple_of(2) {
            return Err(bad(
                "grid",
                format!(
                    "{}; must be odd and at least {}",
                    self.grid,
                    voi_solvers::dp::MIN_GRID
                ),
            ));
        }
        if let Some(g) = self.bound_grid {
            if g < voi_solvers::dp::MIN_GRID || g.is_multiple_of(2) {
                return Err(bad(
                    "bound_grid",
                    format!(
                        "{g}; must be odd and at least {}",
                        voi_solvers::dp::MIN_GRID
                    ),
                ));
            }
        }
        if !(self.bound_tol > 0.0 && self.bound_tol < 1.0) {
            return Err(bad(
                "bound_tol",
                format!("{}; must lie in (0, 1)", self.bound_tol),
            ));
        }
        if let Some(g) = self.max_bound_grid {
            if g.is_multiple_of(2) || g < self.bound_grid.unwrap_or(voi_solvers::dp::MIN_GRID) {
                return Err(bad(
                    "max_bound_grid",
                    format!("{g}; must be odd and at least bound_grid"),
                ));
            }
        }
        if self.replications == 0 {
            return Err(bad("replications", "0; must be at least 1"));
        }
        if let Some(b) = self.burn_in {
            if b.saturating_add(self.steps) > u32::MAX as usize {
                return Err(bad(
                    "burn_in",
                    format!("{b}; burn_in + steps must fit 2^32 − 1"),
                ));
            }
        }
        if !(self.margin.is_finite() && self.margin > 0.0) {
            return Err(bad("margin", format!("{}; must be > 0", self.margin)));
        }
        if self.calibration_steps == Some(0) {
            return Err(bad("calibration_steps", "0; must be at least 1"));
        }
        if self.calibration_loops == Some(0) {
            return Err(bad("calibration_loops", "0; must be at least 1"));
        }
        if !(self.rate_tolerance > 0.0 && self.rate_tolerance < 0.5) {
            return Err(bad(
                "rate_tolerance",
                format!("{}; must lie in (0, 0.5)", self.rate_tolerance),
            ));
        }
        Ok(())
    }

    /// Builds the loop types and the type of every loop.
    pub fn population(&self) -> Result<Population, CliError> {
        self.check()?;
        if let Some(f) = &self.family {
            return Ok(Population {
                types: f.loop_types()?,
                assignment: f.assignment(self.n_loops()),
            });
        }
        let systems = self.systems.as_deref().unwrap_or_default();
        let per = self.loops_per_system.unwrap_or(1);
        let mut types = Vec::with_capacity(systems.len());
        for (i, s) in systems.iter().enumerate() {
            let sys = match s {
                SystemEntry::Preset(p) => voi::preset(p),
                SystemEntry::Table(t) => t.check(),
            }
            .map_err(|e| bad(&format!("systems[{i}]"), e))?;
            types.push(LoopType::from_system(&sys).map_err(|e| bad(&format!("systems[{i}]"), e))?);
        }
        if let Some(i) = types.iter().position(|t| t.n != types[0].n) {
            return Err(bad(
                &format!("systems[{i}]"),
                format!(
                    "has n = {} but systems[0] has n = {}; all loops of a run share one dimension",
                    types[i].n, types[0].n
                ),
            ));
        }
        let assignment = (0..systems.len() * per).map(|i| (i / per) as u32).collect();
        Ok(Population { types, assignment })
    }
}

/// Parses and checks a `[multiloop]` spec.
pub fn parse_multi_spec(text: &str) -> Result<MultiSpec, CliError> {
    let file: MultiFile = crate::parse_toml(text)?;
    file.multiloop.check()?;
    Ok(file.multiloop)
}

/// Reads and parses a `[multiloop]` spec file.
pub fn load_multi_spec(path: &Path) -> Result<MultiSpec, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::input(format!("--spec {}: {e}", path.display())))?;
    parse_multi_spec(&text)
}

/// One (c, scheduler) run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// c / N.
    pub capacity_fraction: f64,
    #[serde(flatten)]
    pub run: RunSummary,
    /// θ_c used by the price scheme and `exact`, λ* for `exact_lagrange`
    /// (None otherwise).
    pub price: Option<f64>,
    /// The Lagrangian lower bound of its capacity (MODEL.md §9).
    pub bound: f64,
    /// Independent runs averaged into `mean_cost` (the other figures of
    /// `run` are the first run's).
    #[serde(default = "one")]
    pub replications: usize,
    /// The standard error of `mean_cost` over the replications (NaN, null
    /// in JSON, with one; `cost_se` is the spread over loops of one run).
    #[serde(default, with = "voi::multiloop::nan_as_null")]
    pub replication_se: f64,
    /// Mean cost minus the Lagrangian lower bound of its capacity (NaN,
    /// null in JSON, when the mean is unbounded).
    #[serde(with = "voi::multiloop::nan_as_null")]
    pub above_bound: f64,
    /// The same in % of the bound.
    #[serde(with = "voi::multiloop::nan_as_null")]
    pub above_bound_pct: f64,
    /// The figures that have no finite long-run value (null in JSON,
    /// "unbounded" in the CSV): the random scheduler sends to each loop with
    /// probability q = c/N at every step, independently of its state, so a
    /// loop's stationary second moment is infinite when (1 − q)·ρ(A)² ≥ 1;
    /// the mean and the worst loop are then unbounded, and a quantile when
    /// more loops than its tail are.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unbounded: Vec<String>,
}

fn one() -> usize {
    1
}

/// The figures of a random-scheduler run with no finite long-run value
/// (see [`Row::unbounded`]), given each loop's spectral radius.
pub fn random_unbounded(radii: &[f64], capacity: usize) -> Vec<&'static str> {
    let n = radii.len();
    if n == 0 || capacity >= n {
        return Vec::new();
    }
    let keep = 1.0 - capacity as f64 / n as f64;
    let count = radii.iter().filter(|&&r| keep * r * r >= 1.0).count();
    if count == 0 {
        return Vec::new();
    }
    let frac = count as f64 / n as f64;
    let mut v = vec!["mean_cost", "cost_se", "worst"];
    for (name, tail) in [("p99", 0.01), ("p90", 0.10), ("p50", 0.5)] {
        if frac > tail {
            v.push(name);
        }
    }
    v
}

/// The (grid, bound) pairs of a refinement in the order tried (None: the
/// grid did not resolve the relaxed problem).
pub type BoundGrids = Vec<(usize, Option<f64>)>;

/// How the bound's grid was chosen at one capacity: the grids tried and
/// their bounds, the last grid, its bound, its error (the last move) and
/// whether that move is within `bound_tol`.
#[derive(Debug, Clone, Serialize)]
pub struct BoundRefinement {
    pub capacity: usize,
    /// (grid, bound) in the order tried; null where the grid did not
    /// resolve the relaxed problem (no maximum over the price).
    pub grids: Vec<(usize, Option<f64>)>,
    pub grid: usize,
    pub value: f64,
    /// |bound(last grid) − bound(the one before)| (0 with one grid; NaN,
    /// null in JSON, when the one before was unresolved).
    pub error: f64,
    pub converged: bool,
}

impl BoundRefinement {
    fn of(capacity: usize, grids: &[(usize, Option<f64>)], tol: f64) -> BoundRefinement {
        let nan = f64::NAN;
        let (grid, value) = grids
            .last()
            .map_or((0, nan), |&(g, v)| (g, v.unwrap_or(nan)));
        let error = match grids {
            [.., (_, a), (_, b)] => (b.unwrap_or(nan) - a.unwrap_or(nan)).abs(),
            _ => 0.0,
        };
        BoundRefinement {
            capacity,
            grids: grids.to_vec(),
            grid,
            value,
            error,
            converged: grids.len() > 1 && error <= tol * value.abs(),
        }
    }
}

/// One loop type, as recorded.
#[derive(Debug, Clone, Serialize)]
pub struct TypeRecord {
    pub n: usize,
    pub tau: usize,
    pub spectral_radius: f64,
    /// tr(PW) + tr(ΓΣ_τ).
    pub constant: f64,
    pub loops: usize,
}

/// Everything a run computed.
#[derive(Debug, Clone, Serialize)]
pub struct MultiSummary {
    pub name: String,
    pub version: String,
    pub seed: u64,
    pub steps: usize,
    pub loops: usize,
    pub types: Vec<TypeRecord>,
    pub calibrations: Vec<(usize, PriceCalibration)>,
    /// Per capacity c, the Lagrangian lower bound (MODEL.md §9).
    #[serde(default)]
    pub bounds: Vec<(usize, LagrangeBound)>,
    /// Per capacity c, the refinement of the bound's grid.
    #[serde(default)]
    pub bound_grids: Vec<BoundRefinement>,
    pub rows: Vec<Row>,
    /// Targets missed: a price-scheme run whose attempt rate is more than
    /// [`PRICE_RATE_TOLERANCE`] from c/N (a capacity c ≥ N has no price
    /// that meets it: every loop attempts every step).
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// A figure of multiloop.csv and its report: NaN (no finite long-run
/// value) is written "unbounded".
#[derive(Default, Clone, Copy)]
struct Num(f64);

impl Serialize for Num {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_nan() {
            s.serialize_str("unbounded")
        } else {
            s.serialize_f64(self.0)
        }
    }
}

/// A line of multiloop.csv.
#[derive(Serialize, Default)]
struct CsvRow<'a> {
    c: usize,
    capacity_fraction: Num,
    scheduler: &'a str,
    mean_cost: Num,
    cost_se: Num,
    p50: Num,
    p90: Num,
    p99: Num,
    worst: Num,
    worst_loop: usize,
    rate: Num,
    utilisation: Num,
    drops: u64,
    theta: Option<Num>,
    bound: Num,
    above_bound: Num,
    above_bound_pct: Num,
    replications: usize,
    replication_se: Num,
    above_bound_se_pct: Num,
}

impl<'a> CsvRow<'a> {
    fn of(r: &'a Row) -> CsvRow<'a> {
        let s = &r.run;
        CsvRow {
            c: s.capacity,
            capacity_fraction: Num(r.capacity_fraction),
            scheduler: &s.scheduler,
            mean_cost: Num(s.mean_cost),
            cost_se: Num(s.cost_se),
            p50: Num(s.p50),
            p90: Num(s.p90),
            p99: Num(s.p99),
            worst: Num(s.max_cost),
            worst_loop: s.worst_loop,
            rate: Num(s.attempt_rate),
            utilisation: Num(s.utilisation),
            drops: s.drops,
            theta: r.price.map(Num),
            bound: Num(r.bound),
            above_bound: Num(r.above_bound),
            above_bound_pct: Num(r.above_bound_pct),
            replications: r.replications,
            replication_se: Num(r.replication_se),
            above_bound_se_pct: Num(100.0 * r.replication_se / r.bound),
        }
    }
}

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_nan() {
            f.write_str("unbounded")
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// The per-type DP tables at price θ, in parallel over the types.
fn exact_tables(
    types: &[LoopType],
    theta: f64,
    grid: usize,
    spec: &MultiSpec,
) -> Result<Vec<StationaryTables>, CliError> {
    let opts = SolveParams {
        grid,
        margin: spec.margin,
        ..SolveParams::default()
    }
    .check()?;
    types
        .par_iter()
        .map(|t| {
            solve_stationary_tables(&t.trigger_problem(), theta, &opts, 1e-7, 200_000)
                .map(|(_, tab)| tab)
                .map_err(CliError::from)
        })
        .collect()
}

/// The work of one capacity: its price calibration, every scheduler's
/// run and, at the middle capacity, the per-loop costs for the
/// distribution figure. Computed from the spec alone, so cells can run on
/// different machines (`reproduce --shard`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Cell {
    pub capacity: usize,
    pub calibration: Option<PriceCalibration>,
    /// The Lagrangian lower bound of MODEL.md §9 at this capacity, on the
    /// finest grid of its refinement.
    #[serde(default)]
    pub bound: Option<LagrangeBound>,
    /// The refinement: (grid, bound) per grid tried, coarsest first.
    #[serde(default)]
    pub bound_grids: Vec<(usize, Option<f64>)>,
    pub rows: Vec<Row>,
    pub costs: Option<Vec<(SchedulerName, Vec<f64>)>>,
}

/// A checked spec with its population, as a list of cells (one per c).
pub struct Study {
    pub spec: MultiSpec,
    pub pop: Population,
}

impl Study {
    pub fn new(spec: MultiSpec) -> Result<Study, CliError> {
        let pop = spec.population()?;
        Ok(Study { spec, pop })
    }
    fn mid(&self) -> usize {
        self.spec.capacities[self.spec.capacities.len() / 2]
    }
    /// The first grid of the bound's refinement.
    pub fn bound_grid(&self) -> usize {
        let dim = self.pop.types.iter().map(|t| t.n).max().unwrap_or(1);
        self.spec
            .bound_grid
            .unwrap_or(if dim <= 2 { 129 } else { self.spec.grid })
    }
    /// The finest grid of the bound's refinement.
    pub fn max_bound_grid(&self) -> usize {
        let dim = self.pop.types.iter().map(|t| t.n).max().unwrap_or(1);
        self.spec
            .max_bound_grid
            .unwrap_or(if dim <= 2 { 513 } else { 65 })
            .max(self.bound_grid())
    }
    /// The bound at capacity c on grids refined (g → 2g − 1) until it moves
    /// by less than `bound_tol` (relative) or the grid reaches
    /// `max_bound_grid`: the bound on the last grid, and every (grid,
    /// value) tried.
    pub fn converged_bound(
        &self,
        c: usize,
    ) -> Result<(LagrangeBound, usize, BoundGrids), CliError> {
        let mut g = self.bound_grid();
        let mut tried = Vec::new();
        // A grid too coarse for the prices of a small capacity has no
        // maximum (PriceUnresolved): recorded as NaN, and refined.
        let mut last: Option<LagrangeBound> = None;
        loop {
            match self.bound_near(c, g, last.as_ref().map(|b| b.lambda)) {
                Ok(b) => {
                    tried.push((g, Some(b.value)));
                    let moved = last.as_ref().map(|l| (b.value - l.value).abs());
                    last = Some(b);
                    if moved.is_some_and(|m| {
                        m <= self.spec.bound_tol * last.as_ref().unwrap().value.abs()
                    }) {
                        break;
                    }
                }
                Err(SolverError::PriceUnresolved { .. }) if 2 * g - 1 <= self.max_bound_grid() => {
                    tried.push((g, None));
                    last = None;
                }
                Err(e) => return Err(e.into()),
            }
            if 2 * g - 1 > self.max_bound_grid() {
                break;
            }
            g = 2 * g - 1;
        }
        match last {
            Some(b) => Ok((b, g, tried)),
            None => unreachable!("an unresolved last grid returns its error"),
        }
    }
    /// The bound on a grid of `grid` nodes, its price searched from
    /// `guess` (λ* on a coarser grid) when there is one.
    fn bound_near(
        &self,
        c: usize,
        grid: usize,
        guess: Option<f64>,
    ) -> Result<LagrangeBound, SolverError> {
        let (types, assignment) = (&self.pop.types, &self.pop.assignment);
        let nl = assignment.len() as f64;
        let counts = self.pop.counts();
        let classes: Vec<LoopClass> = types
            .iter()
            .zip(&counts)
            .filter(|(_, &k)| k > 0)
            .map(|(t, &k)| LoopClass {
                problem: t.trigger_problem(),
                constant: t.constant,
                share: k as f64 / nl,
            })
            .collect();
        let opts = SolveParams {
            grid,
            margin: self.spec.margin,
            ..SolveParams::default()
        }
        .check()?;
        lagrangian_bound_near(&classes, c as f64 / nl, &opts, guess)
    }
    /// The cell of capacity number j.
    pub fn cell(&self, j: usize) -> Result<Cell, CliError> {
        let spec = &self.spec;
        let (types, assignment) = (&self.pop.types, &self.pop.assignment);
        let nl = assignment.len();
        let c = spec.capacities[j];
        let needs_price = spec
            .schedulers
            .iter()
            .any(|s| matches!(s, SchedulerName::Price | SchedulerName::Exact));
        let calibration = if needs_price {
            Some(calibrate_price(
                types,
                assignment,
                c,
                spec.calibration_steps.unwrap_or(spec.steps),
                spec.seed ^ CALIBRATION_SALT,
                &PriceOptions {
                    sample: spec.calibration_loops,
                    tolerance: spec.rate_tolerance,
                    max_iterations: 60,
                    // The regime of the runs the price is for.
                    burn_in: spec.burn_in.unwrap_or(spec.steps / 4),
                },
            )?)
        } else {
            None
        };
        let price = calibration.map(|cal| cal.theta);
        let (bound, bgrid, bound_grids) = self.converged_bound(c)?;
        let burn = spec.burn_in.unwrap_or(spec.steps / 4);
        let mut rows = Vec::new();
        let mut costs = Vec::new();
        for &name in &spec.schedulers {
            let sched = match name {
                SchedulerName::Voip => Scheduler::TopVoip,
                SchedulerName::Aoi => Scheduler::TopAoi,
                SchedulerName::RoundRobin => Scheduler::RoundRobin,
                SchedulerName::Random => Scheduler::Random,
                SchedulerName::Price => Scheduler::Price {
                    theta: price.unwrap_or(0.0),
                },
                SchedulerName::Exact | SchedulerName::ExactLagrange => {
                    let (theta, grid) = if name == SchedulerName::Exact {
                        (price.unwrap_or(0.0), spec.grid)
                    } else {
                        (bound.lambda, bgrid)
                    };
                    let tables = exact_tables(types, theta, grid, spec)?;
                    Scheduler::TopExactVoi(Arc::new(move |t, eta: &[f64]| {
                        tables[t].send_value(eta)
                    }))
                }
            };
            // Independent replications (replication 0 on the spec's seed),
            // each after the burn-in.
            let mut means = Vec::with_capacity(spec.replications);
            let mut first = None;
            for rep in 0..spec.replications {
                let seed = spec.seed ^ (rep as u64).wrapping_mul(REPLICATION_SALT);
                let r = simulate_after_burn_in(
                    types,
                    assignment,
                    c,
                    sched.clone(),
                    burn,
                    spec.steps,
                    seed,
                )?;
                means.push(r.summary.mean_cost);
                if first.is_none() {
                    first = Some(r);
                }
            }
            let r = first.expect("at least one replication");
            if c == self.mid() {
                costs.push((name, r.costs.clone()));
            }
            let nr = means.len() as f64;
            let mean = means.iter().sum::<f64>() / nr;
            let replication_se = if means.len() > 1 {
                (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (nr - 1.0) / nr).sqrt()
            } else {
                f64::NAN
            };
            let mut run = r.summary;
            run.mean_cost = mean;
            run.scheduler = name.as_str().to_string();
            let unbounded: Vec<String> = if name == SchedulerName::Random {
                let radii: Vec<f64> = assignment
                    .iter()
                    .map(|&t| types[t as usize].spectral_radius)
                    .collect();
                random_unbounded(&radii, c)
                    .into_iter()
                    .map(String::from)
                    .collect()
            } else {
                Vec::new()
            };
            for f in &unbounded {
                match f.as_str() {
                    "mean_cost" => run.mean_cost = f64::NAN,
                    "cost_se" => run.cost_se = f64::NAN,
                    "worst" => run.max_cost = f64::NAN,
                    "p99" => run.p99 = f64::NAN,
                    "p90" => run.p90 = f64::NAN,
                    _ => run.p50 = f64::NAN,
                }
            }
            let above = run.mean_cost - bound.value;
            rows.push(Row {
                capacity_fraction: c as f64 / nl as f64,
                price: match name {
                    SchedulerName::Price | SchedulerName::Exact => price,
                    SchedulerName::ExactLagrange => Some(bound.lambda),
                    _ => None,
                },
                bound: bound.value,
                replications: spec.replications,
                replication_se: if run.mean_cost.is_nan() {
                    f64::NAN
                } else {
                    replication_se
                },
                above_bound: above,
                above_bound_pct: 100.0 * above / bound.value,
                run,
                unbounded,
            });
        }
        Ok(Cell {
            capacity: c,
            calibration,
            bound: Some(bound),
            bound_grids,
            rows,
            costs: (c == self.mid()).then_some(costs),
        })
    }
}

impl crate::shard::Cells for Study {
    type Row = Cell;
    fn count(&self) -> usize {
        self.spec.capacities.len()
    }
    fn run(&self, j: usize) -> Result<Vec<Cell>, CliError> {
        Ok(vec![self.cell(j)?])
    }
}

/// Runs the experiment into `dir` (which must exist): `multiloop.csv`,
/// `summary.json`, `spec.toml`, `cost_vs_c.{png,svg}`,
/// `cost_distribution.{png,svg}`.
pub fn run(spec: &MultiSpec, dir: &Path, quiet: bool) -> Result<MultiSummary, CliError> {
    let study = Study::new(spec.clone())?;
    let all: Vec<usize> = (0..spec.capacities.len()).collect();
    let cells = crate::shard::run_cells(&study, &all, quiet, "multiloop")?;
    render(
        &study,
        cells.into_iter().flat_map(|(_, c)| c).collect(),
        dir,
    )
}

impl crate::study::Study for Study {
    const KIND: &'static str = "multiloop";
    type Summary = MultiSummary;
    fn from_spec(text: &str) -> Result<Study, CliError> {
        Study::new(parse_multi_spec(text)?)
    }
    /// (The spec kept with the outputs is the one parsed, written back.)
    fn render(&self, _: &str, cells: Vec<Cell>, dir: &Path) -> Result<MultiSummary, CliError> {
        render(self, cells, dir)
    }
}

/// Writes the CSV, figures and summary.json of the cells (in capacity
/// order) into `dir`; a single run and a merge of shards both end here.
pub fn render(study: &Study, cells: Vec<Cell>, dir: &Path) -> Result<MultiSummary, CliError> {
    let spec = &study.spec;
    let (types, assignment) = (&study.pop.types, &study.pop.assignment);
    let nl = assignment.len();
    let mid = study.mid();
    let mut rows = Vec::new();
    let mut calibrations = Vec::new();
    let mut bounds = Vec::new();
    let mut bound_grids = Vec::new();
    let mut dists: Vec<(SchedulerName, Vec<f64>)> = Vec::new();
    for cell in cells {
        if let Some(cal) = cell.calibration {
            calibrations.push((cell.capacity, cal));
        }
        if let Some(b) = cell.bound {
            bounds.push((cell.capacity, b));
            bound_grids.push(BoundRefinement::of(
                cell.capacity,
                &cell.bound_grids,
                spec.bound_tol,
            ));
        }
        rows.extend(cell.rows);
        if let Some(c) = cell.costs {
            dists = c;
        }
    }
    let mut out = crate::outputs::Outputs::new(dir);
    // The table.
    let csv: Vec<CsvRow> = rows.iter().map(CsvRow::of).collect();
    out.csv("multiloop.csv", &crate::table::Csv::of(&csv))?;
    let spec_text = toml::to_string(&MultiFile {
        multiloop: spec.clone(),
    })
    .map_err(|e| CliError::internal(format!("spec.toml: {e}")))?;
    out.file("spec.toml", spec_text.as_bytes())?;
    // Figures.
    let series = |f: &dyn Fn(&Row) -> f64, only: &dyn Fn(SchedulerName) -> bool| -> Vec<Series> {
        let shown: Vec<SchedulerName> = spec
            .schedulers
            .iter()
            .copied()
            .filter(|&s| only(s))
            .collect();
        shown
            .iter()
            .map(|&name| {
                let pts = rows
                    .iter()
                    .filter(|r| r.run.scheduler == name.as_str())
                    .map(|r| (r.capacity_fraction, f(r)))
                    .collect();
                Series::new(name.label(), Mark::Line, name.color(), pts)
            })
            .chain(shown.iter().map(|&name| {
                let pts = rows
                    .iter()
                    .filter(|r| r.run.scheduler == name.as_str())
                    .map(|r| (r.capacity_fraction, f(r)))
                    .collect();
                Series::new("", Mark::Points, name.color(), pts)
            }))
            .collect()
    };
    // Runs with no finite long-run mean are left off, and said so.
    let left_off = rows
        .iter()
        .filter(|r| r.unbounded.iter().any(|f| f == "mean_cost"))
        .map(|r| r.capacity_fraction)
        .fold(f64::NAN, f64::max);
    let x_label = if left_off.is_nan() {
        "channel capacity c / N (packets per step per loop)".to_string()
    } else {
        format!(
            "channel capacity c / N (random: unbounded mean at c / N ≤ {}, left off)",
            Num(left_off)
        )
    };
    let bound_series = |f: &dyn Fn(&LagrangeBound) -> f64| {
        Series::new(
            "Lagrangian lower bound (MODEL.md §9)",
            Mark::Dashed,
            6,
            bounds
                .iter()
                .map(|(_, b)| (b.capacity_fraction, f(b)))
                .collect(),
        )
    };
    let mut s1 = series(&|r: &Row| r.run.mean_cost.log10(), &|_| true);
    s1.push(bound_series(&|b| b.value.log10()));
    let mut p1 = Panel::new(
        format!("{}: N = {nl} loops, {} steps", spec.name, spec.steps),
        x_label,
        "log10 of mean LQG cost per loop",
        s1,
    );
    p1.legend = Legend::UpperRight;
    p1.headroom = 0.15;
    let mut p2 = Panel::new(
        "Worst-off loops: 99th percentile of the per-loop cost",
        "channel capacity c / N (packets per step per loop)",
        "log10 of p99 of per-loop cost",
        series(&|r: &Row| r.run.p99.log10(), &|_| true),
    );
    p2.legend = Legend::UpperRight;
    p2.headroom = 0.15;
    let state_aware =
        |s: SchedulerName| !matches!(s, SchedulerName::RoundRobin | SchedulerName::Random);
    // The state-aware schedulers relative to the lower bound, at equal c.
    let bound_of = |c: usize| {
        bounds
            .iter()
            .find(|(bc, _)| *bc == c)
            .map_or(f64::NAN, |(_, b)| b.value)
    };
    let mut s_lin = series(
        &|r: &Row| r.run.mean_cost / bound_of(r.run.capacity),
        &state_aware,
    );
    s_lin.push(bound_series(&|_| 1.0));
    let mut p_lin = Panel::new(
        "State-aware schedulers relative to the lower bound",
        "channel capacity c / N (packets per step per loop)",
        "mean cost / Lagrangian lower bound",
        s_lin,
    );
    p_lin.legend = Legend::UpperRight;
    p_lin.headroom = 0.3;
    let mut panels = vec![p1];
    if spec.schedulers.iter().any(|&s| state_aware(s)) {
        panels.push(p_lin);
    }
    panels.push(p2);
    out.figure("cost_vs_c", &panels, 900, 400)?;
    // Per-loop cost distribution at the middle capacity: the sorted
    // costs (empirical quantile function), at most 400 points per curve.
    let dist_series: Vec<Series> = dists
        .iter()
        .map(|(name, costs)| {
            let mut v = costs.clone();
            v.sort_by(f64::total_cmp);
            let k = v.len().min(400);
            let pts = (0..k)
                .map(|j| {
                    let q = if k > 1 {
                        j as f64 / (k - 1) as f64
                    } else {
                        0.5
                    };
                    (q, voi::multiloop::quantile_sorted(&v, q).log10())
                })
                .collect();
            Series::new(name.label(), Mark::Line, name.color(), pts)
        })
        .collect();
    let mut p3 = Panel::new(
        format!(
            "Per-loop cost distribution at c = {mid} (c/N = {:.3})",
            mid as f64 / nl as f64
        ),
        "fraction of loops (sorted by cost)",
        "log10 of per-loop LQG cost J_i",
        dist_series,
    );
    p3.legend = Legend::UpperLeft;
    p3.headroom = 0.3;
    out.figure("cost_distribution", &[p3], 900, 480)?;
    let counts = study.pop.counts();
    let mut warnings: Vec<String> = rows
        .iter()
        .filter(|r| r.run.scheduler == SchedulerName::Price.as_str())
        .filter_map(|r| {
            let q = r.capacity_fraction;
            let miss = (r.run.attempt_rate - q) / q;
            (miss.abs() > PRICE_RATE_TOLERANCE).then(|| {
                if q >= 1.0 {
                    format!(
                        "price scheme at c = {}: c ≥ N, no price meets c/N = {q} (every loop attempts every step)",
                        r.run.capacity
                    )
                } else {
                    format!(
                        "price scheme at c = {}: attempt rate {} misses c/N = {q} by {:.2} % (more than {} %): raise calibration_steps or calibration_loops",
                        r.run.capacity,
                        r.run.attempt_rate,
                        100.0 * miss,
                        100.0 * PRICE_RATE_TOLERANCE
                    )
                }
            })
        })
        .collect();
    // The bound's own resolution, and any scheduler below it by more than
    // the comparison's error (3 replication se plus the bound's error).
    for b in &bound_grids {
        if !b.converged {
            warnings.push(format!(
                "bound at c = {}: still moving by {:.3} % at grid {} (bound_tol {} %): raise max_bound_grid",
                b.capacity,
                100.0 * b.error / b.value.abs(),
                b.grid,
                100.0 * spec.bound_tol
            ));
        }
    }
    for r in &rows {
        let err = bound_grids
            .iter()
            .find(|b| b.capacity == r.run.capacity)
            .map_or(0.0, |b| b.error);
        let se = if r.replication_se.is_nan() {
            0.0
        } else {
            r.replication_se
        };
        if r.above_bound < -(3.0 * se + err) {
            warnings.push(format!(
                "{} at c = {}: {:.4} below the bound {:.4}, beyond 3 replication se ({:.4}) plus the bound's error ({:.4})",
                r.run.scheduler,
                r.run.capacity,
                -r.above_bound,
                r.bound,
                3.0 * se,
                err
            ));
        }
    }
    let mut summary = MultiSummary {
        name: spec.name.clone(),
        version: voi::VERSION.to_string(),
        seed: spec.seed,
        steps: spec.steps,
        loops: nl,
        types: types
            .iter()
            .zip(&counts)
            .map(|(t, &loops)| TypeRecord {
                n: t.n,
                tau: t.tau,
                spectral_radius: t.spectral_radius,
                constant: t.constant,
                loops,
            })
            .collect(),
        calibrations,
        bounds,
        bound_grids,
        warnings,
        rows,
        files: out.into_files(),
    };
    summary.files.push("summary.json".into());
    crate::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}
