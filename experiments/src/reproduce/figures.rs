//! The figures of the θ sweep: Figs. 3–5 of the paper, total cost and
//! the suboptimality gaps.

use super::context::Ctx;
use super::results::*;
use crate::plot::{Legend, Mark, Panel, Series};
use crate::table::Csv;
use crate::CliError;
use serde::Serialize;
use voi::montecarlo::{Entry, Trace};
use voi_solvers::PolicyId;

pub(crate) fn trace_figures(cx: &mut Ctx, dps: &[ThetaDp]) -> Result<(), CliError> {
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
    let stages = cx.ncs.system.stages();
    let csv: Vec<TraceCsv> = (0..stages)
        .map(|k| TraceCsv {
            k,
            voip_value: tv.value[k],
            voip_send: tv.delta[k],
            optimal_value: to.value[k],
            optimal_send: to.delta[k],
        })
        .collect();
    cx.write("fig3_voi_trace.csv", Csv::of(&csv).text().as_bytes())?;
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
    let t_end = cx.ncs.system.horizon();
    let csv: Vec<StatesCsv> = (0..=t_end)
        .map(|k| StatesCsv {
            k,
            x: &tv.x[k],
            xhat: &tv.xhat[k],
            u: &tv.u[k],
        })
        .collect();
    cx.write("fig4_states.csv", Csv::of(&csv).text().as_bytes())?;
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

pub(crate) fn tradeoff_figure(cx: &mut Ctx, points: &[Point], total: bool) -> Result<(), CliError> {
    let (stem, what) = if total {
        ("cost_rate", "total_cost")
    } else {
        ("fig5_mse_rate", "mse")
    };
    let pick_dp = |p: &Point| if total { p.dp.total_cost } else { p.dp.mse };
    let pick_mc = |m: &McPoint| if total { m.total_cost } else { m.mse };
    let mut csv = Vec::new();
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
            csv.push(TradeoffCsv {
                policy: name,
                parameter: p.parameter,
                rate_mc: m.rate.mean,
                rate_ci_low: m.rate.ci_low,
                rate_ci_high: m.rate.ci_high,
                value_mc: v.mean,
                value_ci_low: v.ci_low,
                value_ci_high: v.ci_high,
                rate_dp: p.dp.rate,
                value_dp: pick_dp(p),
            });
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
    // The value columns are named for the quantity shown.
    let mut table = Csv::of(&csv);
    for col in ["mc", "ci_low", "ci_high", "dp"] {
        table = table.rename(&format!("value_{col}"), &format!("{what}_{col}"));
    }
    cx.write(&format!("{stem}.csv"), table.text().as_bytes())?;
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

pub(crate) fn gap_figure(cx: &mut Ctx, dps: &[ThetaDp]) -> Result<(), CliError> {
    let mut csv = Vec::new();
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
        csv.push(GapCsv {
            theta: d.theta,
            optimal_total: o,
            voip_total: d.voip.total_cost,
            aoi_total: d.aoi.total_cost,
            age_optimal_total: d.age.total_cost,
            voip_gap_percent: g[0],
            aoi_gap_percent: g[1],
            age_optimal_gap_percent: g[2],
        });
        for (s, v) in series.iter_mut().zip(g) {
            s.points.push((d.theta, v));
        }
    }
    let points: Vec<Series> = series
        .iter()
        .map(|s| Series::new("", Mark::Points, s.color, s.points.clone()))
        .collect();
    cx.write("gap.csv", Csv::of(&csv).text().as_bytes())?;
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

/// A line of fig3_voi_trace.csv: the two rules' VoI and sends at step k.
#[derive(Serialize, Default)]
struct TraceCsv {
    k: usize,
    voip_value: f64,
    voip_send: bool,
    optimal_value: f64,
    optimal_send: bool,
}

/// A line of fig4_states.csv: x_k, x̂_k and u_k (one column per
/// coordinate, x1 … xn).
#[derive(Serialize, Default)]
struct StatesCsv<'a> {
    k: usize,
    x: &'a [f64],
    xhat: &'a [f64],
    u: &'a [f64],
}

/// A point of the trade-off figure: its Monte Carlo estimates (95 % CI)
/// and the DP's prediction of the rate and of the value shown (the
/// `value_` columns are renamed for it: total_cost or mse).
#[derive(Serialize, Default)]
struct TradeoffCsv<'a> {
    policy: &'a str,
    parameter: f64,
    rate_mc: f64,
    rate_ci_low: f64,
    rate_ci_high: f64,
    value_mc: f64,
    value_ci_low: f64,
    value_ci_high: f64,
    rate_dp: f64,
    value_dp: f64,
}

/// A line of gap.csv: the exact totals at θ and the gaps in %.
#[derive(Serialize, Default)]
struct GapCsv {
    theta: f64,
    optimal_total: f64,
    voip_total: f64,
    aoi_total: f64,
    age_optimal_total: f64,
    voip_gap_percent: f64,
    aoi_gap_percent: f64,
    age_optimal_gap_percent: f64,
}
