//! `reproduce`: the paper's figures (and what the paper does not show)
//! from an experiment spec.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use voi_experiments::shard::{parse_shard, shard_spec};
use voi_experiments::spec::{parse_spec, PAPER_SPEC};
use voi_experiments::study::{self, Source, Study};
use voi_experiments::{
    benchmarks, channel_study, multiloop, parse_args, reproduce, run_main, scale_study, CliError,
    OutputDir,
};

/// Reproduces the paper's Figs. 3–5 with the exact optimum added, the total
/// cost and suboptimality gaps against θ, an equal-rate table and a delay
/// sweep, from an experiment spec (default: the shipped paper spec,
/// experiments/specs/paper.toml).
///
/// Writes into --out: every figure as PNG and SVG, the numbers of every
/// figure as CSV, REPORT.md, summary.json, the spec itself, and a COMPLETE
/// marker last. The folder appears only when complete.
///
/// A spec with a [channel_study] table runs the imperfect-network study
/// instead (lossy and random-delay channels, docs/channel.md); one with a
/// [multiloop] table the many-loops-one-channel experiment
/// (docs/multiloop.md); one with a [scale_study] table the simulator's
/// throughput and memory against the number of loops; one with a
/// [benchmarks] table the benchmark-plant study (docs/benchmarks.md). These sweeps
/// split over machines: `--shard I/N` runs part I of N into --out, and
/// `--merge DIR…` combines all N parts into the single run's output
/// (docs/cluster.md).
#[derive(Parser, Debug)]
#[command(name = "reproduce", version)]
struct Args {
    /// Experiment spec (TOML; see experiments/specs/). Default: the paper's.
    #[arg(long, value_name = "FILE")]
    spec: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "results/paper")]
    out: PathBuf,
    /// No progress bars, no summary on stderr.
    #[arg(long)]
    quiet: bool,
    /// Run only part I of N of the spec's cells (1 ≤ I ≤ N; cell j goes
    /// to part j mod N + 1); writes shard.json for --merge.
    #[arg(long, value_name = "I/N", conflicts_with = "merge")]
    shard: Option<String>,
    /// Combine the --out folders of all N shards of one spec into --out,
    /// as a single run would have written it.
    #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with = "spec")]
    merge: Vec<PathBuf>,
}

fn main() -> ExitCode {
    match parse_args::<Args>() {
        Ok(args) => run_main(move || reproduce_main(args)),
        Err(code) => code,
    }
}

/// What kind of experiment a spec describes, from its top-level table.
fn kind_of(text: &str) -> &'static str {
    let Ok(t) = toml::from_str::<toml::Table>(text) else {
        return "paper";
    };
    [
        channel_study::Study::KIND,
        multiloop::Study::KIND,
        scale_study::ScaleSpec::KIND,
        benchmarks::Study::KIND,
    ]
    .into_iter()
    .find(|k| t.contains_key(*k))
    .unwrap_or("paper")
}

fn reproduce_main(args: Args) -> Result<(), CliError> {
    if !args.merge.is_empty() {
        return merge(&args);
    }
    let text = match &args.spec {
        Some(p) => std::fs::read_to_string(p)
            .map_err(|e| CliError::input(format!("--spec {}: {e}", p.display())))?,
        None => PAPER_SPEC.to_string(),
    };
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let start = std::time::Instant::now();
    if kind_of(&text) != "paper" {
        sweep(&args, &text, Source::Run(shard))?;
        done(&args, start);
        return Ok(());
    }
    if shard.is_some() {
        return Err(CliError::input(
            "--shard: the paper-figure experiment runs as one job (its Monte Carlo shares draws across θ and its figures need every θ); shard [channel_study], [multiloop], [scale_study] or [benchmarks] specs, or split a θ sweep with dp_solve --shard",
        ));
    }
    let spec = parse_spec(&text)?;
    let dir = OutputDir::begin(&args.out, "--out")?;
    let summary = reproduce::run(&spec, dir.path(), args.quiet)?;
    dir.finish()?;
    print_checks(&summary.checks, args.quiet);
    if !args.quiet {
        eprintln!("wrote {} files", summary.files.len() + 1);
    }
    done(&args, start);
    Ok(())
}

fn print_checks(checks: &[reproduce::Check], quiet: bool) {
    if quiet {
        return;
    }
    for c in checks {
        eprintln!(
            "{} {}: {}",
            if c.passed { "ok  " } else { "FAIL" },
            c.what,
            c.detail
        );
    }
}

/// The benchmark verdicts on stderr.
fn print_verdicts(summary: &benchmarks::Summary, quiet: bool) {
    if quiet {
        return;
    }
    for v in &summary.verdicts {
        eprintln!(
            "{:>18}: VoIP max gap over the optimum at θ {:+.3} % (θ = {}), at equal rate {}; {}",
            v.plant,
            100.0 * v.voip_max_gap,
            v.voip_max_gap_theta,
            v.voip_max_equal_rate_gap
                .map_or("—".into(), |g| format!("{:+.3} %", 100.0 * g)),
            if v.near_optimal {
                "near-optimal"
            } else {
                "not near-optimal"
            }
        );
    }
    eprintln!(
        "(VoIP = the paper's proxy, send iff η'M_kη > θ; gap = (Ψ − Ψ_opt)/Ψ_opt of the DP on each plant's lossless constant-delay channel; near-optimal = max gap below {} %)",
        100.0 * summary.near_optimal
    );
}

/// The scale table on stderr.
fn print_scale(summary: &scale_study::Summary, quiet: bool) {
    if quiet {
        return;
    }
    for r in &summary.rows {
        eprintln!(
            "N {:>8} {:>12}: {:.3e} loop-steps/s, {} state bytes a loop, peak RSS {}",
            r.loops,
            r.scheduler,
            r.loop_steps_per_second,
            r.state_bytes_per_loop,
            r.peak_rss_mib
                .map_or("unknown".into(), |m| format!("{m:.1} MiB"))
        );
    }
}

/// The multiloop table on stderr: one row per (c, scheduler).
fn print_multiloop(summary: &multiloop::MultiSummary, quiet: bool) {
    if quiet {
        return;
    }
    eprintln!(
        "{:>6} {:>14} {:>10} {:>10} {:>10} {:>10} {:>8} {:>8} {:>8}",
        "c", "scheduler", "mean cost", "bound", "above %", "p99", "worst", "rate", "util"
    );
    for r in &summary.rows {
        let s = &r.run;
        // Scientific notation where a scheduler lets costs explode.
        let g = |x: f64| {
            if x.is_nan() {
                "unbounded".to_string()
            } else if x.abs() >= 1e6 {
                format!("{x:.3e}")
            } else {
                format!("{x:.4}")
            }
        };
        let pct = if r.above_bound_pct.is_nan() {
            "unbounded".to_string()
        } else if r.above_bound_pct.abs() >= 1e4 {
            format!("{:.2e}", r.above_bound_pct)
        } else {
            format!("{:.2}", r.above_bound_pct)
        };
        eprintln!(
            "{:>6} {:>14} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8.4} {:>8.4}",
            s.capacity,
            s.scheduler,
            g(s.mean_cost),
            g(r.bound),
            pct,
            g(s.p99),
            g(s.max_cost),
            s.attempt_rate,
            s.utilisation
        );
    }
    eprintln!(
        "(mean cost per loop and step; bound = the Lagrangian lower bound of MODEL.md §9 at price λ* (summary.json: bounds); exact = exact-VoI index at the myopic price θ_c, exact_lagrange = at λ*; price = decentralised price scheme at θ_c, rate = its attempt rate, util = deliveries / capacity)"
    );
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
}

fn done(args: &Args, start: std::time::Instant) {
    if !args.quiet {
        eprintln!(
            "wrote {} in {:.1} s",
            args.out.display(),
            start.elapsed().as_secs_f64()
        );
    }
}

/// A cell-study spec (`[channel_study]`, `[benchmarks]`, `[multiloop]`,
/// `[scale_study]`): run by the study frame (`voi_experiments::study`),
/// its rows computed or merged, then rendered (or, for a shard, written)
/// into --out; what it found printed here.
fn sweep(args: &Args, text: &str, source: Source) -> Result<(), CliError> {
    let (out, quiet) = (&args.out, args.quiet);
    let kind = kind_of(text);
    if kind == channel_study::Study::KIND {
        if let Some(s) = study::run::<channel_study::Study>(text, out, source, quiet)? {
            print_checks(&s.checks, quiet);
        }
    } else if kind == benchmarks::Study::KIND {
        if let Some(s) = study::run::<benchmarks::Study>(text, out, source, quiet)? {
            print_checks(&s.checks, quiet);
            print_verdicts(&s, quiet);
        }
    } else if kind == scale_study::ScaleSpec::KIND {
        if let Some(s) = study::run::<scale_study::ScaleSpec>(text, out, source, quiet)? {
            print_scale(&s, quiet);
        }
    } else if kind == multiloop::Study::KIND {
        if let Some(s) = study::run::<multiloop::Study>(text, out, source, quiet)? {
            print_multiloop(&s, quiet);
        }
    } else {
        return Err(CliError::input(format!(
            "experiment kind `{kind}` is not a cell sweep (no --shard or --merge)"
        )));
    }
    Ok(())
}

/// `--merge`: the shards' rows, rendered as the single run renders them.
fn merge(args: &Args) -> Result<(), CliError> {
    let start = std::time::Instant::now();
    let (kind, text) = shard_spec(&args.merge[0])?;
    if kind_of(&text) != kind {
        return Err(CliError::input(format!(
            "--merge {}: shard.json says `{kind}`, its spec is not one",
            args.merge[0].display()
        )));
    }
    sweep(args, &text, Source::Merge(&args.merge))?;
    done(args, start);
    Ok(())
}
