//! Experiment specs: one TOML file names the system, the policies' knobs,
//! the Monte Carlo budget and seed, and the outputs, so that any results
//! folder can be regenerated from its recorded spec.
//!
//! ```toml
//! [experiment]
//! name = "paper"
//! preset = "paper"            # or an inline [system] table
//! seed = 2024
//! trials = 1000
//! grid = 65
//! thetas = [0.0, 0.03, 0.06]
//! periods = [2, 3, 4]
//! trace_theta = 0.3
//! equal_rates = [0.10, 0.20]
//! delays = [0, 1, 2]
//! delay_thetas = [0.1, 0.3]
//! policies = ["optimal", "voip", "aoi", "periodic", "age_optimal"]
//! outputs = ["trace", "mse_rate", "cost_rate", "gap", "equal_rate", "delay"]
//! ```

use crate::CliError;
use serde::{Deserialize, Serialize};
use std::path::Path;
use voi::model::SystemSpec;
use voi::System;

/// The outputs a spec can ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Output {
    /// Figs. 3–4: one trial's VoI trajectory, triggers, states and controls.
    Trace,
    /// Fig. 5: mse against rate.
    MseRate,
    /// Total cost against rate.
    CostRate,
    /// Suboptimality gap against θ.
    Gap,
    /// Costs at equal transmission rates.
    EqualRate,
    /// Costs against the delay τ.
    Delay,
}

impl Output {
    pub const ALL: [Output; 6] = [
        Output::Trace,
        Output::MseRate,
        Output::CostRate,
        Output::Gap,
        Output::EqualRate,
        Output::Delay,
    ];
}

/// The policies a spec can show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyName {
    /// The exact optimum (ρ_k from the DP).
    Optimal,
    /// The VoI proxy (ρ_k = 0).
    Voip,
    /// The AoI-based rule.
    Aoi,
    /// Periodic sends.
    Periodic,
    /// The best schedule-only policy (age DP).
    AgeOptimal,
}

impl PolicyName {
    pub const ALL: [PolicyName; 5] = [
        PolicyName::Optimal,
        PolicyName::Voip,
        PolicyName::Aoi,
        PolicyName::Periodic,
        PolicyName::AgeOptimal,
    ];
    /// The name used in tables and CSVs.
    pub fn as_str(self) -> &'static str {
        match self {
            PolicyName::Optimal => "optimal",
            PolicyName::Voip => "voip",
            PolicyName::Aoi => "aoi",
            PolicyName::Periodic => "periodic",
            PolicyName::AgeOptimal => "age_optimal",
        }
    }
}

/// The `[experiment]` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Built-in system (exclusive with a `[system]` table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    pub seed: u64,
    /// Monte Carlo trials per policy and point.
    pub trials: usize,
    /// DP grid nodes per axis.
    #[serde(default = "default_grid")]
    pub grid: usize,
    /// θ of the threshold policies (VoIP, AoI, optimal).
    pub thetas: Vec<f64>,
    /// Periods of the periodic policy.
    #[serde(default)]
    pub periods: Vec<usize>,
    /// θ of the traced trial (Figs. 3–4); default the largest θ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace_theta: Option<f64>,
    /// Index of the traced trial.
    #[serde(default)]
    pub trace_trial: usize,
    /// Target rates of the equal-rate comparison.
    #[serde(default)]
    pub equal_rates: Vec<f64>,
    /// How close a matched rate must be.
    #[serde(default = "default_rate_tolerance")]
    pub rate_tolerance: f64,
    /// Delays τ of the delay sweep.
    #[serde(default)]
    pub delays: Vec<usize>,
    /// θ values of the delay sweep.
    #[serde(default)]
    pub delay_thetas: Vec<f64>,
    /// Longest period tried for "periodic, best period" and for the
    /// periodic curve of the equal-rate table.
    #[serde(default = "default_max_period")]
    pub max_period: usize,
    /// The policies shown in the figures and tables (default: all). All
    /// are computed: the checks compare the optimum with the others.
    #[serde(default = "all_policies")]
    pub policies: Vec<PolicyName>,
    /// What to produce (default: everything).
    #[serde(default = "all_outputs")]
    pub outputs: Vec<Output>,
}

fn default_grid() -> usize {
    voi_solvers::dp::DEFAULT_GRID
}
fn default_rate_tolerance() -> f64 {
    0.002
}
fn default_max_period() -> usize {
    voi_solvers::DEFAULT_MAX_PERIOD
}
fn all_policies() -> Vec<PolicyName> {
    PolicyName::ALL.to_vec()
}
fn all_outputs() -> Vec<Output> {
    Output::ALL.to_vec()
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    experiment: Experiment,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    system: Option<SystemSpec>,
}

/// A checked spec with its system.
#[derive(Debug, Clone)]
pub struct Spec {
    pub experiment: Experiment,
    pub system: System,
    /// The spec's text as given (recorded beside the results).
    pub text: String,
}

impl Spec {
    pub fn has(&self, o: Output) -> bool {
        self.experiment.outputs.contains(&o)
    }
    /// Whether the policy of a table row (`periodic_best` counts as
    /// `periodic`) is to be shown.
    pub fn wants(&self, policy: &str) -> bool {
        let policy = if policy == "periodic_best" {
            "periodic"
        } else {
            policy
        };
        self.experiment
            .policies
            .iter()
            .any(|p| p.as_str() == policy)
    }
    /// The traced θ.
    pub fn trace_theta(&self) -> f64 {
        self.experiment.trace_theta.unwrap_or_else(|| {
            self.experiment
                .thetas
                .iter()
                .cloned()
                .fold(f64::MIN, f64::max)
        })
    }
}

/// The paper's spec, shipped with the toolkit.
pub const PAPER_SPEC: &str = include_str!("../specs/paper.toml");

fn bad(field: &str, why: impl std::fmt::Display) -> CliError {
    CliError::input(format!("spec: experiment.{field}: {why}"))
}

/// The system of a spec: `TABLE.preset` or an inline `[system]` table,
/// exactly one of them.
pub fn spec_system(
    table: &str,
    preset: Option<&str>,
    system: Option<SystemSpec>,
) -> Result<System, CliError> {
    match (preset, system) {
        (Some(_), Some(_)) => Err(CliError::input(format!(
            "spec: give either {table}.preset or a [system] table, not both"
        ))),
        (Some(p), None) => Ok(voi::preset(p)?),
        (None, Some(s)) => Ok(s.check()?),
        (None, None) => Err(CliError::input(format!(
            "spec: no system: give {table}.preset or a [system] table"
        ))),
    }
}

/// Parses and checks a spec.
pub fn parse_spec(text: &str) -> Result<Spec, CliError> {
    let file: SpecFile = crate::parse_toml(text)?;
    let e = file.experiment;
    let system = spec_system("experiment", e.preset.as_deref(), file.system)?;
    if system.delay_exceeds_horizon() {
        return Err(CliError::input(format!(
            "spec: delay {} exceeds horizon {}: no packet arrives, no policy can matter",
            system.delay(),
            system.horizon()
        )));
    }
    if e.name.trim().is_empty() {
        return Err(bad("name", "must not be empty"));
    }
    if e.trials < 2 {
        return Err(bad(
            "trials",
            format!("{} (need at least 2 for a confidence interval)", e.trials),
        ));
    }
    if e.thetas.is_empty() {
        return Err(bad("thetas", "give at least one θ"));
    }
    voi::policy::check_thetas(&e.thetas).map_err(|err| bad("thetas", err))?;
    voi::policy::check_thetas(&e.delay_thetas).map_err(|err| bad("delay_thetas", err))?;
    if let Some(t) = e.trace_theta {
        voi::policy::check_theta(t).map_err(|err| bad("trace_theta", err))?;
    }
    if e.trace_trial >= e.trials {
        return Err(bad(
            "trace_trial",
            format!("{} is not below trials = {}", e.trace_trial, e.trials),
        ));
    }
    if let Some(&p) = e.periods.iter().find(|&&p| p == 0) {
        return Err(bad("periods", format!("{p}; periods start at 1")));
    }
    for &r in &e.equal_rates {
        if !(r > 0.0 && r < 1.0) {
            return Err(bad("equal_rates", format!("{r}; rates lie in (0, 1)")));
        }
    }
    if !(e.rate_tolerance > 0.0 && e.rate_tolerance.is_finite()) {
        return Err(bad(
            "rate_tolerance",
            format!("{}; must be > 0", e.rate_tolerance),
        ));
    }
    if let Some(&d) = e.delays.iter().find(|&&d| d > system.horizon()) {
        return Err(bad(
            "delays",
            format!("{d} exceeds the horizon {}", system.horizon()),
        ));
    }
    if e.policies.is_empty() {
        return Err(bad("policies", "give at least one policy"));
    }
    if e.max_period == 0 {
        return Err(bad("max_period", "must be at least 1"));
    }
    if e.outputs.contains(&Output::Delay) && (e.delays.is_empty() || e.delay_thetas.is_empty()) {
        return Err(bad(
            "delays",
            "the delay output needs delays and delay_thetas",
        ));
    }
    if e.outputs.contains(&Output::EqualRate) && e.equal_rates.is_empty() {
        return Err(bad(
            "equal_rates",
            "the equal_rate output needs at least one rate",
        ));
    }
    Ok(Spec {
        experiment: e,
        system,
        text: text.to_string(),
    })
}

/// Reads and parses a spec file.
pub fn load_spec(path: &Path) -> Result<Spec, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::input(format!("--spec {}: {e}", path.display())))?;
    parse_spec(&text)
}
