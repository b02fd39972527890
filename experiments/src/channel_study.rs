//! The imperfect-network study (`[channel_study]` specs): on a lossy channel
//! with acknowledgements the exact DP's predictions of every policy beside a
//! Monte Carlo run on that channel, against the loss probability; on
//! channels with random delay the averaged-weight approximation of the DP
//! beside Monte Carlo (docs/channel.md). Every row also has the model's
//! error paired against the same noise
//! ([`voi::montecarlo::run_paired_with_model`]).
//!
//! ```toml
//! [channel_study]
//! name = "channel"
//! preset = "paper"            # or an inline [system] table
//! seed = 11
//! trials = 1000
//! delay_trials = 400000      # the random-delay cells (default: trials)
//! grid = 65
//! theta = 0.3
//! period = 3
//! losses = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
//! delay_pmfs = [{ 2 = 0.7, 3 = 0.2, 4 = 0.1 }, { 1 = 0.5, 4 = 0.5 }]
//! ```
//!
//! The work is a list of independent cells (one per loss value, one per
//! pmf), which is what `reproduce --shard` splits.

use crate::reproduce::{DpPoint, McPoint};
use crate::shard::Cells;
use crate::CliError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use voi::model::SystemSpec;
use voi::montecarlo::{run_paired_with_model, Channel, Entry, Loss, McConfig};
use voi::policy::Policy;
use voi::{NcsProblem, System};
use voi_solvers::{dp, PolicyId, SolveOptions, SolveParams};

/// The `[channel_study]` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelStudy {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub preset: Option<String>,
    pub seed: u64,
    pub trials: usize,
    /// Trials of the random-delay cells (default `trials`): their model
    /// errors are small, and the paired estimate needs more trials to
    /// resolve them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_trials: Option<usize>,
    #[serde(default = "default_grid")]
    pub grid: usize,
    pub theta: f64,
    /// Period of the periodic policy.
    #[serde(default = "default_period")]
    pub period: usize,
    /// Loss probabilities (Bernoulli, acknowledged).
    #[serde(default)]
    pub losses: Vec<f64>,
    /// Delay distributions: {delay = probability}.
    #[serde(default)]
    pub delay_pmfs: Vec<BTreeMap<String, f64>>,
}

fn default_grid() -> usize {
    dp::DEFAULT_GRID
}
fn default_period() -> usize {
    3
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    channel_study: ChannelStudy,
    #[serde(default)]
    system: Option<SystemSpec>,
}

/// A checked study.
#[derive(Debug, Clone)]
pub struct Study {
    pub spec: ChannelStudy,
    pub system: System,
    /// The pmfs as (delay, probability) lists.
    pub pmfs: Vec<Vec<(usize, f64)>>,
}

fn bad(field: &str, why: impl std::fmt::Display) -> CliError {
    CliError::input(format!("spec: channel_study.{field}: {why}"))
}

/// Parses and checks a `[channel_study]` spec.
pub fn parse(text: &str) -> Result<Study, CliError> {
    let file: File = crate::parse_toml(text)?;
    let s = file.channel_study;
    let system = crate::spec::spec_system("channel_study", s.preset.as_deref(), file.system)?;
    if s.name.trim().is_empty() {
        return Err(bad("name", "must not be empty"));
    }
    if s.trials < 2 {
        return Err(bad("trials", format!("{} (need at least 2)", s.trials)));
    }
    if let Some(t) = s.delay_trials.filter(|&t| t < 2) {
        return Err(bad("delay_trials", format!("{t} (need at least 2)")));
    }
    voi::policy::check_theta(s.theta)?;
    if s.period == 0 {
        return Err(bad("period", "periods start at 1"));
    }
    if s.losses.is_empty() && s.delay_pmfs.is_empty() {
        return Err(bad("losses", "give at least one loss value or delay pmf"));
    }
    for &p in &s.losses {
        voi::problem::check_loss(p).map_err(|e| bad("losses", e))?;
    }
    let mut pmfs = Vec::new();
    for (i, m) in s.delay_pmfs.iter().enumerate() {
        let mut pmf = Vec::new();
        for (k, &p) in m {
            let d: usize = k.trim().parse().map_err(|_| {
                bad(
                    "delay_pmfs",
                    format!("entry {i}: key `{k}` is not a delay in steps"),
                )
            })?;
            if d > system.horizon() {
                return Err(bad(
                    "delay_pmfs",
                    format!(
                        "entry {i}: delay {d} exceeds the horizon {}",
                        system.horizon()
                    ),
                ));
            }
            pmf.push((d, p));
        }
        pmf.sort_by_key(|x| x.0);
        let ch = Channel {
            delay: pmf.clone(),
            loss: Loss::None,
            acks: false,
        };
        ch.check()
            .map_err(|e| bad("delay_pmfs", format!("entry {i}: {e}")))?;
        pmfs.push(pmf);
    }
    if system.delay_exceeds_horizon() {
        return Err(CliError::input(
            "spec: the system's delay exceeds its horizon",
        ));
    }
    Ok(Study {
        spec: s,
        system,
        pmfs,
    })
}

/// One policy in one cell: prediction and Monte Carlo.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// "loss" (exact DP) or "delay" (averaged-weight approximation).
    pub kind: String,
    /// The loss probability, or the pmf's mean delay.
    pub parameter: f64,
    /// The channel, as text.
    pub channel: String,
    pub policy: String,
    pub dp: DpPoint,
    pub mc: McPoint,
    /// |DP − MC| of the total cost in Monte Carlo standard errors (None
    /// when the Monte Carlo total has no spread).
    pub z_total: Option<f64>,
    /// Whether the Monte Carlo standard error means anything: under loss p
    /// a policy that retries r steps after a failure lets the error grow
    /// like A^r per lost attempt, and when p·ρ(A)^{4r} ≥ 1 the cost has no
    /// finite variance in the long run (rare long loss runs dominate the
    /// mean). r = the period for `periodic`, 1 for the others (they retry
    /// at once while the error is large).
    pub mc_reliable: bool,
    /// E[Ψ_model − Ψ_true] of the DP's problem for this channel, paired
    /// against the same noise ([`voi::montecarlo::run_paired_with_model`]):
    /// the model's prediction error, up to the DP's grid error, with a far
    /// smaller standard error than |DP − MC|'s.
    #[serde(default)]
    pub model_error: Option<ModelError>,
}

/// A paired estimate of the model's error, absolute and in % of the Monte
/// Carlo total cost.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ModelError {
    pub mean: f64,
    pub se: f64,
    pub pct: f64,
    pub pct_se: f64,
}

/// A line of channel_study.csv: a [`Row`] with its Monte Carlo estimates
/// and the paired model error as columns.
#[derive(Serialize, Default)]
struct CsvRow<'a> {
    kind: &'a str,
    parameter: f64,
    channel: &'a str,
    policy: &'a str,
    dp_total_cost: f64,
    mc_total_cost: f64,
    mc_total_cost_se: f64,
    dp_rate: f64,
    mc_rate: f64,
    mc_rate_se: f64,
    dp_mse: f64,
    mc_mse: f64,
    mc_mse_se: f64,
    z_total: Option<f64>,
    model_error: Option<f64>,
    model_error_se: Option<f64>,
    model_error_pct: Option<f64>,
}

impl<'a> CsvRow<'a> {
    fn of(r: &'a Row) -> CsvRow<'a> {
        CsvRow {
            kind: &r.kind,
            parameter: r.parameter,
            channel: &r.channel,
            policy: &r.policy,
            dp_total_cost: r.dp.total_cost,
            mc_total_cost: r.mc.total_cost.mean,
            mc_total_cost_se: r.mc.total_cost.se,
            dp_rate: r.dp.rate,
            mc_rate: r.mc.rate.mean,
            mc_rate_se: r.mc.rate.se,
            dp_mse: r.dp.mse,
            mc_mse: r.mc.mse.mean,
            mc_mse_se: r.mc.mse.se,
            z_total: r.z_total,
            model_error: r.model_error.map(|e| e.mean),
            model_error_se: r.model_error.map(|e| e.se),
            model_error_pct: r.model_error.map(|e| e.pct),
        }
    }
}

fn pmf_text(pmf: &[(usize, f64)]) -> String {
    pmf.iter()
        .map(|(d, p)| format!("{d}={p}"))
        .collect::<Vec<_>>()
        .join(" ")
}

impl Study {
    fn opts(&self) -> Result<SolveOptions, CliError> {
        Ok(SolveParams {
            grid: self.spec.grid,
            cancel: Some(crate::interrupt_flag()),
            ..SolveParams::default()
        }
        .check()?)
    }

    /// Checks what can fail before long work (grids, boxes).
    pub fn precheck(&self) -> Result<(), CliError> {
        let ncs = NcsProblem::new(&self.system)?;
        dp::prepare(&ncs.trigger, self.spec.theta, &self.opts()?)?;
        // The lossy problems too (their tails can overflow).
        for &p in &self.spec.losses {
            dp::prepare(&ncs.trigger.with_loss(p)?, self.spec.theta, &self.opts()?)?;
        }
        Ok(())
    }

    fn cell(&self, j: usize) -> Result<Vec<Row>, CliError> {
        let s = &self.spec;
        let theta = s.theta;
        let opts = self.opts()?;
        // One channel per cell: the Monte Carlo runs it, and the DP's
        // problem is derived from it (exact for acknowledged loss, the
        // pmf-averaged weight for a random delay).
        let (kind, parameter, channel) = if j < s.losses.len() {
            let p = s.losses[j];
            let ch = Channel {
                delay: vec![(self.system.delay(), 1.0)],
                loss: Loss::Bernoulli(p),
                acks: true,
            };
            ("loss", p, ch)
        } else {
            let pmf = &self.pmfs[j - s.losses.len()];
            let mean = pmf.iter().map(|&(d, p)| d as f64 * p).sum();
            let ch = Channel {
                delay: pmf.clone(),
                loss: Loss::None,
                acks: false,
            };
            ("delay", mean, ch)
        };
        // The paper's VoIP is built on the configured system on every
        // channel; under a random delay the proxy of the DP's problem is
        // the rule with the pmf-averaged weight (`voip_avg_delay`, the
        // loss-aware definition on a channel without loss).
        let mut ids = vec![PolicyId::Optimal, PolicyId::Voip];
        if kind == "loss" {
            ids.extend([PolicyId::VoipLossAware, PolicyId::Aoi, PolicyId::AgeOptimal]);
        } else {
            ids.push(PolicyId::VoipLossAware);
        }
        ids.push(PolicyId::periodic(s.period));
        let voi_solvers::compare::OnChannel {
            ncs,
            comparison: cmp,
            ..
        } = voi_solvers::compare::compare_on_channel(&self.system, &channel, theta, &ids, &opts)?;
        let named: Vec<(&str, &dyn Policy, voi::Metrics, usize)> = cmp
            .results
            .iter()
            .map(|c| {
                let retry = match c.policy {
                    PolicyId::Periodic { period, .. } => period,
                    _ => 1,
                };
                (
                    c.policy.name_for(c.built_for),
                    c.rule.as_policy(),
                    c.metrics,
                    retry,
                )
            })
            .collect();
        let entries: Vec<Entry> = named
            .iter()
            .map(|&(_, policy, _, _)| Entry { policy, theta })
            .collect();
        let flag = crate::interrupt_flag();
        let trials = if kind == "delay" {
            s.delay_trials.unwrap_or(s.trials)
        } else {
            s.trials
        };
        let (mc, gaps) = run_paired_with_model(
            &ncs,
            &entries,
            &McConfig {
                trials,
                seed: s.seed,
                trace_trial: None,
            },
            &channel,
            &flag,
            &ncs,
        )?;
        let rho = self
            .system
            .a()
            .eigenvalues()
            .map_err(|_| CliError::internal("eigenvalues of A failed"))?
            .iter()
            .map(|l| l.re.hypot(l.im))
            .fold(0.0, f64::max);
        let loss = if kind == "loss" { parameter } else { 0.0 };
        let mut rows = Vec::new();
        for ((&(name, _, m, retry), rep), gap) in named.iter().zip(&mc.reports).zip(&gaps) {
            let mcp = McPoint::from(rep);
            let mean = mcp.total_cost.mean;
            rows.push(Row {
                kind: kind.into(),
                parameter,
                channel: match kind {
                    "loss" => format!(
                        "loss {parameter} (acknowledged), delay {}",
                        self.system.delay()
                    ),
                    _ => format!("delay pmf {}", pmf_text(&channel.delay)),
                },
                policy: name.to_string(),
                dp: DpPoint::from(m),
                z_total: (mcp.total_cost.se > 0.0)
                    .then(|| (m.total_cost - mcp.total_cost.mean).abs() / mcp.total_cost.se),
                mc: mcp,
                mc_reliable: loss * rho.powi(4 * retry as i32) < 1.0,
                model_error: Some(ModelError {
                    mean: -gap.mean,
                    se: gap.se,
                    pct: -100.0 * gap.mean / mean,
                    pct_se: 100.0 * gap.se / mean,
                }),
            });
        }
        Ok(rows)
    }
}

/// What `reproduce` writes as summary.json for a channel study.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub experiment: String,
    pub kind: &'static str,
    pub version: String,
    pub seed: u64,
    pub trials: usize,
    pub grid: usize,
    pub theta: f64,
    pub rows: Vec<Row>,
    pub checks: Vec<crate::reproduce::Check>,
    pub files: Vec<String>,
}

impl Cells for Study {
    type Row = Row;
    fn count(&self) -> usize {
        self.spec.losses.len() + self.pmfs.len()
    }
    fn run(&self, j: usize) -> Result<Vec<Row>, CliError> {
        self.cell(j)
    }
}

/// (x, y) pairs of a series.
type Points = Vec<(f64, f64)>;

fn series_for(
    rows: &[Row],
    kind: &str,
    policy: &str,
    f: impl Fn(&Row) -> (f64, f64, f64),
) -> (Points, Points, Points) {
    let mut dp = Vec::new();
    let mut mc = Vec::new();
    let mut err = Vec::new();
    for r in rows.iter().filter(|r| r.kind == kind && r.policy == policy) {
        let (d, m, se) = f(r);
        dp.push((r.parameter, d));
        mc.push((r.parameter, m));
        err.push((m - 3.0 * se, m + 3.0 * se));
    }
    (dp, mc, err)
}

/// The policies the figures draw, with their colours: `voip` is the
/// paper's rule (send iff η'M_kη > θ) on every channel; `voip_loss_aware`
/// discounts an attempt by 1 − p; `voip_avg_delay` is the rule with the
/// pmf-averaged weight of a random delay (MODEL.md §6).
const POLICIES: [(&str, usize); 7] = [
    ("optimal", 0),
    ("voip", 1),
    ("aoi", 2),
    ("periodic", 3),
    ("age_optimal", 4),
    ("voip_loss_aware", 5),
    ("voip_avg_delay", 6),
];

impl crate::study::Study for Study {
    const KIND: &'static str = "channel_study";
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

/// Writes the figures, CSV, REPORT.md and summary.json of the rows (cell
/// order) into `dir`; a single run and a merge of shards both end here.
pub fn render(study: &Study, text: &str, rows: Vec<Row>, dir: &Path) -> Result<Summary, CliError> {
    use crate::plot::{Mark, Panel, Series};
    let s = &study.spec;
    let mut out = crate::outputs::Outputs::new(dir);
    out.file("spec.toml", text.as_bytes())?;
    let csv: Vec<CsvRow> = rows.iter().map(CsvRow::of).collect();
    out.csv("channel_study.csv", &crate::table::Csv::of(&csv))?;
    let mut checks = Vec::new();
    if !s.losses.is_empty() {
        let mut cost = Vec::new();
        let mut rate = Vec::new();
        // Costs are drawn where the Monte Carlo can check them (a
        // heavy-tailed periodic cost would flatten every other curve).
        let shown: Vec<Row> = rows
            .iter()
            .filter(|r| r.kind == "loss" && r.mc_reliable)
            .cloned()
            .collect();
        for (pol, color) in POLICIES {
            let (d, m, e) = series_for(&shown, "loss", pol, |r| {
                (r.dp.total_cost, r.mc.total_cost.mean, r.mc.total_cost.se)
            });
            if d.is_empty() {
                continue;
            }
            cost.push(Series::new(pol, Mark::Line, color, d));
            let mut pts = Series::new("", Mark::Points, color, m);
            pts.y_err = Some(e);
            cost.push(pts);
            let (d, m, e) = series_for(&rows, "loss", pol, |r| {
                (r.dp.rate, r.mc.rate.mean, r.mc.rate.se)
            });
            rate.push(Series::new(pol, Mark::Line, color, d));
            let mut pts = Series::new("", Mark::Points, color, m);
            pts.y_err = Some(e);
            rate.push(pts);
        }
        let mut p1 = Panel::new(
            format!("Cost against acknowledged packet loss, θ = {}: exact DP (lines), Monte Carlo ± 3 se (points)", s.theta),
            "loss probability p",
            "total cost Ψ",
            cost,
        );
        p1.legend = crate::plot::Legend::UpperLeft;
        p1.headroom = 0.35;
        let mut p2 = Panel::new(
            "Attempted transmission rate (periodic: every period, whatever the loss)",
            "loss probability p",
            "rate",
            rate,
        );
        p2.y_from_zero = true;
        p2.headroom = 0.3;
        p2.legend = crate::plot::Legend::LowerRight;
        out.figure("loss", &[p1, p2], 900, 480)?;
        let loss_rows: Vec<&Row> = rows
            .iter()
            .filter(|r| r.kind == "loss" && r.mc_reliable)
            .collect();
        let heavy: Vec<String> = rows
            .iter()
            .filter(|r| r.kind == "loss" && !r.mc_reliable)
            .map(|r| format!("{} at p = {}", r.policy, r.parameter))
            .collect();
        let worst = loss_rows
            .iter()
            .filter_map(|r| r.z_total)
            .fold(0.0, f64::max);
        // Without spread the Monte Carlo total must equal the prediction.
        let agrees = |r: &Row| match r.z_total {
            Some(z) => z <= 3.0,
            None => (r.dp.total_cost - r.mc.total_cost.mean).abs() <= 1e-9 * r.dp.total_cost.abs(),
        };
        checks.push(crate::reproduce::Check {
            what: "exact DP under acknowledged loss agrees with Monte Carlo (total cost within 3 se)".into(),
            passed: loss_rows.iter().all(|r| agrees(r)),
            detail: format!(
                "{} policy-loss pairs, largest deviation {:.2} se{}",
                loss_rows.len(),
                worst,
                if heavy.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; left out as heavy-tailed (p·ρ(A)^(4·retry) ≥ 1, no meaningful standard error): {}",
                        heavy.join(", ")
                    )
                }
            ),
        });
    }
    if !study.pmfs.is_empty() {
        let mut err = Vec::new();
        for (pol, color) in POLICIES {
            let pts: Vec<&Row> = rows
                .iter()
                .filter(|r| r.kind == "delay" && r.policy == pol)
                .collect();
            if pts.is_empty() {
                continue;
            }
            // The paired estimate where the run has it (its se is far
            // smaller), else DP − MC with the Monte Carlo's se.
            let est = |r: &Row| match r.model_error {
                Some(e) => (e.pct, e.pct_se),
                None => (
                    100.0 * (r.dp.total_cost - r.mc.total_cost.mean) / r.mc.total_cost.mean,
                    100.0 * r.mc.total_cost.se / r.mc.total_cost.mean,
                ),
            };
            let mut ser = Series::new(
                pol,
                Mark::Points,
                color,
                pts.iter().map(|r| (r.parameter, est(r).0)).collect(),
            );
            ser.y_err = Some(
                pts.iter()
                    .map(|r| {
                        let (c, e) = est(r);
                        (c - 3.0 * e, c + 3.0 * e)
                    })
                    .collect(),
            );
            err.push(ser);
        }
        let mut p = Panel::new(
            "Random delay: error of the averaged-weight model, paired against the same noise (± 3 se)",
            "mean delay of the pmf (steps)",
            "E[Ψ_model − Ψ_true] / Ψ, %",
            err,
        );
        p.y_from_zero = true;
        p.headroom = 0.3;
        out.figure("random_delay", &[p], 900, 480)?;
    }
    let mut report = format!(
        "# {}\n\n{}\n\nθ = {}, {} trials ({} in the delay cells), seed {}, grid {}. Generated by `reproduce`, version {}.\n\n",
        s.name,
        s.description,
        s.theta,
        s.trials,
        s.delay_trials.unwrap_or(s.trials),
        s.seed,
        s.grid,
        voi::VERSION
    );
    report.push_str("| channel | policy | DP Ψ | MC Ψ ± se | \\|DP−MC\\|/se | model error (paired) | DP rate | MC rate |\n|---|---|---|---|---|---|---|---|\n");
    for r in &rows {
        report.push_str(&format!(
            "| {} | {} | {:.6} | {:.6} ± {:.1e} | {}{} | {} | {:.4} | {:.4} |\n",
            r.channel,
            r.policy,
            r.dp.total_cost,
            r.mc.total_cost.mean,
            r.mc.total_cost.se,
            r.z_total.map_or("—".into(), |z| format!("{z:.2}")),
            if r.mc_reliable { "" } else { " (heavy tail)" },
            r.model_error.map_or("—".into(), |e| format!(
                "{:+.3} % ± {:.3} %",
                e.pct, e.pct_se
            )),
            r.dp.rate,
            r.mc.rate.mean
        ));
    }
    report.push_str("\nLoss rows: the DP is exact (docs/channel.md). Delay rows: the DP uses the pmf-averaged stage weight, an approximation; the deviation is its error. Model error (paired): E[Ψ_model − Ψ_true] in % of the Monte Carlo Ψ, from per-trial differences of the true cost and the model's cost along the same trajectory (the model's prediction error up to the DP's grid error); `voip` is the paper's rule (configured delay's weights), `voip_avg_delay` the rule with the pmf-averaged weight.\n\n## Checks\n\n");
    for c in &checks {
        report.push_str(&format!(
            "- {} {}: {}\n",
            if c.passed { "ok" } else { "FAIL" },
            c.what,
            c.detail
        ));
    }
    out.file("REPORT.md", report.as_bytes())?;
    let summary = Summary {
        experiment: s.name.clone(),
        kind: "channel_study",
        version: voi::VERSION.to_string(),
        seed: s.seed,
        trials: s.trials,
        grid: s.grid,
        theta: s.theta,
        rows,
        checks,
        files: out.into_files(),
    };
    crate::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}
