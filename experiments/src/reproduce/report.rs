//! REPORT.md: the tables, the checks and sentences built from the numbers.

use super::context::Ctx;
use super::results::*;
use crate::spec::Output;
use std::fmt::Write as _;
use voi::montecarlo::Estimate;

/// REPORT.md: the numbers as tables, the checks, and two sentences per
/// figure built from the computed numbers.
pub(crate) fn report_md(cx: &Ctx, s: &Summary) -> String {
    let ex = &cx.spec.experiment;
    let mut r = String::new();
    let _ = writeln!(r, "# `reproduce`: {}\n", ex.name);
    if let Some(d) = &ex.description {
        let _ = writeln!(r, "{d}\n");
    }
    let _ = writeln!(
        r,
        "Toolkit version {}, seed {}, {} Monte Carlo trials per point (common random numbers), DP grid {} nodes per axis, horizon T = {}, delay τ = {}. The spec is `spec.toml` beside this file; every number below is in `summary.json` and the CSVs.\n",
        s.version, s.seed, s.trials, s.grid, cx.ncs.system.horizon(), cx.ncs.system.delay()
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
        let _ = writeln!(r, "**fig4_states**: the states x_i, the controller's estimates x̂_i and the LQG controls of the same trial under the proxy. The estimate jumps to the truth τ = {} steps after each send and drifts open loop in between.\n", cx.ncs.system.delay());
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
