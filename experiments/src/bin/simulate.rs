//! `simulate`: Monte Carlo of one triggering policy on a delayed loop.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use voi::montecarlo::{Channel, Loss, McConfig};
use voi_experiments::{load_config, parse_args, run_main, CliError};
use voi_solvers::dp::{SolveParams, DEFAULT_GRADE_4D, DEFAULT_GRID, DEFAULT_GRID_4D, MIN_GRID};
use voi_solvers::PolicyId;

/// Monte Carlo estimate of rate, mse, LQG cost and total cost Ψ of one
/// triggering policy (MODEL.md §2), with standard errors and 95 % CIs.
///
/// Policies: always, never, periodic (--period, --offset), voip,
/// voip_loss_aware, aoi and age_optimal (need --theta), optimal (the
/// exact-VoI policy, solved by backward induction first; needs --theta),
/// voip_tuned (the proxy with its own threshold θ′, found by a search on
/// the grid first, or beyond four states by paired Monte Carlo, MODEL.md
/// §10 and docs/tuned.md; needs --theta; the record gives θ′ as
/// `threshold`), voi_fitted (the greedy rule of a fitted value function,
/// fitted first, any dimension; MODEL.md §10 and docs/certify.md; needs
/// --theta > 0 and the lossless channel it is fitted for).
#[derive(Parser, Debug)]
#[command(name = "simulate", version)]
struct Args {
    #[arg(
        long,
        value_name = "NAME",
        help = format!("Built-in system (default: paper): {} (docs/presets.md)", voi::model::PRESETS.join(", "))
    )]
    preset: Option<String>,
    /// TOML config with a `[system]` or `[continuous]` table.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Triggering policy: optimal, voip, voip_loss_aware, voip_tuned,
    /// voi_fitted, aoi, age_optimal, periodic, always, never.
    #[arg(long)]
    policy: String,
    /// Transmission cost θ (required by the voip rules, aoi, age_optimal
    /// and optimal; default 0
    /// for the others, where it only enters the total cost).
    #[arg(long, allow_hyphen_values = true)]
    theta: Option<f64>,
    /// Period of the periodic policy.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
    period: usize,
    /// Offset of the periodic policy (send iff k ≡ offset mod period).
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    offset: usize,
    /// Number of Monte Carlo trials.
    #[arg(long, default_value_t = 1000, allow_hyphen_values = true)]
    trials: usize,
    /// Seed of the random streams.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    seed: u64,
    /// Refuse a run estimated to take longer than this many hours (runs of
    /// 100 000 trials or more are timed first by a pilot of 1 % of their
    /// trials; the estimate is printed when it is over a minute).
    #[arg(long, default_value_t = 24.0, allow_hyphen_values = true)]
    max_hours: f64,
    #[arg(
        long,
        allow_hyphen_values = true,
        help = format!("Grid nodes per axis of the exact solve (policy optimal; odd, at least {MIN_GRID}). Default: as dp_solve, {DEFAULT_GRID} when the grids have at most three dimensions, {DEFAULT_GRID_4D} when they have four")
    )]
    grid: Option<usize>,
    /// Box margin of the exact solve (policy optimal), in noise standard
    /// deviations, as dp_solve's --margin: give both the same grid and
    /// margin to simulate the rule dp_solve valued.
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    margin: f64,
    #[arg(
        long,
        allow_hyphen_values = true,
        help = format!("Graded grids of the exact solve (policy optimal; 0 = uniform, up to 8), as dp_solve's --grade (docs/graded.md). Default: as dp_solve, 0 when the grids have at most three dimensions, {DEFAULT_GRADE_4D} when they have four")
    )]
    grade: Option<f64>,
    /// Random delay instead of the system's constant one: a pmf over
    /// steps, e.g. `2=0.7,3=0.2,4=0.1` (packets may overtake; the
    /// controller keeps the freshest).
    #[arg(long, value_name = "D=P,...")]
    delay_pmf: Option<String>,
    /// I.i.d. packet loss with this probability.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "gilbert_elliott")]
    loss: Option<f64>,
    /// Gilbert–Elliott burst loss: `P_GB,P_BG,LOSS_GOOD,LOSS_BAD` (state
    /// switch probabilities per step, loss probability in each state).
    #[arg(long, value_name = "P_GB,P_BG,LG,LB", allow_hyphen_values = true)]
    gilbert_elliott: Option<String>,
    /// The sensor learns of each loss at once (acknowledgements) and keeps
    /// its error relative to what the controller received.
    #[arg(long)]
    acks: bool,
    /// Print one JSON object on stdout instead of a table.
    #[arg(long)]
    json: bool,
}

/// Parses `D=P,D=P,...` into a delay pmf.
fn parse_pmf(text: &str) -> Result<Vec<(usize, f64)>, CliError> {
    text.split(',')
        .map(|item| {
            let bad = || {
                CliError::input(format!(
                    "--delay-pmf {text}: `{item}` is not DELAY=PROBABILITY (e.g. 2=0.7,3=0.3)"
                ))
            };
            let (d, p) = item.trim().split_once('=').ok_or_else(bad)?;
            Ok((
                d.trim().parse().map_err(|_| bad())?,
                p.trim().parse().map_err(|_| bad())?,
            ))
        })
        .collect()
}

/// The channel named by the options (the paper's when none is given).
fn channel(args: &Args, tau: usize) -> Result<Channel, CliError> {
    let delay = match &args.delay_pmf {
        Some(t) => parse_pmf(t)?,
        None => vec![(tau, 1.0)],
    };
    let loss = match (args.loss, &args.gilbert_elliott) {
        (Some(p), _) => Loss::Bernoulli(p),
        (None, Some(t)) => {
            let v: Vec<f64> = t
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    CliError::input(format!(
                        "--gilbert-elliott {t}: give four numbers P_GB,P_BG,LOSS_GOOD,LOSS_BAD"
                    ))
                })?;
            let [p_gb, p_bg, loss_good, loss_bad] = v[..] else {
                return Err(CliError::input(format!(
                    "--gilbert-elliott {t}: give four numbers P_GB,P_BG,LOSS_GOOD,LOSS_BAD, got {}",
                    v.len()
                )));
            };
            Loss::GilbertElliott {
                p_gb,
                p_bg,
                loss_good,
                loss_bad,
            }
        }
        (None, None) => Loss::None,
    };
    let ch = Channel {
        delay,
        loss,
        acks: args.acks,
    };
    ch.check()?;
    Ok(ch)
}

fn main() -> ExitCode {
    let args: Args = match parse_args() {
        Ok(a) => a,
        Err(c) => return c,
    };
    run_main(move || simulate(args))
}

fn simulate(args: Args) -> Result<(), CliError> {
    let system = match load_config(args.preset.as_deref(), args.config.as_deref())? {
        voi::config::Config::System(s) => s,
        voi::config::Config::Trigger(_) => return Err(CliError::input(
            "simulate needs a [system] or [continuous] table (a plant), not a [trigger] problem",
        )),
    };
    if args.trials == 0 {
        return Err(CliError::input("trials = 0: must be at least 1"));
    }
    if !(args.max_hours.is_finite() && args.max_hours > 0.0) {
        return Err(CliError::input(format!(
            "max-hours = {}: must be a positive finite number of hours",
            args.max_hours
        )));
    }
    if let Some(t) = args.theta {
        voi::policy::check_theta(t)?;
    }
    if system.delay_exceeds_horizon() {
        eprintln!(
            "warning: delay {} exceeds horizon {}: no packet arrives in time, no policy can matter",
            system.delay(),
            system.horizon()
        );
    }
    let ch = channel(&args, system.delay())?;
    let ncs = voi::NcsProblem::new_cancellable(&system, Some(&voi_experiments::interrupt_flag()))?;
    let id = PolicyId::parse(&args.policy, args.period, args.offset)?;
    if id.needs_theta() && args.theta.is_none() {
        return Err(CliError::input(format!(
            "theta = (missing): policy `{}` needs a transmission cost: pass --theta X",
            id.name()
        )));
    }
    let theta = args.theta.unwrap_or(0.0);
    let params = SolveParams {
        margin: args.margin,
        ..SolveParams::default()
    };
    // dp_solve's defaults: the grid and grade follow the grids' dimension.
    let opts = voi_solvers::simulate::rule_options(
        &ncs.trigger,
        id,
        theta,
        params,
        args.grid,
        args.grade,
    )?;
    let cfg = McConfig {
        trials: args.trials,
        seed: args.seed,
        trace_trial: None,
    };
    let sim = voi_solvers::simulate::simulate_policy(
        &ncs,
        id,
        theta,
        &ch,
        &cfg,
        &opts,
        &voi_experiments::interrupt_flag(),
        Some(voi_solvers::simulate::TimeLimit {
            max_seconds: args.max_hours * 3600.0,
            say_above: 60.0,
            say: |m| eprintln!("simulate: {m}"),
        }),
    )?;
    let r = &sim.report;
    if args.json {
        let v = sim.record(&system, &ch, args.seed).json();
        println!("{}", serde_json::to_string(&v).map_err(CliError::internal)?);
    } else {
        println!(
            "policy {}  theta {}  trials {}  seed {}  (delay {}, horizon {})",
            r.policy,
            theta,
            r.trials,
            args.seed,
            system.delay(),
            system.horizon()
        );
        if ch != Channel::constant(system.delay()) {
            let pmf: Vec<String> = ch.delay.iter().map(|(d, p)| format!("{d}={p}")).collect();
            println!(
                "channel: delay pmf {}, loss {:?}, acknowledgements {}",
                pmf.join(","),
                ch.loss,
                if ch.acks { "yes" } else { "no" }
            );
        }
        println!(
            "{:<11} {:>12} {:>11} {:>25}",
            "metric", "mean", "std.err", "95% CI"
        );
        for (name, e) in [
            ("rate", &r.rate),
            ("mse", &r.mse),
            ("lqg_cost", &r.lqg_cost),
            ("total_cost", &r.total_cost),
        ] {
            println!(
                "{:<11} {:>12.6} {:>11.2e}   [{:.6}, {:.6}]",
                name, e.mean, e.se, e.ci_low, e.ci_high
            );
        }
    }
    Ok(())
}
