//! `certify`: the certified interval of every implementable policy, in any
//! dimension (MODEL.md §10, docs/certify.md).

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use voi::config::Config;
use voi_experiments::{load_config, parse_args, run_main, write_json, CliError, OutputDir};
use voi_solvers::certify::{certify, Certified, CertifyOptions};
use voi_solvers::fitted::FitOptions;
use voi_solvers::{Model, Target};

/// Certified bounds on the optimal cost where no grid reaches.
///
/// For each θ: fits a value function by fitted value iteration (the
/// saturating family b_k − β_k exp(−y'Λ_k y/2), any dimension), takes its
/// greedy rule (the fitted VoI trigger, `voi_fitted`), and computes the
/// information-relaxation lower bound on the optimal cost with the fitted
/// value as penalty (Brown, Smith and Sun 2010) on the same Monte Carlo
/// trials as the state-feedback policies (common random numbers). Prints
/// and writes, per θ, the bound ± se, each implementable policy's cost ± se
/// (VoIP, the tuned proxy, the fitted trigger by Monte Carlo; AoI, the best
/// period and the age-optimal schedule exactly) and each one's gap against
/// the bound: the optimum lies in [bound, cost of the best policy].
///
/// Costs are the total cost Ψ per step of a plant (MODEL.md §2), or per
/// stage of a `[trigger]` problem; the channel is the lossless one with the
/// system's constant delay. Writes summary.json (results[] with theta,
/// lower_bound, lower_bound_se and one object per policy with cost and
/// cost_se) and, per θ, theta_<θ>/{b,beta,lambda}.npy (the fitted V_k's
/// parameters, stage k = 0..K−1; lambda is K×n×n) to --out.
#[derive(Parser, Debug)]
#[command(name = "certify", version)]
struct Args {
    #[arg(
        long,
        value_name = "NAME",
        help = format!("Built-in system (default: paper): {} (docs/presets.md)", voi::model::PRESETS.join(", "))
    )]
    preset: Option<String>,
    /// TOML config with a `[system]`, `[continuous]` or `[trigger]` table.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Transmission cost θ > 0 (repeatable; default 0.03, 0.1, 0.3).
    #[arg(long, allow_hyphen_values = true)]
    theta: Vec<f64>,
    /// Monte Carlo trials of the bound and of the policies.
    #[arg(long, default_value_t = 4000, allow_hyphen_values = true)]
    trials: usize,
    /// Seed of the trials (the fit's sampled paths and the tuned proxy's
    /// search use their own, derived seeds).
    #[arg(long, default_value_t = 29, allow_hyphen_values = true)]
    seed: u64,
    /// Sampled paths of the fit (one state a stage each).
    #[arg(long, default_value_t = voi_solvers::fitted::DEFAULT_SAMPLES, allow_hyphen_values = true)]
    samples: usize,
    /// The best periodic policy is searched over periods 1..=N.
    #[arg(
        long,
        value_name = "N",
        default_value_t = voi_solvers::DEFAULT_MAX_PERIOD,
        allow_hyphen_values = true
    )]
    max_period: usize,
    /// Refuse a run whose trials are estimated to take longer than this
    /// many hours (runs of 2000 trials or more are timed by a pilot of 1 %
    /// of them after the fit).
    #[arg(long, default_value_t = 24.0, allow_hyphen_values = true)]
    max_hours: f64,
    /// Output folder.
    #[arg(long, default_value = "results/certify")]
    out: PathBuf,
    /// No progress lines on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(serde::Serialize)]
struct Summary<'a> {
    command: &'static str,
    system: String,
    /// What the costs are.
    units: &'static str,
    channel: &'static str,
    fitted: &'static str,
    tuned: &'static str,
    bound: &'static str,
    trials: usize,
    seed: u64,
    samples: usize,
    results: &'a [Certified],
}

fn main() -> ExitCode {
    let args: Args = match parse_args() {
        Ok(a) => a,
        Err(c) => return c,
    };
    run_main(move || run(args))
}

fn run(args: Args) -> Result<(), CliError> {
    let (model, system) = match load_config(args.preset.as_deref(), args.config.as_deref())? {
        Config::System(s) => (
            Model::Plant(voi::NcsProblem::new_cancellable(
                &s,
                Some(&voi_experiments::interrupt_flag()),
            )?),
            args.preset.clone().unwrap_or_else(|| {
                args.config
                    .as_ref()
                    .map_or("paper".into(), |p| p.display().to_string())
            }),
        ),
        Config::Trigger(t) => (
            Model::Abstract(t),
            args.config
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string()),
        ),
    };
    let thetas = if args.theta.is_empty() {
        vec![0.03, 0.1, 0.3]
    } else {
        args.theta.clone()
    };
    voi::policy::check_thetas(&thetas)?;
    for &t in &thetas {
        voi_solvers::certify::check_theta(t)?;
    }
    if args.trials < 2 {
        return Err(CliError::input(format!(
            "trials = {}: the bound needs at least 2 trials for its standard error",
            args.trials
        )));
    }
    if args.max_period == 0 {
        return Err(CliError::input("max-period = 0: must be at least 1"));
    }
    if !(args.max_hours.is_finite() && args.max_hours > 0.0) {
        return Err(CliError::input(format!(
            "max-hours = {}: must be a positive finite number of hours",
            args.max_hours
        )));
    }
    let target = model.target();
    let problem = target.trigger();
    if problem.loss() > 0.0 {
        return Err(CliError::input(
            "certify values the lossless channel: the [trigger] problem has loss > 0",
        ));
    }
    let opts = CertifyOptions {
        trials: args.trials,
        seed: args.seed,
        fit: FitOptions {
            samples: args.samples,
            ..FitOptions::default()
        },
        max_period: args.max_period,
        max_seconds: args.max_hours * 3600.0,
        say: Some(|m| eprintln!("certify: {m}")),
        ..CertifyOptions::default()
    };
    voi_solvers::certify::check_memory(problem, &opts)?;
    let dir = OutputDir::begin(&args.out, "--out")?;
    let cancel = voi_experiments::interrupt_flag();
    let units = match target {
        Target::Plant(_) => "total cost Psi per step (MODEL.md section 2)",
        Target::Abstract(_) => "expected cost per stage, V_0/K (MODEL.md section 5)",
    };
    println!(
        "certify {system}: n = {}, K = {} stages, {} trials, seed {} ({units}; lossless channel)",
        problem.n(),
        problem.stages(),
        args.trials,
        args.seed
    );
    let mut results = Vec::new();
    for &theta in &thetas {
        if !args.quiet {
            eprintln!("certify: θ = {theta} …");
        }
        let c = certify(&target, theta, &opts, &cancel)?;
        print_result(&c);
        let sub = dir.path().join(format!("theta_{theta}"));
        std::fs::create_dir_all(&sub).map_err(|e| CliError::internal(format!("{e}")))?;
        if let Some(v) = &c.values {
            let (b, beta, lambda) = v.arrays();
            let (k, n) = (v.stages(), v.n());
            write_npy(&sub.join("b.npy"), ndarray::Array1::from(b))?;
            write_npy(&sub.join("beta.npy"), ndarray::Array1::from(beta))?;
            let lam = ndarray::Array3::from_shape_vec((k, n, n), lambda)
                .map_err(|e| CliError::internal(format!("{e}")))?;
            write_npy(&sub.join("lambda.npy"), lam)?;
        }
        results.push(c);
    }
    let summary = Summary {
        command: "certify",
        system,
        units,
        channel: "the system's constant delay, no loss",
        fitted: voi_solvers::fitted::WHAT,
        tuned: "send iff eta'M_k eta > theta' (charged theta), theta' chosen by paired Monte Carlo on the Rao-Blackwellised triggering problem (its own seed), MODEL.md section 10",
        bound: "information-relaxation lower bound on the optimal cost, penalty the fitted value (Brown, Smith and Sun 2010; MODEL.md section 10); gaps are paired differences on the same trials",
        trials: args.trials,
        seed: args.seed,
        samples: args.samples,
        results: &results,
    };
    write_json(&dir.path().join("summary.json"), &summary)?;
    dir.finish()?;
    println!("wrote {}", args.out.display());
    Ok(())
}

fn write_npy<A, D>(path: &std::path::Path, a: ndarray::ArrayBase<A, D>) -> Result<(), CliError>
where
    A: ndarray::Data<Elem = f64>,
    D: ndarray::Dimension,
{
    ndarray_npy::write_npy(path, &a)
        .map_err(|e| CliError::internal(format!("{}: {e}", path.display())))
}

fn print_result(c: &Certified) {
    println!();
    println!(
        "θ = {}: lower bound {:.6} ± {:.2e}   (fit rms {:.3} θ, {:.1} s)",
        c.theta, c.lower_bound, c.lower_bound_se, c.fit_rms_over_theta, c.seconds
    );
    println!(
        "  {:<14} {:>12} {:>10} {:>8} {:>9} {:>9}  method",
        "policy", "cost", "± se", "rate", "gap %", "± %"
    );
    for p in &c.policies {
        println!(
            "  {:<14} {:>12.6} {:>10.2e} {:>8.4} {:>9.3} {:>9.3}  {}",
            p.label,
            p.cost,
            p.cost_se,
            p.rate,
            100.0 * p.gap_relative,
            100.0 * p.gap_se / c.lower_bound,
            p.method
        );
    }
    if c.interval == "certified" {
        println!(
            "  certified: the optimum lies in [{:.6}, {:.6}] ({}), width {:.3} % ± {:.3} % of the bound",
            c.lower_bound,
            c.lower_bound * (1.0 + c.width_relative),
            c.best,
            100.0 * c.width_relative,
            100.0 * c.width_relative_se
        );
    } else {
        println!(
            "  unresolved at {} trials: the best policy ({}) lies {:.3} % ± {:.3} % above the bound, within {} standard errors of it, so [bound, best] is not certified; the optimum lies in the 95 % confidence interval [{:.6}, {:.6}]; raise --trials",
            c.trials,
            c.best,
            100.0 * c.width_relative,
            100.0 * c.width_relative_se,
            voi_solvers::certify::RESOLVED_SE,
            c.confidence[0],
            c.confidence[1]
        );
    }
}
