//! Repeats backward solves on the paper preset's stationary stage, for a
//! profiler: `cargo build --profile profiling -p voi-solvers --example
//! profile_stage`, then `perf record target/profiling/examples/profile_stage
//! GRID REPEATS STAGES [PRESET] [GRADE]` (defaults 257,
//! 100, 8, paper, 0 = uniform; θ = 0.3, as in the bench). Prints the mean
//! wall time per stage, which the criterion bench `dp/stage` measures
//! properly.

use std::sync::Arc;
use std::time::Instant;
use voi_solvers::dp;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let grade: f64 = if args.len() > 4 {
        args.remove(4).parse().expect("GRADE: a number")
    } else {
        0.0
    };
    let preset = if args.len() > 3 {
        args.remove(3)
    } else {
        "paper".to_string()
    };
    let args: Vec<usize> = args
        .iter()
        .map(|a| {
            a.parse()
                .expect("arguments: GRID REPEATS STAGES (integers)")
        })
        .collect();
    let grid = args.first().copied().unwrap_or(257);
    let repeats = args.get(1).copied().unwrap_or(100);
    let ncs = voi::NcsProblem::new(&voi::preset(&preset).unwrap()).unwrap();
    let stages = args.get(2).copied().unwrap_or(8);
    let tp = ncs
        .trigger
        .with_constant_weight(ncs.trigger.m(0).clone())
        .with_stages(stages)
        .unwrap();
    let opts = voi_solvers::SolveParams {
        grid,
        grade,
        ..Default::default()
    }
    .check()
    .unwrap();
    let prep = Arc::new(dp::prepare(&tp, 0.3, &opts).unwrap());
    let start = Instant::now();
    let mut cost = 0.0;
    for _ in 0..repeats {
        cost = dp::solve_prepared(prep.clone(), 0.3, &opts)
            .unwrap()
            .expected_cost;
    }
    let per = start.elapsed().as_secs_f64() / (repeats * stages) as f64;
    println!(
        "{preset} grid {grid}^{} grade {grade}: V_0(0) = {cost:.9}, {:.3} ms per stage",
        tp.a().nrows(),
        per * 1e3
    );
}
