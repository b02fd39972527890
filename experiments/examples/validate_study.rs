//! Every plant and θ of a benchmark spec, valued on the spec's grids and
//! checked against a Monte Carlo of the same rules
//! ([`voi_solvers::validate`]: the triggering problem with the
//! conditional-expectation stage cost and common random numbers).
//!
//! `cargo run --release -p voi-experiments --example validate_study --
//! [SPEC] [TRIALS] [SEED] [PRESET]` (defaults: experiments/specs/benchmarks.toml,
//! 100000 trials, seed 7, every plant). Prints one markdown row per
//! (plant, θ, policy): the relative error (DP − MC)/MC of Ψ, rate and mse
//! with z = (DP − MC)/se, and the se of Ψ relative to Ψ; the tables of
//! docs/validation.md.

use std::sync::atomic::AtomicBool;
use voi::montecarlo::McConfig;
use voi_solvers::{compare, validate, PolicyId, Target};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map_or("experiments/specs/benchmarks.toml", |s| s.as_str());
    let trials: usize = args.get(1).map_or(100_000, |s| s.parse().expect("TRIALS"));
    let seed: u64 = args.get(2).map_or(7, |s| s.parse().expect("SEED"));
    let only = args.get(3);
    let text = std::fs::read_to_string(path).expect("read the spec");
    let study = voi_experiments::benchmarks::parse(&text).expect("a benchmark spec");
    let ids = [
        PolicyId::Optimal,
        PolicyId::Voip,
        PolicyId::Aoi,
        PolicyId::AgeOptimal,
    ];
    println!("spec {path}, {trials} trials, seed {seed}");
    println!(
        "| plant | grid | θ | policy | Ψ rel (z) | rate rel (z) | mse rel (z) | se(Ψ)/Ψ | gap DP − MC (z) | s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut worst: Vec<(String, f64, String, f64)> = Vec::new();
    for (i, p) in study.spec.plant.iter().enumerate() {
        if only.is_some_and(|o| o != &p.preset) {
            continue;
        }
        let ncs = voi::NcsProblem::new(&study.systems[i]).unwrap();
        let target = Target::Plant(&ncs);
        let opts = study.opts(i).unwrap();
        for &theta in &p.thetas {
            let t0 = std::time::Instant::now();
            let cmp = compare(&target, theta, &ids, &opts).unwrap();
            let cfg = McConfig {
                trials,
                seed,
                trace_trial: None,
            };
            let v = validate(&target, &cmp, &cfg, &AtomicBool::new(false)).unwrap();
            let secs = t0.elapsed().as_secs_f64();
            let cell = |a: &voi_solvers::validate::Agreement| {
                format!("{:+.3} % ({:+.1})", 100.0 * a.relative(), a.z())
            };
            for a in &v.policies {
                let gap = a.gap.as_ref().map_or("—".to_string(), |g| {
                    format!("{:+.2e} ({:+.1})", g.dp - g.mc.mean, g.z())
                });
                println!(
                    "| {} | {} | {theta} | {} | {} | {} | {} | {:.3} % | {gap} | {secs:.1} |",
                    p.preset,
                    p.grid_label(),
                    a.name,
                    cell(&a.total_cost),
                    cell(&a.rate),
                    cell(&a.mse),
                    100.0 * a.total_cost.se_relative(),
                );
                worst.push((p.preset.clone(), theta, a.name.clone(), a.max_abs_z()));
            }
        }
    }
    worst.sort_by(|a, b| b.3.total_cmp(&a.3));
    println!("largest |z|:");
    for (p, t, n, z) in worst.iter().take(8) {
        println!("  {p} θ = {t} {n}: {z:.1}");
    }
}
