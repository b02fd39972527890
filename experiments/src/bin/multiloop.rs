//! `multiloop`: the "many loops, one channel" experiment from a
//! `[multiloop]` spec (default: the shipped experiments/specs/multiloop.toml).

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use voi_experiments::multiloop::{self, load_multi_spec, parse_multi_spec, MULTILOOP_SPEC};
use voi_experiments::{parse_args, run_main, CliError, OutputDir};

/// Runs N loops on one channel of capacity c for every capacity and
/// scheduler of the spec and writes multiloop.csv, summary.json,
/// spec.toml, cost_vs_c.{png,svg} and cost_distribution.{png,svg} into
/// --out (the folder appears only when complete).
#[derive(Parser, Debug)]
#[command(name = "multiloop", version)]
struct Args {
    /// Spec (TOML with a [multiloop] table). Default: the shipped one.
    #[arg(long, value_name = "FILE")]
    spec: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "results/multiloop")]
    out: PathBuf,
    /// No progress bar, no table on stderr.
    #[arg(long)]
    quiet: bool,
}

fn main() -> ExitCode {
    match parse_args::<Args>() {
        Ok(a) => run_main(move || multiloop_main(a)),
        Err(code) => code,
    }
}

fn multiloop_main(args: Args) -> Result<(), CliError> {
    let spec = match &args.spec {
        Some(p) => load_multi_spec(p)?,
        None => parse_multi_spec(MULTILOOP_SPEC)?,
    };
    let start = std::time::Instant::now();
    let dir = OutputDir::begin(&args.out, "--out")?;
    let summary = multiloop::run(&spec, dir.path(), args.quiet)?;
    dir.finish()?;
    if !args.quiet {
        eprintln!(
            "{:>6} {:>12} {:>10} {:>10} {:>10} {:>8} {:>8}",
            "c", "scheduler", "mean cost", "p99", "worst", "rate", "util"
        );
        for r in &summary.rows {
            let s = &r.run;
            eprintln!(
                "{:>6} {:>12} {:>10.4} {:>10.4} {:>10.4} {:>8.4} {:>8.4}",
                r.capacity,
                s.scheduler,
                s.mean_cost,
                s.p99,
                s.max_cost,
                s.attempt_rate,
                s.utilisation
            );
        }
        eprintln!(
            "wrote {} files to {} in {:.1} s",
            summary.files.len() + 1,
            args.out.display(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
