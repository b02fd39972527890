//! The `reproduce` experiment: the paper's figures from a spec, the exact
//! optimum beside them, and the comparisons the paper does not make
//! (total cost, gaps, equal rates, delay). Every number written is
//! computed here, from the DP (exact on the grid) or from Monte Carlo
//! (with 95 % confidence intervals, common random numbers).
//!
//! The parts: [`results`] (what is computed and written), `context` (the
//! running experiment), `checks`, `figures`, `equal_rate`, `delay`,
//! `report`; [`run`] puts them together.

mod checks;
mod context;
mod delay;
mod equal_rate;
mod figures;
mod report;
pub mod results;

pub use results::{Check, DelayRow, DpPoint, EqualRateRow, McPoint, Point, Summary};

use crate::spec::{Output, Spec};
use crate::{progress_bar, CliError};
use checks::{agreement_check, equal_rate_checks, optimality_checks};
use context::Ctx;
use delay::delay_sweep;
use equal_rate::equal_rate_table;
use figures::{gap_figure, trace_figures, tradeoff_figure};
use report::report_md;
use results::{point, rule, ThetaDp};
use std::path::Path;
use voi::montecarlo::{Entry, Estimate};
use voi::policy::Periodic;
use voi::NcsProblem;
use voi_solvers::dp::{self, SolveParams};
use voi_solvers::PolicyId;

/// Runs the spec into `dir` (a fresh folder) and returns the summary.
pub fn run(spec: &Spec, dir: &Path, quiet: bool) -> Result<Summary, CliError> {
    let ex = &spec.experiment;
    let ncs = NcsProblem::new(&spec.system)?;
    let opts = SolveParams {
        grid: ex.grid,
        cancel: Some(crate::interrupt_flag()),
        ..SolveParams::default()
    }
    .check()?;
    // Refuse bad grids and boxes before any long work.
    dp::prepare(&ncs.trigger, ex.thetas[0], &opts)?;
    let mut cx = Ctx {
        spec,
        ncs,
        opts,
        quiet,
        out: crate::outputs::Outputs::new(dir),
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
    cx.out.add("summary.json");
    summary.files = cx.out.files().to_vec();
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
