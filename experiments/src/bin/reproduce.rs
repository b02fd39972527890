//! `reproduce`: the paper's figures (and what the paper does not show)
//! from an experiment spec.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use voi_experiments::spec::{load_spec, parse_spec, PAPER_SPEC};
use voi_experiments::{parse_args, reproduce, run_main, CliError, OutputDir};

/// Reproduces the paper's Figs. 3–5 with the exact optimum added, the total
/// cost and suboptimality gaps against θ, an equal-rate table and a delay
/// sweep, from an experiment spec (default: the shipped paper spec,
/// experiments/specs/paper.toml).
///
/// Writes into --out: every figure as PNG and SVG, the numbers of every
/// figure as CSV, REPORT.md, summary.json, the spec itself, and a COMPLETE
/// marker last. The folder appears only when complete.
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
}

fn main() -> ExitCode {
    match parse_args::<Args>() {
        Ok(args) => run_main(move || reproduce_main(args)),
        Err(code) => code,
    }
}

fn reproduce_main(args: Args) -> Result<(), CliError> {
    let spec = match &args.spec {
        Some(p) => load_spec(p)?,
        None => parse_spec(PAPER_SPEC)?,
    };
    let start = std::time::Instant::now();
    let dir = OutputDir::begin(&args.out, "--out")?;
    let summary = reproduce::run(&spec, dir.path(), args.quiet)?;
    dir.finish()?;
    if !args.quiet {
        for c in &summary.checks {
            eprintln!(
                "{} {}: {}",
                if c.passed { "ok  " } else { "FAIL" },
                c.what,
                c.detail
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
