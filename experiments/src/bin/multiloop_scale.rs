//! `multiloop_scale`: throughput and peak memory of the many-loops
//! simulator at scale (default N = 10^6 loops of dimension 2, 1000 steps).

use clap::Parser;
use std::process::ExitCode;
use std::time::Instant;
use voi::multiloop::{
    bytes_per_loop_for, calibrate_price, FamilySpec, PriceOptions, Scheduler, Simulation,
};
use voi_experiments::{parse_args, run_main, CliError};

/// Runs N loops from a random family of loop types on one channel and
/// prints loop-steps per second and the peak resident memory (VmHWM).
#[derive(Parser, Debug)]
#[command(name = "multiloop_scale", version)]
struct Args {
    /// Number of loops N.
    #[arg(long, default_value_t = 1_000_000)]
    loops: usize,
    /// Steps.
    #[arg(long, default_value_t = 1000)]
    steps: usize,
    /// Channel capacity c (default N/10).
    #[arg(long)]
    capacity: Option<usize>,
    /// voip, aoi, round_robin, random or price (price: θ calibrated first
    /// on 20000 loops, 300 steps, another seed; not timed).
    #[arg(long, default_value = "voip")]
    scheduler: String,
    /// State dimension of the family (1, 2 or 3).
    #[arg(long, default_value_t = 2)]
    dim: usize,
    /// Types in the family.
    #[arg(long, default_value_t = 8)]
    types: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn main() -> ExitCode {
    match parse_args::<Args>() {
        Ok(a) => run_main(move || scale(a)),
        Err(code) => code,
    }
}

/// Peak resident set size in kB from /proc/self/status (Linux).
fn vm_hwm_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn scale(a: Args) -> Result<(), CliError> {
    let family = FamilySpec::new(a.types, a.seed, a.dim);
    let types = family.loop_types()?;
    let assignment = family.assignment(a.loops);
    let c = a.capacity.unwrap_or(a.loops / 10);
    let before = vm_hwm_kb();
    let sched = match a.scheduler.as_str() {
        "voip" => Scheduler::TopVoip,
        "aoi" => Scheduler::TopAoi,
        "round_robin" => Scheduler::RoundRobin,
        "random" => Scheduler::Random,
        "price" => {
            let cal = calibrate_price(
                &types,
                &assignment,
                c,
                300,
                a.seed + 1,
                &PriceOptions {
                    sample: Some(20_000.min(a.loops)),
                    tolerance: 2e-3,
                    max_iterations: 40,
                    burn_in: 0,
                },
            )?;
            eprintln!(
                "price calibrated: theta = {:.6} (rate {:.5}, target {:.5}, {} runs)",
                cal.theta, cal.rate, cal.target, cal.runs
            );
            Scheduler::Price { theta: cal.theta }
        }
        s => {
            return Err(CliError::input(format!(
                "--scheduler {s}: use voip, aoi, round_robin, random or price"
            )))
        }
    };
    let t0 = Instant::now();
    let mut sim = Simulation::new(&types, &assignment, c, sched.clone(), a.seed)?;
    let setup = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    sim.run(a.steps);
    let secs = t1.elapsed().as_secs_f64();
    let r = sim.result();
    let loop_steps = a.loops as f64 * a.steps as f64;
    println!(
        "scheduler {} loops {} dim {} steps {} capacity {} threads {}",
        sched.name(),
        a.loops,
        a.dim,
        a.steps,
        c,
        rayon::current_num_threads()
    );
    println!("setup {setup:.3} s, run {secs:.3} s");
    println!("loop-steps/s {:.3e}", loop_steps / secs);
    println!(
        "bytes per loop (state arrays) {}",
        bytes_per_loop_for(a.dim, &sched)
    );
    if let Some(kb) = vm_hwm_kb() {
        println!(
            "peak memory VmHWM {:.1} MiB ({:.1} bytes per loop; {:.1} MiB before the run)",
            kb as f64 / 1024.0,
            kb as f64 * 1024.0 / a.loops as f64,
            before.unwrap_or(0) as f64 / 1024.0
        );
    }
    let s = &r.summary;
    println!(
        "mean cost {:.4}  p50 {:.4}  p99 {:.4}  attempt rate {:.5}  utilisation {:.4}  drops {}",
        s.mean_cost, s.p50, s.p99, s.attempt_rate, s.utilisation, s.drops
    );
    Ok(())
}
