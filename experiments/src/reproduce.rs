//! The `reproduce` experiment: the paper's figures from a spec, the exact
//! optimum beside them, and the comparisons the paper does not make
//! (total cost, gaps, equal rates, delay). Every number written is
//! computed here, from the DP (exact on the grid) or from Monte Carlo
//! (with 95 % confidence intervals, common random numbers).

use crate::plot::{write_figure, Legend, Mark, Panel, Series};
use crate::spec::{Output, Spec};
use crate::table::Csv;
use crate::{progress_bar, write_atomic, CliError};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use voi::montecarlo::{self, Entry, Estimate, McConfig, PolicyReport, Trace};
use voi::policy::{Periodic, Policy};
use voi::{Metrics, NcsProblem};
use voi_solvers::dp::{self, SolveOptions};
use voi_solvers::{best_period, compare, Comparison, PolicyId, Target};

/// Palette slots, the same policy in the same colour in every figure.
const C_OPT: usize = 0;
const C_VOIP: usize = 1;
const C_AOI: usize = 2;
const C_PER: usize = 3;
const C_AGE: usize = 4;

/// DP values of one policy at one θ.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
pub struct DpPoint {
    pub rate: f64,
    pub mse: f64,
    pub lqg_cost: f64,
    pub total_cost: f64,
}

impl From<Metrics> for DpPoint {
    fn from(m: Metrics) -> Self {
        DpPoint {
            rate: m.rate,
            mse: m.mse,
            lqg_cost: m.lqg_cost,
            total_cost: m.total_cost,
        }
    }
}

/// Monte Carlo values of one policy at one point.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
pub struct McPoint {
    pub rate: Estimate,
    pub mse: Estimate,
    pub lqg_cost: Estimate,
    pub total_cost: Estimate,
}

impl From<&PolicyReport> for McPoint {
    fn from(r: &PolicyReport) -> Self {
        McPoint {
            rate: r.rate,
            mse: r.mse,
            lqg_cost: r.lqg_cost,
            total_cost: r.total_cost,
        }
    }
}

/// One policy at one parameter: DP prediction and Monte Carlo.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub policy: String,
    /// θ (threshold policies) or the period.
    pub parameter: f64,
    pub dp: DpPoint,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mc: Option<McPoint>,
}

/// One row of the equal-rate table.
#[derive(Debug, Clone, Serialize)]
pub struct EqualRateRow {
    pub target_rate: f64,
    pub policy: String,
    /// θ found by bisection, or the interpolated period for `periodic`.
    pub parameter: f64,
    /// Whether the DP rate is within the tolerance of the target.
    pub matched: bool,
    pub dp: DpPoint,
    pub mc: McPoint,
    /// lqg_cost + θ_r · rate with θ_r the VoIP θ of this rate: one price
    /// per row, so totals differ only by control cost and rate.
    pub total_at_common_price: f64,
}

/// One row of the delay sweep.
#[derive(Debug, Clone, Serialize)]
pub struct DelayRow {
    pub tau: usize,
    pub theta: f64,
    pub policy: String,
    /// The best period for `periodic`, θ otherwise.
    pub parameter: f64,
    pub dp: DpPoint,
}

/// A computed invariant, reported with its outcome.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Check {
    pub what: String,
    pub passed: bool,
    pub detail: String,
}

/// Everything `reproduce` computed (written as summary.json).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub experiment: String,
    pub seed: u64,
    pub trials: usize,
    pub grid: usize,
    pub version: String,
    pub thetas: Vec<f64>,
    pub points: Vec<Point>,
    pub equal_rate: Vec<EqualRateRow>,
    pub delay: Vec<DelayRow>,
    pub checks: Vec<Check>,
    pub files: Vec<String>,
}

/// Shortest round-trip decimal of a number (deterministic).
fn num(x: f64) -> String {
    format!("{x}")
}

fn est_cells(e: &Estimate) -> [String; 3] {
    [num(e.mean), num(e.ci_low), num(e.ci_high)]
}

/// The θ-directory-free name of a policy at a parameter, for tables.
fn label(policy: &str, parameter: f64) -> String {
    if policy == "periodic" {
        format!("periodic p = {parameter}")
    } else {
        format!("{policy} θ = {parameter}")
    }
}

struct Ctx<'a> {
    spec: &'a Spec,
    ncs: NcsProblem,
    opts: SolveOptions,
    quiet: bool,
    dir: &'a Path,
    files: Vec<String>,
    /// Sends of the traced trial: (proxy, optimal).
    trace_sends: (usize, usize),
}

impl Ctx<'_> {
    /// The comparison of `policies` on the spec's plant at θ.
    fn compare(&self, theta: f64, policies: &[PolicyId]) -> Result<Comparison, CliError> {
        Ok(compare(
            &Target::Plant(&self.ncs),
            theta,
            policies,
            &self.opts,
        )?)
    }
    fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), CliError> {
        write_atomic(&self.dir.join(name), bytes)?;
        self.files.push(name.to_string());
        Ok(())
    }
    fn figure(
        &mut self,
        stem: &str,
        panels: &[Panel],
        width: u32,
        height: u32,
    ) -> Result<(), CliError> {
        write_figure(&self.dir.join(stem), panels, width, height)?;
        self.files.push(format!("{stem}.png"));
        self.files.push(format!("{stem}.svg"));
        Ok(())
    }
    fn mc(
        &self,
        entries: &[Entry],
        trace: Option<usize>,
    ) -> Result<montecarlo::McResult, CliError> {
        let cancel = self.opts.cancel.clone().unwrap_or_default();
        Ok(montecarlo::run_cancellable(
            &self.ncs,
            entries,
            &McConfig {
                trials: self.spec.experiment.trials,
                seed: self.spec.experiment.seed,
                trace_trial: trace,
            },
            &cancel,
        )?)
    }
}

/// The DP results at one θ.
struct ThetaDp {
    theta: f64,
    opt: DpPoint,
    voip: DpPoint,
    aoi: DpPoint,
    age: DpPoint,
    /// The comparison they come from (its rules run in the Monte Carlo).
    cmp: Comparison,
}

/// The figures of `id` in a comparison.
fn point(cmp: &Comparison, id: PolicyId) -> Result<DpPoint, CliError> {
    cmp.metrics(id)
        .map(DpPoint::from)
        .ok_or_else(|| CliError::internal(format!("{} was not compared", id.name())))
}

/// The rule of `id` in a comparison, for a Monte Carlo.
fn rule(cmp: &Comparison, id: PolicyId) -> Result<&dyn Policy, CliError> {
    cmp.get(id)
        .map(|c| c.rule.as_policy())
        .ok_or_else(|| CliError::internal(format!("{} was not compared", id.name())))
}

/// Runs the spec into `dir` (a fresh folder) and returns the summary.
pub fn run(spec: &Spec, dir: &Path, quiet: bool) -> Result<Summary, CliError> {
    let ex = &spec.experiment;
    let ncs = NcsProblem::new(&spec.system)?;
    let opts = SolveOptions {
        grid: ex.grid,
        cancel: Some(crate::interrupt_flag()),
        ..SolveOptions::default()
    };
    // Refuse bad grids and boxes before any long work.
    dp::prepare(&ncs.trigger, ex.thetas[0], &opts)?;
    let mut cx = Ctx {
        spec,
        ncs,
        opts,
        quiet,
        dir,
        files: Vec::new(),
        trace_sends: (0, 0),
    };
    cx.write("spec.toml", spec.text.as_bytes())?;

    // 1. DP over θ: optimal, VoIP, AoI, age-optimal.
    let bar = progress_bar(ex.thetas.len() as u64, quiet, "DP sweep");
    let dps = crate::par_map_ordered(&ex.thetas, &bar, |&theta| theta_dp(&cx, theta))?;
    let periods: Vec<usize> = (1..=ex
        .max_period
        .max(ex.periods.iter().cloned().max().unwrap_or(1)))
        .collect();
    let periodic_dp: Vec<DpPoint> = periods
        .iter()
        .map(|&p| {
            point(
                &cx.compare(0.0, &[PolicyId::periodic(p)])?,
                PolicyId::periodic(p),
            )
        })
        .collect::<Result<_, _>>()?;

    // 2. Monte Carlo of every policy on the same draws.
    let mut points = Vec::new();
    let mut checks = Vec::new();
    let needs_mc = spec.has(Output::MseRate) || spec.has(Output::CostRate) || spec.has(Output::Gap);
    if needs_mc {
        let bar = progress_bar(1, quiet, "Monte Carlo");
        bar.set_message(format!("{} trials", ex.trials));
        let pers: Vec<Periodic> = ex
            .periods
            .iter()
            .map(|&p| Periodic::new(p, 0))
            .collect::<Result<_, _>>()?;
        let mut entries = Vec::new();
        for d in &dps {
            for id in [PolicyId::Optimal, PolicyId::Voip, PolicyId::Aoi] {
                entries.push(Entry {
                    policy: rule(&d.cmp, id)?,
                    theta: d.theta,
                });
            }
        }
        for p in &pers {
            entries.push(Entry {
                policy: p,
                theta: 0.0,
            });
        }
        let res = cx.mc(&entries, None)?;
        bar.finish_and_clear();
        // Optimal − VoIP and optimal − AoI per θ, paired over the shared
        // draws (entries 3i, 3i + 1, 3i + 2).
        let pairs: Vec<(f64, &str, Estimate)> = dps
            .iter()
            .enumerate()
            .flat_map(|(i, d)| {
                [(1, "voip"), (2, "aoi")]
                    .map(|(j, name)| (d.theta, name, res.paired_difference(3 * i, 3 * i + j)))
            })
            .collect();
        let mut it = res.reports.iter();
        for d in &dps {
            for (name, dpp) in [("optimal", d.opt), ("voip", d.voip), ("aoi", d.aoi)] {
                let r = it
                    .next()
                    .ok_or_else(|| CliError::internal("missing Monte Carlo report"))?;
                points.push(Point {
                    policy: name.into(),
                    parameter: d.theta,
                    dp: dpp,
                    mc: Some(r.into()),
                });
            }
            points.push(Point {
                policy: "age_optimal".into(),
                parameter: d.theta,
                dp: d.age,
                mc: None,
            });
        }
        for &p in &ex.periods {
            let r = it
                .next()
                .ok_or_else(|| CliError::internal("missing Monte Carlo report"))?;
            points.push(Point {
                policy: "periodic".into(),
                parameter: p as f64,
                dp: periodic_dp[p - 1],
                mc: Some(r.into()),
            });
        }
        checks.extend(optimality_checks(&points, &pairs));
        checks.push(agreement_check(&points));
    }
    // Everything is computed (the checks need the optimum beside every
    // other policy); the spec's `policies` choose what is shown.
    points.retain(|p| spec.wants(&p.policy));
    if spec.has(Output::Trace) {
        trace_figures(&mut cx, &dps)?;
    }
    if spec.has(Output::MseRate) {
        tradeoff_figure(&mut cx, &points, false)?;
    }
    if spec.has(Output::CostRate) {
        tradeoff_figure(&mut cx, &points, true)?;
    }
    if spec.has(Output::Gap) {
        gap_figure(&mut cx, &dps)?;
    }
    let mut equal_rate = Vec::new();
    if spec.has(Output::EqualRate) {
        equal_rate = equal_rate_table(&mut cx, &periods, &periodic_dp)?;
        checks.extend(equal_rate_checks(&equal_rate));
        equal_rate.retain(|r| spec.wants(&r.policy));
    }
    let mut delay = Vec::new();
    if spec.has(Output::Delay) {
        delay = delay_sweep(&mut cx)?;
    }
    let summary = Summary {
        experiment: ex.name.clone(),
        seed: ex.seed,
        trials: ex.trials,
        grid: ex.grid,
        version: env!("CARGO_PKG_VERSION").to_string(),
        thetas: ex.thetas.clone(),
        points,
        equal_rate,
        delay,
        checks,
        files: Vec::new(),
    };
    let report = report_md(&cx, &summary);
    cx.write("REPORT.md", report.as_bytes())?;
    let mut summary = summary;
    cx.files.push("summary.json".into());
    summary.files = cx.files.clone();
    crate::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

fn theta_dp(cx: &Ctx, theta: f64) -> Result<ThetaDp, CliError> {
    let cmp = cx.compare(theta, &PolicyId::STATE_AND_AGE)?;
    Ok(ThetaDp {
        theta,
        opt: point(&cmp, PolicyId::Optimal)?,
        voip: point(&cmp, PolicyId::Voip)?,
        aoi: point(&cmp, PolicyId::Aoi)?,
        age: point(&cmp, PolicyId::AgeOptimal)?,
        cmp,
    })
}

/// At every θ the optimum is below VoIP, AoI and age-optimal (DP, to the
/// grid's resolution) and below VoIP and AoI in Monte Carlo (within the
/// family-wise bound on the standard error of the paired difference:
/// `pairs` holds (θ, other policy, optimal − other over the same draws)).
fn optimality_checks(points: &[Point], pairs: &[(f64, &str, Estimate)]) -> Vec<Check> {
    let mut dp_fail = Vec::new();
    let mut mc_z: Vec<(f64, String)> = Vec::new();
    let mut ties = 0;
    let mut n = 0;
    for o in points.iter().filter(|p| p.policy == "optimal") {
        for q in points.iter().filter(|q| {
            q.parameter == o.parameter
                && ["voip", "aoi", "age_optimal"].contains(&q.policy.as_str())
        }) {
            n += 1;
            if o.dp.total_cost > q.dp.total_cost * (1.0 + 1e-4) {
                dp_fail.push(label(&q.policy, q.parameter));
            }
            if let Some((_, _, d)) = pairs
                .iter()
                .find(|(t, name, _)| *t == q.parameter && *name == q.policy)
            {
                // Identical decisions on every draw give a difference of
                // exactly 0 with SE 0: no evidence either way, counted
                // apart.
                if d.mean == 0.0 && d.se == 0.0 {
                    ties += 1;
                } else {
                    mc_z.push((d.mean / d.se, label(&q.policy, q.parameter)));
                }
            }
        }
    }
    let zc = family_z(mc_z.len() + ties, false);
    let worst_z = mc_z.iter().map(|z| z.0).fold(f64::NEG_INFINITY, f64::max);
    let mc_fail: Vec<String> = mc_z
        .iter()
        .filter(|z| z.0 > zc)
        .map(|z| z.1.clone())
        .collect();
    vec![
        Check {
            what: "DP: optimal total cost ≤ VoIP, AoI and age-optimal at every θ (relative tolerance 1e-4)".into(),
            passed: dp_fail.is_empty(),
            detail: if dp_fail.is_empty() {
                format!("{n} comparisons")
            } else {
                format!("fails against {}", dp_fail.join(", "))
            },
        },
        Check {
            what: "Monte Carlo: optimal total cost ≤ VoIP and AoI at every θ, within Monte Carlo error (standard error of the paired difference over the shared draws; one-sided family-wise 1 % Bonferroni bound)".into(),
            passed: mc_fail.is_empty(),
            detail: if mc_fail.is_empty() {
                format!(
                    "{} comparisons ({ties} with the same cost on every draw), bound {zc:.2}, largest (optimal − other)/SE(paired) of the others = {}",
                    mc_z.len() + ties,
                    if mc_z.is_empty() { "-".to_string() } else { format!("{worst_z:.2}") }
                )
            } else {
                format!("fails against {}", mc_fail.join(", "))
            },
        },
    ]
}

/// The z beyond which one of `n` comparisons fails, for a family-wise
/// false-alarm probability of 1 % (Bonferroni; two-sided or one-sided).
fn family_z(n: usize, two_sided: bool) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    let alpha = 0.01 / n.max(1) as f64 / if two_sided { 2.0 } else { 1.0 };
    Normal::new(0.0, 1.0).map_or(3.0, |d| d.inverse_cdf(1.0 - alpha))
}

/// The DP predictions of rate, mse and total cost agree with the Monte
/// Carlo means (schedule-only policies have a deterministic rate: its SE
/// is rounding, so their rates must agree to rounding), each within the
/// family-wise 1 % bound of all comparisons made.
fn agreement_check(points: &[Point]) -> Check {
    let mut n = 0;
    let mut worst = (0.0f64, String::new());
    for p in points {
        let Some(m) = &p.mc else { continue };
        for (what, dpv, e) in [
            ("rate", p.dp.rate, m.rate),
            ("mse", p.dp.mse, m.mse),
            ("total cost", p.dp.total_cost, m.total_cost),
        ] {
            n += 1;
            // A rounding-level floor on the SE: a deterministic rate has
            // an SE of ~1e-18 from summation alone.
            let se = e.se.max(1e-9 * dpv.abs().max(1e-12));
            let z = (dpv - e.mean).abs() / se;
            if z > worst.0 {
                worst = (z, format!("{what} of {}", label(&p.policy, p.parameter)));
            }
        }
    }
    let zc = family_z(n, true);
    Check {
        what: "DP predictions agree with Monte Carlo (rate, mse, total cost of every simulated point; |DP − MC|/SE below the family-wise 1 % Bonferroni bound)".into(),
        passed: worst.0 <= zc,
        detail: format!("{n} comparisons, bound {zc:.2}, largest |DP − MC|/SE = {:.2} ({})", worst.0, worst.1),
    }
}

fn equal_rate_checks(rows: &[EqualRateRow]) -> Vec<Check> {
    let mut fails = Vec::new();
    let mut n = 0;
    for v in rows.iter().filter(|r| r.policy == "voip") {
        if let Some(p) = rows
            .iter()
            .find(|r| r.policy == "periodic" && r.target_rate == v.target_rate)
        {
            n += 1;
            if v.dp.mse >= p.dp.mse {
                fails.push(format!("rate {}", v.target_rate));
            }
        }
    }
    vec![Check {
        what: "Equal rate: VoIP's mse is below periodic's at every target rate (DP)".into(),
        passed: fails.is_empty() && n > 0,
        detail: if fails.is_empty() {
            format!("{n} rates")
        } else {
            format!("fails at {}", fails.join(", "))
        },
    }]
}

fn trace_figures(cx: &mut Ctx, dps: &[ThetaDp]) -> Result<(), CliError> {
    let ex = &cx.spec.experiment;
    let theta = cx.spec.trace_theta();
    let ids = [PolicyId::Voip, PolicyId::Optimal];
    let own;
    let cmp = match dps.iter().find(|d| d.theta == theta) {
        Some(d) => &d.cmp,
        None => {
            own = cx.compare(theta, &ids)?;
            &own
        }
    };
    let entries = ids
        .iter()
        .map(|&id| -> Result<Entry, CliError> {
            Ok(Entry {
                policy: rule(cmp, id)?,
                theta,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let res = cx.mc(&entries, Some(ex.trace_trial))?;
    let (tv, to): (&Trace, &Trace) = (&res.traces[0], &res.traces[1]);
    // Fig. 3: VoIP and exact VoI with their sends.
    let mut csv = Csv::new(&[
        "k",
        "voip_value",
        "voip_send",
        "optimal_value",
        "optimal_send",
    ]);
    let stages = cx.ncs.system.stages();
    for k in 0..stages {
        csv.push(vec![
            k.to_string(),
            num(tv.value[k]),
            (tv.delta[k] as u8).to_string(),
            num(to.value[k]),
            (to.delta[k] as u8).to_string(),
        ]);
    }
    cx.write("fig3_voi_trace.csv", csv.text().as_bytes())?;
    let line =
        |t: &Trace| -> Vec<(f64, f64)> { (0..stages).map(|k| (k as f64, t.value[k])).collect() };
    let events = |t: &Trace| -> Vec<(f64, f64)> {
        (0..stages)
            .filter(|&k| t.delta[k])
            .map(|k| (k as f64, t.value[k]))
            .collect()
    };
    let sends = |t: &Trace| (0..stages).filter(|&k| t.delta[k]).count();
    cx.trace_sends = (sends(tv), sends(to));
    let zero = || {
        Series::new(
            "zero",
            Mark::Dashed,
            7,
            vec![(0.0, 0.0), ((stages - 1) as f64, 0.0)],
        )
    };
    let mut panels = [
        Panel::new(
            format!(
                "VoI proxy (ρ = 0), θ = {theta}, trial {}: {} sends",
                ex.trace_trial,
                sends(tv)
            ),
            "step k",
            "VoIP_k = η'Mη − θ",
            vec![
                Series::new("VoIP_k", Mark::Step, C_VOIP, line(tv)),
                Series::new("send (VoIP_k > 0)", Mark::Events, C_VOIP, events(tv)),
                zero(),
            ],
        ),
        Panel::new(
            format!(
                "Exact VoI (optimal policy), same trial and noise: {} sends",
                sends(to)
            ),
            "step k",
            "VoI_k = η'Mη + ρ_k − θ",
            vec![
                Series::new("VoI_k", Mark::Step, C_OPT, line(to)),
                Series::new("send (VoI_k > 0)", Mark::Events, C_OPT, events(to)),
                zero(),
            ],
        ),
    ];
    for p in &mut panels {
        p.y_from_zero = true;
        p.headroom = 0.35;
    }
    cx.figure("fig3_voi_trace", &panels, 1000, 360)?;
    // Fig. 4: states, controller estimates and controls under VoIP.
    let n = tv.x[0].len();
    let m = tv.u[0].len();
    let t_end = cx.ncs.system.horizon;
    let mut header: Vec<String> = vec!["k".into()];
    header.extend((1..=n).map(|i| format!("x{i}")));
    header.extend((1..=n).map(|i| format!("xhat{i}")));
    header.extend((1..=m).map(|i| format!("u{i}")));
    let mut csv = Csv::new(&header);
    for k in 0..=t_end {
        let mut r = vec![k.to_string()];
        r.extend(tv.x[k].iter().map(|&v| num(v)));
        r.extend(tv.xhat[k].iter().map(|&v| num(v)));
        r.extend(tv.u[k].iter().map(|&v| num(v)));
        csv.push(r);
    }
    cx.write("fig4_states.csv", csv.text().as_bytes())?;
    let ks = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        (0..=t_end).map(|k| (k as f64, f(k))).collect()
    };
    let mut panels = Vec::new();
    for i in 0..n {
        let mut p = Panel::new(
            format!(
                "State x_{} and the controller's estimate (VoIP, θ = {theta})",
                i + 1
            ),
            "step k",
            format!("x_{}", i + 1),
            vec![
                Series::new(
                    format!("state x_{}", i + 1),
                    Mark::Line,
                    C_OPT,
                    ks(&|k| tv.x[k][i]),
                ),
                Series::new(
                    format!("controller's estimate of x_{}", i + 1),
                    Mark::Dashed,
                    C_VOIP,
                    ks(&|k| tv.xhat[k][i]),
                ),
            ],
        );
        p.headroom = 0.3;
        panels.push(p);
    }
    let mut p = Panel::new(
        "LQG controls (certainty equivalent, from the controller's estimate)",
        "step k",
        "u",
        (0..m)
            .map(|j| {
                Series::new(
                    format!("u_{}", j + 1),
                    Mark::Step,
                    C_AOI + j,
                    ks(&|k| tv.u[k][j]),
                )
            })
            .collect(),
    );
    p.headroom = 0.3;
    panels.push(p);
    cx.figure("fig4_states", &panels, 1000, 300)
}

fn tradeoff_figure(cx: &mut Ctx, points: &[Point], total: bool) -> Result<(), CliError> {
    let (stem, what) = if total {
        ("cost_rate", "total_cost")
    } else {
        ("fig5_mse_rate", "mse")
    };
    let pick_dp = |p: &Point| if total { p.dp.total_cost } else { p.dp.mse };
    let pick_mc = |m: &McPoint| if total { m.total_cost } else { m.mse };
    let mut csv = Csv::new(&[
        "policy",
        "parameter",
        "rate_mc",
        "rate_ci_low",
        "rate_ci_high",
        &format!("{what}_mc"),
        &format!("{what}_ci_low"),
        &format!("{what}_ci_high"),
        "rate_dp",
        &format!("{what}_dp"),
    ]);
    let mut policies = vec![
        ("optimal", C_OPT, "exact optimum"),
        ("voip", C_VOIP, "VoI proxy"),
        ("aoi", C_AOI, "AoI-based"),
    ];
    if !total {
        policies.push(("periodic", C_PER, "periodic"));
    }
    let mut series = Vec::new();
    for (name, color, legend) in policies {
        let mut ps: Vec<&Point> = points
            .iter()
            .filter(|p| p.policy == name && p.mc.is_some())
            .collect();
        ps.sort_by(|a, b| a.dp.rate.total_cmp(&b.dp.rate));
        let mut mc_pts = Vec::new();
        let (mut xe, mut ye) = (Vec::new(), Vec::new());
        for p in &ps {
            let Some(m) = &p.mc else { continue };
            let v = pick_mc(m);
            let mut row = vec![name.to_string(), num(p.parameter)];
            row.extend(est_cells(&m.rate));
            row.extend(est_cells(&v));
            row.push(num(p.dp.rate));
            row.push(num(pick_dp(p)));
            csv.push(row);
            mc_pts.push((m.rate.mean, v.mean));
            xe.push((m.rate.ci_low, m.rate.ci_high));
            ye.push((v.ci_low, v.ci_high));
        }
        let mut s = Series::new(
            format!("{legend}: Monte Carlo, 95 % CI"),
            Mark::Points,
            color,
            mc_pts,
        );
        s.x_err = Some(xe);
        s.y_err = Some(ye);
        series.push(s);
        series.push(Series::new(
            format!("{legend}: DP prediction"),
            Mark::Dashed,
            color,
            ps.iter().map(|p| (p.dp.rate, pick_dp(p))).collect(),
        ));
    }
    cx.write(&format!("{stem}.csv"), csv.text().as_bytes())?;
    let ex = &cx.spec.experiment;
    let title = if total {
        String::new()
    } else {
        format!(
            "Estimation error against transmission rate ({} trials per point)",
            ex.trials
        )
    };
    let y_label = if total {
        "total cost Ψ per step"
    } else {
        "mse per step (squared estimation error)"
    };
    let panel = Panel::new(title, "transmission rate (sends per step)", y_label, series);
    if !total {
        return cx.figure(stem, &[panel], 1000, 640);
    }
    // Ψ charges each point its own θ, so against rate the curves are not
    // a like-for-like comparison; against θ they are (the optimum is
    // lowest at every θ). Both panels, θ first.
    let mut by_theta = Vec::new();
    for (name, color, legend) in [
        ("optimal", C_OPT, "exact optimum"),
        ("voip", C_VOIP, "VoI proxy"),
        ("aoi", C_AOI, "AoI-based"),
    ] {
        let ps: Vec<&Point> = points
            .iter()
            .filter(|p| p.policy == name && p.mc.is_some())
            .collect();
        let mut s = Series::new(
            format!("{legend}: Monte Carlo, 95 % CI"),
            Mark::Points,
            color,
            ps.iter()
                .filter_map(|p| Some((p.parameter, p.mc?.total_cost.mean)))
                .collect(),
        );
        s.y_err = Some(
            ps.iter()
                .filter_map(|p| Some((p.mc?.total_cost.ci_low, p.mc?.total_cost.ci_high)))
                .collect(),
        );
        by_theta.push(s);
        by_theta.push(Series::new(
            format!("{legend}: DP"),
            Mark::Dashed,
            color,
            ps.iter().map(|p| (p.parameter, p.dp.total_cost)).collect(),
        ));
    }
    let mut top = Panel::new(
        "Total cost Ψ = lqg + θ·rate against θ: the objective every policy is charged",
        "transmission cost θ",
        "total cost Ψ per step",
        by_theta,
    );
    top.legend = Legend::LowerRight;
    let mut bottom = panel;
    bottom.title = format!(
        "The same points against their rate (each point at its own θ; {} trials)",
        ex.trials
    );
    cx.figure(stem, &[top, bottom], 1000, 520)
}

fn gap_figure(cx: &mut Ctx, dps: &[ThetaDp]) -> Result<(), CliError> {
    let mut csv = Csv::new(&[
        "theta",
        "optimal_total",
        "voip_total",
        "aoi_total",
        "age_optimal_total",
        "voip_gap_percent",
        "aoi_gap_percent",
        "age_optimal_gap_percent",
    ]);
    let gap = |x: f64, o: f64| 100.0 * (x - o) / o;
    let mut series = vec![
        Series::new("VoI proxy", Mark::Line, C_VOIP, vec![]),
        Series::new("AoI-based", Mark::Line, C_AOI, vec![]),
        Series::new("age-optimal", Mark::Line, C_AGE, vec![]),
    ];
    let shown = ["voip", "aoi", "age_optimal"].map(|p| cx.spec.wants(p));
    for d in dps {
        let o = d.opt.total_cost;
        let g = [
            gap(d.voip.total_cost, o),
            gap(d.aoi.total_cost, o),
            gap(d.age.total_cost, o),
        ];
        csv.push(vec![
            num(d.theta),
            num(o),
            num(d.voip.total_cost),
            num(d.aoi.total_cost),
            num(d.age.total_cost),
            num(g[0]),
            num(g[1]),
            num(g[2]),
        ]);
        for (s, v) in series.iter_mut().zip(g) {
            s.points.push((d.theta, v));
        }
    }
    let points: Vec<Series> = series
        .iter()
        .map(|s| Series::new("", Mark::Points, s.color, s.points.clone()))
        .collect();
    cx.write("gap.csv", csv.text().as_bytes())?;
    series.extend(points);
    // Lines and their markers, of the policies shown.
    let series: Vec<Series> = series
        .into_iter()
        .enumerate()
        .filter(|(i, _)| shown[i % 3])
        .map(|(_, s)| s)
        .collect();
    let mut panel = Panel::new(
        "Suboptimality gap (Ψ_policy − Ψ_opt)/Ψ_opt, exact (DP)",
        "transmission cost θ",
        "gap (%)",
        series,
    );
    panel.y_from_zero = true;
    panel.legend = Legend::UpperLeft;
    cx.figure("gap", &[panel], 1000, 560)
}

/// θ at which a threshold policy's DP rate meets `target`, by bisection
/// (the rate falls with θ); `None` for the closest θ found when the rate
/// jumps over the target (schedule-only policies have step rates).
fn match_rate(
    target: f64,
    tol: f64,
    rate_at: &dyn Fn(f64) -> Result<f64, CliError>,
) -> Result<(f64, bool), CliError> {
    let (mut lo, mut hi) = (0.0f64, 0.3f64);
    let r0 = rate_at(lo)?;
    if r0 < target - tol {
        return Ok((lo, false));
    }
    let mut rh = rate_at(hi)?;
    let mut grow = 0;
    while rh > target && grow < 40 {
        lo = hi;
        hi *= 2.0;
        rh = rate_at(hi)?;
        grow += 1;
    }
    let mut best = if (rh - target).abs() < (r0 - target).abs() {
        (hi, rh)
    } else {
        (0.0, r0)
    };
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        let r = rate_at(mid)?;
        if (r - target).abs() < (best.1 - target).abs() {
            best = (mid, r);
        }
        if (r - target).abs() <= tol {
            return Ok((mid, true));
        }
        if r > target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 * hi.max(1e-12) {
            break;
        }
    }
    Ok((best.0, (best.1 - target).abs() <= tol))
}

fn equal_rate_table(
    cx: &mut Ctx,
    periods: &[usize],
    periodic_dp: &[DpPoint],
) -> Result<Vec<EqualRateRow>, CliError> {
    let ex = cx.spec.experiment.clone();
    let bar = progress_bar(ex.equal_rates.len() as u64, cx.quiet, "equal rate");
    // θ for each (rate, policy), by bisection on the DP rate.
    let jobs: Vec<(f64, PolicyId)> = ex
        .equal_rates
        .iter()
        .flat_map(|&r| [PolicyId::Optimal, PolicyId::Voip, PolicyId::Aoi].map(|p| (r, p)))
        .collect();
    let cxr = &*cx;
    let found: Vec<(f64, bool, DpPoint, Comparison)> = jobs
        .par_iter()
        .map(|&(r, policy)| -> Result<_, CliError> {
            let eval = |theta: f64| cxr.compare(theta, &[policy]);
            let (theta, matched) =
                match_rate(
                    r,
                    ex.rate_tolerance,
                    &|t| Ok(point(&eval(t)?, policy)?.rate),
                )?;
            let cmp = eval(theta)?;
            if policy == PolicyId::Aoi {
                bar.inc(1);
            }
            Ok((theta, matched, point(&cmp, policy)?, cmp))
        })
        // In θ order, so the error reported does not depend on timing.
        .collect::<Vec<_>>()
        .into_iter()
        .collect::<Result<_, _>>()?;
    bar.finish_and_clear();
    // Monte Carlo at the matched θ, and of every period for the
    // interpolated periodic row.
    let pers: Vec<Periodic> = periods
        .iter()
        .map(|&p| Periodic::new(p, 0))
        .collect::<Result<_, _>>()?;
    let mut entries: Vec<Entry> = Vec::new();
    for (j, f) in jobs.iter().zip(&found) {
        entries.push(Entry {
            policy: rule(&f.3, j.1)?,
            theta: f.0,
        });
    }
    for p in &pers {
        entries.push(Entry {
            policy: p,
            theta: 0.0,
        });
    }
    let res = cx.mc(&entries, None)?;
    let mut rows = Vec::new();
    for (ri, &r) in ex.equal_rates.iter().enumerate() {
        let voip_theta = found[3 * ri + 1].0;
        for k in 0..3 {
            let i = 3 * ri + k;
            let (theta, matched, dpp, _) = &found[i];
            let (theta, matched, dpp) = (*theta, *matched, *dpp);
            rows.push(EqualRateRow {
                target_rate: r,
                policy: jobs[i].1.name().into(),
                parameter: theta,
                matched,
                dp: dpp,
                mc: (&res.reports[i]).into(),
                total_at_common_price: dpp.lqg_cost + voip_theta * dpp.rate,
            });
        }
        // Periodic: the two periods whose rates bracket r, interpolated
        // linearly in rate (a time-sharing of the two schedules).
        let base = jobs.len();
        let j = (0..periods.len() - 1)
            .find(|&j| periodic_dp[j].rate >= r && periodic_dp[j + 1].rate <= r);
        if let Some(j) = j {
            let (a, b) = (periodic_dp[j], periodic_dp[j + 1]);
            let w = (a.rate - r) / (a.rate - b.rate);
            let mix = |x: f64, y: f64| (1.0 - w) * x + w * y;
            let (ma, mb): (McPoint, McPoint) = (
                (&res.reports[base + j]).into(),
                (&res.reports[base + j + 1]).into(),
            );
            let mixe = |x: Estimate, y: Estimate| Estimate {
                mean: mix(x.mean, y.mean),
                se: ((1.0 - w).powi(2) * x.se.powi(2) + w.powi(2) * y.se.powi(2)).sqrt(),
                ci_low: mix(x.ci_low, y.ci_low),
                ci_high: mix(x.ci_high, y.ci_high),
            };
            let dpp = DpPoint {
                rate: mix(a.rate, b.rate),
                mse: mix(a.mse, b.mse),
                lqg_cost: mix(a.lqg_cost, b.lqg_cost),
                total_cost: mix(a.total_cost, b.total_cost),
            };
            rows.push(EqualRateRow {
                target_rate: r,
                policy: "periodic".into(),
                parameter: mix(periods[j] as f64, periods[j + 1] as f64),
                matched: (dpp.rate - r).abs() <= ex.rate_tolerance,
                dp: dpp,
                mc: McPoint {
                    rate: mixe(ma.rate, mb.rate),
                    mse: mixe(ma.mse, mb.mse),
                    lqg_cost: mixe(ma.lqg_cost, mb.lqg_cost),
                    total_cost: mixe(ma.total_cost, mb.total_cost),
                },
                total_at_common_price: dpp.lqg_cost + voip_theta * dpp.rate,
            });
        }
    }
    let mut csv = Csv::new(&[
        "target_rate",
        "policy",
        "parameter",
        "matched",
        "rate_dp",
        "rate_mc",
        "rate_mc_se",
        "mse_dp",
        "mse_mc",
        "mse_mc_se",
        "lqg_cost_dp",
        "lqg_cost_mc",
        "total_cost_own_theta_dp",
        "total_cost_common_price_dp",
    ]);
    for r in rows.iter().filter(|r| cx.spec.wants(&r.policy)) {
        csv.push(vec![
            num(r.target_rate),
            r.policy.clone(),
            num(r.parameter),
            (r.matched as u8).to_string(),
            num(r.dp.rate),
            num(r.mc.rate.mean),
            num(r.mc.rate.se),
            num(r.dp.mse),
            num(r.mc.mse.mean),
            num(r.mc.mse.se),
            num(r.dp.lqg_cost),
            num(r.mc.lqg_cost.mean),
            num(r.dp.total_cost),
            num(r.total_at_common_price),
        ]);
    }
    cx.write("equal_rate.csv", csv.text().as_bytes())?;
    Ok(rows)
}

fn delay_sweep(cx: &mut Ctx) -> Result<Vec<DelayRow>, CliError> {
    let ex = cx.spec.experiment.clone();
    let jobs: Vec<(usize, f64)> = ex
        .delays
        .iter()
        .flat_map(|&d| ex.delay_thetas.iter().map(move |&t| (d, t)))
        .collect();
    let bar = progress_bar(jobs.len() as u64, cx.quiet, "delay");
    let cxr = &*cx;
    let rows: Vec<Vec<DelayRow>> = jobs
        .par_iter()
        .map(|&(tau, theta)| -> Result<_, CliError> {
            let ncs = NcsProblem::new(&cxr.spec.system.with_delay(tau))?;
            let target = Target::Plant(&ncs);
            let ids = [PolicyId::Optimal, PolicyId::Voip, PolicyId::Aoi];
            let cmp = compare(&target, theta, &ids, &cxr.opts)?;
            let (bp, bpt) = best_period(&target, theta, ex.max_period)?
                .ok_or_else(|| CliError::internal("no period evaluated"))?;
            let m = |id| point(&cmp, id);
            bar.inc(1);
            let row = |policy: &str, parameter: f64, dp: DpPoint| DelayRow {
                tau,
                theta,
                policy: policy.into(),
                parameter,
                dp,
            };
            Ok(vec![
                row("optimal", theta, m(PolicyId::Optimal)?),
                row("voip", theta, m(PolicyId::Voip)?),
                row("aoi", theta, m(PolicyId::Aoi)?),
                row("periodic_best", bp as f64, bpt.into()),
            ])
        })
        .collect::<Result<_, _>>()?;
    bar.finish_and_clear();
    let rows: Vec<DelayRow> = rows
        .into_iter()
        .flatten()
        .filter(|r| cx.spec.wants(&r.policy))
        .collect();
    let mut csv = Csv::new(&[
        "tau",
        "theta",
        "policy",
        "parameter",
        "total_cost",
        "rate",
        "mse",
        "lqg_cost",
    ]);
    for r in &rows {
        csv.push(vec![
            r.tau.to_string(),
            num(r.theta),
            r.policy.clone(),
            num(r.parameter),
            num(r.dp.total_cost),
            num(r.dp.rate),
            num(r.dp.mse),
            num(r.dp.lqg_cost),
        ]);
    }
    cx.write("delay.csv", csv.text().as_bytes())?;
    let panels: Vec<Panel> = ex
        .delay_thetas
        .iter()
        .map(|&theta| {
            let line = |policy: &str| -> Vec<(f64, f64)> {
                rows.iter()
                    .filter(|r| r.theta == theta && r.policy == policy)
                    .map(|r| (r.tau as f64, r.dp.total_cost))
                    .collect()
            };
            let mut series = Vec::new();
            for (p, c, l) in [
                ("optimal", C_OPT, "exact optimum"),
                ("voip", C_VOIP, "VoI proxy"),
                ("aoi", C_AOI, "AoI-based"),
                ("periodic_best", C_PER, "periodic, best period"),
            ] {
                series.push(Series::new(l, Mark::Line, c, line(p)));
                series.push(Series::new("", Mark::Points, c, line(p)));
            }
            let mut p = Panel::new(
                format!("Total cost against delay, θ = {theta} (exact, DP)"),
                "delay τ (steps)",
                "total cost Ψ per step",
                series,
            );
            p.legend = Legend::UpperLeft;
            p
        })
        .collect();
    cx.figure("delay", &panels, 1000, 420)?;
    Ok(rows)
}

/// REPORT.md: the numbers as tables, the checks, and two sentences per
/// figure built from the computed numbers.
fn report_md(cx: &Ctx, s: &Summary) -> String {
    let ex = &cx.spec.experiment;
    let mut r = String::new();
    let _ = writeln!(r, "# `reproduce`: {}\n", ex.name);
    if let Some(d) = &ex.description {
        let _ = writeln!(r, "{d}\n");
    }
    let _ = writeln!(
        r,
        "Toolkit version {}, seed {}, {} Monte Carlo trials per point (common random numbers), DP grid {} nodes per axis, horizon T = {}, delay τ = {}. The spec is `spec.toml` beside this file; every number below is in `summary.json` and the CSVs.\n",
        s.version, s.seed, s.trials, s.grid, cx.ncs.system.horizon, cx.ncs.system.delay
    );
    let _ = writeln!(r, "## Checks\n");
    for c in &s.checks {
        let _ = writeln!(
            r,
            "- {} **{}** — {}: {}",
            if c.passed { "✔" } else { "✘" },
            if c.passed { "passed" } else { "FAILED" },
            c.what,
            c.detail
        );
    }
    let get = |policy: &str, theta: f64| {
        s.points
            .iter()
            .find(|p| p.policy == policy && p.parameter == theta)
    };
    if !s.points.is_empty() {
        let _ = writeln!(
            r,
            "\n## Policies against θ (DP exact; Monte Carlo mean ± 95 % CI half-width)\n"
        );
        let _ = writeln!(
            r,
            "| θ | policy | rate (DP) | rate (MC) | mse (DP) | mse (MC) | Ψ (DP) | Ψ (MC) |"
        );
        let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
        for p in &s.points {
            let mc = |e: Option<Estimate>| {
                e.map_or("—".to_string(), |e| {
                    format!("{:.5} ± {:.5}", e.mean, 0.5 * (e.ci_high - e.ci_low))
                })
            };
            let _ = writeln!(
                r,
                "| {} | {} | {:.4} | {} | {:.5} | {} | {:.5} | {} |",
                if p.policy == "periodic" {
                    format!("p = {}", p.parameter)
                } else {
                    format!("{}", p.parameter)
                },
                p.policy,
                p.dp.rate,
                mc(p.mc.map(|m| m.rate)),
                p.dp.mse,
                mc(p.mc.map(|m| m.mse)),
                p.dp.total_cost,
                mc(p.mc.map(|m| m.total_cost)),
            );
        }
    }
    let _ = writeln!(r, "\n## Figures\n");
    let th = cx.spec.trace_theta();
    if cx.spec.has(Output::Trace) {
        let _ = writeln!(r, "**fig3_voi_trace** (`.png`, `.svg`, `.csv`): the VoI proxy η'Mη − θ of trial {} at θ = {th} with its sends, and, on the same noise, the exact VoI η'Mη + ρ_k − θ of the optimal policy with its sends. Each sends exactly when its value is positive; the exact VoI adds ρ_k ≥ 0 (what the information is still worth later), which in this trial turns {} proxy sends into {} optimal ones.\n", ex.trace_trial, cx.trace_sends.0, cx.trace_sends.1);
        let _ = writeln!(r, "**fig4_states**: the states x_i, the controller's estimates x̂_i and the LQG controls of the same trial under the proxy. The estimate jumps to the truth τ = {} steps after each send and drifts open loop in between.\n", cx.ncs.system.delay);
    }
    if let (Some(o), Some(v)) = (get("optimal", th), get("voip", th)) {
        if cx.spec.has(Output::MseRate) {
            let _ = writeln!(r, "**fig5_mse_rate**: mse against transmission rate for the proxy, AoI-based, periodic and exact optimal policies, Monte Carlo points with 95 % CIs on both axes and DP predictions as dashed lines. At θ = {th} the optimum sends at rate {:.4} with mse {:.5} and the proxy at rate {:.4} with mse {:.5} (DP).\n", o.dp.rate, o.dp.mse, v.dp.rate, v.dp.mse);
        }
        if cx.spec.has(Output::CostRate) {
            let agree = s
                .checks
                .iter()
                .find(|c| c.what.starts_with("DP predictions within"));
            let _ = writeln!(r, "**cost_rate**: the total cost Ψ = lqg + θ·rate that the policies are charged, against θ (top; the optimum is lowest at every θ) and against the rate each point achieves (bottom; periodic has no θ and is left out). At θ = {th}, Ψ is {:.5} for the optimum and {:.5} for the proxy (DP); {}.\n", o.dp.total_cost, v.dp.total_cost, agree.map_or("no Monte Carlo comparison was made".to_string(), |c| format!("DP and Monte Carlo agree: {} ({})", if c.passed { "yes" } else { "NO" }, c.detail)));
        }
        if cx.spec.has(Output::Gap) {
            let gaps: Vec<(f64, f64)> = s
                .thetas
                .iter()
                .filter_map(|&t| {
                    Some((
                        t,
                        100.0
                            * (get("voip", t)?.dp.total_cost / get("optimal", t)?.dp.total_cost
                                - 1.0),
                    ))
                })
                .collect();
            let worst = gaps
                .iter()
                .cloned()
                .fold(
                    (f64::NAN, f64::NEG_INFINITY),
                    |a, b| if b.1 > a.1 { b } else { a },
                );
            let above = s.thetas.iter().filter(|&&t| {
                let g = |p: &str| get(p, t).map(|q| q.dp.total_cost);
                matches!((g("voip"), g("aoi"), g("age_optimal")), (Some(v), Some(a), Some(ag)) if a >= v && ag >= v)
            }).count();
            let _ = writeln!(r, "**gap**: the exact suboptimality (Ψ_policy − Ψ_opt)/Ψ_opt of the proxy, AoI-based and age-optimal policies against θ. The proxy's gap is largest at θ = {} ({:.2} %); the schedule-only policies, which cannot react to the error itself, cost at least as much as the proxy at {above} of the {} θ values.\n", worst.0, worst.1, s.thetas.len());
        }
    }
    if !s.equal_rate.is_empty() {
        let _ = writeln!(r, "## Equal-rate comparison (`equal_rate.csv`)\n");
        let _ = writeln!(r, "θ found by bisection so that the DP rate meets each target within {}; periodic interpolated linearly between the two bracketing periods. Ψ at a common price charges every policy of a row the proxy's θ.\n", ex.rate_tolerance);
        let _ = writeln!(r, "| target rate | policy | parameter | matched | rate DP | rate MC | mse DP | mse MC | lqg DP | Ψ common price |");
        let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|");
        for e in &s.equal_rate {
            let _ = writeln!(
                r,
                "| {} | {} | {:.5} | {} | {:.4} | {:.4} ± {:.4} | {:.5} | {:.5} ± {:.5} | {:.5} | {:.5} |",
                e.target_rate, e.policy, e.parameter, if e.matched { "yes" } else { "no (rate steps)" }, e.dp.rate, e.mc.rate.mean, 1.96 * e.mc.rate.se, e.dp.mse, e.mc.mse.mean, 1.96 * e.mc.mse.se, e.dp.lqg_cost, e.total_at_common_price
            );
        }
        let _ = writeln!(r);
    }
    if !s.delay.is_empty() {
        let _ = writeln!(r, "## Delay sweep (`delay.csv`, `delay.png`)\n");
        let _ = writeln!(
            r,
            "| τ | θ | optimal Ψ | VoIP Ψ | AoI Ψ | periodic (best p) Ψ | VoIP gap |"
        );
        let _ = writeln!(r, "|---|---|---|---|---|---|---|");
        for &theta in &ex.delay_thetas {
            for &tau in &ex.delays {
                let f = |p: &str| {
                    s.delay
                        .iter()
                        .find(|d| d.tau == tau && d.theta == theta && d.policy == p)
                };
                if let (Some(o), Some(v), Some(a), Some(pb)) =
                    (f("optimal"), f("voip"), f("aoi"), f("periodic_best"))
                {
                    let _ = writeln!(
                        r,
                        "| {tau} | {theta} | {:.5} | {:.5} | {:.5} | {:.5} (p = {}) | {:.2} % |",
                        o.dp.total_cost,
                        v.dp.total_cost,
                        a.dp.total_cost,
                        pb.dp.total_cost,
                        pb.parameter,
                        100.0 * (v.dp.total_cost / o.dp.total_cost - 1.0)
                    );
                }
            }
        }
        let first = |theta: f64, tau: usize| {
            s.delay
                .iter()
                .find(|d| d.tau == tau && d.theta == theta && d.policy == "optimal")
                .map(|d| d.dp.total_cost)
        };
        if let (Some(&t0), Some(&t1), Some(&th)) =
            (ex.delays.first(), ex.delays.last(), ex.delay_thetas.last())
        {
            if let (Some(c0), Some(c1)) = (first(th, t0), first(th, t1)) {
                let _ = writeln!(r, "\n**delay**: total cost of every policy against τ at each θ of the sweep. At θ = {th} the optimal cost grows from {c0:.5} (τ = {t0}) to {c1:.5} (τ = {t1}), a factor {:.2}: the open-loop error over τ steps, weighted by (A^τ)'Γ A^τ, enters both the stage weight of the triggering problem and the unavoidable mse constant, which is the delay dependence the paper calls directly derivable.\n", c1 / c0);
            }
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(policy: &str, theta: f64, total: f64) -> Point {
        Point {
            policy: policy.into(),
            parameter: theta,
            dp: DpPoint {
                rate: 0.1,
                mse: 0.01,
                lqg_cost: total,
                total_cost: total,
            },
            mc: None,
        }
    }

    fn estimate(mean: f64, se: f64) -> Estimate {
        Estimate {
            mean,
            se,
            ci_low: mean - 2.0 * se,
            ci_high: mean + 2.0 * se,
        }
    }

    /// The Monte Carlo optimality check judges the paired difference: an
    /// optimum 5 paired SEs above VoIP fails, even where the separate SEs
    /// of the two runs would have hidden it; a tie is no evidence.
    #[test]
    fn the_paired_optimality_check_can_fail() {
        let points = [point("optimal", 0.3, 0.1), point("voip", 0.3, 0.2)];
        let mc = |pairs: &[(f64, &str, Estimate)]| optimality_checks(&points, pairs)[1].clone();
        let bad = mc(&[(0.3, "voip", estimate(0.005, 0.001))]);
        assert!(!bad.passed, "{}", bad.detail);
        assert!(bad.detail.contains("voip θ = 0.3"), "{}", bad.detail);
        let good = mc(&[(0.3, "voip", estimate(-0.005, 0.001))]);
        assert!(good.passed, "{}", good.detail);
        let tie = mc(&[(0.3, "voip", estimate(0.0, 0.0))]);
        assert!(
            tie.passed && tie.detail.contains("1 with the same cost"),
            "{}",
            tie.detail
        );
        // And the DP check fails when the optimum's DP cost is the larger.
        let worse = [point("optimal", 0.3, 0.3), point("voip", 0.3, 0.2)];
        assert!(!optimality_checks(&worse, &[])[0].passed);
    }
}
