//! The equal-rate comparison: θ found by bisection so that each policy
//! meets a target rate, checked by Monte Carlo, periodic interpolated.

use super::context::Ctx;
use super::results::*;
use crate::table::Csv;
use crate::{progress_bar, CliError};
use rayon::prelude::*;
use serde::Serialize;
use voi::montecarlo::{Entry, Estimate};
use voi::policy::Periodic;
use voi_solvers::{Comparison, PolicyId};

/// θ at which a threshold policy's DP rate meets `target`, by bisection
/// (the rate falls with θ); `None` for the closest θ found when the rate
/// jumps over the target (schedule-only policies have step rates).
pub(crate) fn match_rate(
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

pub(crate) fn equal_rate_table(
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
    let csv: Vec<EqualRateCsv> = rows
        .iter()
        .filter(|r| cx.spec.wants(&r.policy))
        .map(|r| EqualRateCsv {
            target_rate: r.target_rate,
            policy: &r.policy,
            parameter: r.parameter,
            matched: r.matched,
            rate_dp: r.dp.rate,
            rate_mc: r.mc.rate.mean,
            rate_mc_se: r.mc.rate.se,
            mse_dp: r.dp.mse,
            mse_mc: r.mc.mse.mean,
            mse_mc_se: r.mc.mse.se,
            lqg_cost_dp: r.dp.lqg_cost,
            lqg_cost_mc: r.mc.lqg_cost.mean,
            total_cost_own_theta_dp: r.dp.total_cost,
            total_cost_common_price_dp: r.total_at_common_price,
        })
        .collect();
    cx.write("equal_rate.csv", Csv::of(&csv).text().as_bytes())?;
    Ok(rows)
}

/// A line of equal_rate.csv: a rule at a target rate, its DP prediction
/// and Monte Carlo estimate (± se).
#[derive(Serialize, Default)]
struct EqualRateCsv<'a> {
    target_rate: f64,
    policy: &'a str,
    parameter: f64,
    matched: bool,
    rate_dp: f64,
    rate_mc: f64,
    rate_mc_se: f64,
    mse_dp: f64,
    mse_mc: f64,
    mse_mc_se: f64,
    lqg_cost_dp: f64,
    lqg_cost_mc: f64,
    total_cost_own_theta_dp: f64,
    total_cost_common_price_dp: f64,
}
