//! The delay sweep: optimal, VoIP, AoI and the best periodic schedule
//! for τ = 0 … 6.

use super::context::Ctx;
use super::results::*;
use crate::plot::{Legend, Mark, Panel, Series};
use crate::table::Csv;
use crate::{progress_bar, CliError};
use rayon::prelude::*;
use serde::Serialize;
use voi::NcsProblem;
use voi_solvers::{best_period, compare, PolicyId, Target};

pub(crate) fn delay_sweep(cx: &mut Ctx) -> Result<Vec<DelayRow>, CliError> {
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
    let csv: Vec<DelayCsv> = rows
        .iter()
        .map(|r| DelayCsv {
            tau: r.tau,
            theta: r.theta,
            policy: &r.policy,
            parameter: r.parameter,
            total_cost: r.dp.total_cost,
            rate: r.dp.rate,
            mse: r.dp.mse,
            lqg_cost: r.dp.lqg_cost,
        })
        .collect();
    cx.write("delay.csv", Csv::of(&csv).text().as_bytes())?;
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

/// A line of delay.csv: a rule's exact (DP) figures at delay τ and θ.
#[derive(Serialize, Default)]
struct DelayCsv<'a> {
    tau: usize,
    theta: f64,
    policy: &'a str,
    parameter: f64,
    total_cost: f64,
    rate: f64,
    mse: f64,
    lqg_cost: f64,
}
