//! Backward induction: one stage at several grid sizes, and the default
//! sweep (11 θ, paper preset, default grid: the comparison of the optimal,
//! proxy, AoI and age-optimal policies by `voi_solvers::compare`, and the
//! half-resolution error estimate), without the file writing.
//!
//! `cargo bench --bench dp`. Each benchmark prints the solution quality
//! (optimal cost, proxy gap) next to its time.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rayon::prelude::*;
use std::sync::Arc;
use voi::NcsProblem;
use voi_solvers::{compare, dp, PolicyId, SolveOptions, Target};

const THREE: &str = include_str!("three_dim.toml");

/// Backward stages on prepared grids (grids, whitening and boxes built
/// outside the timing); the id names the stage count, so time per stage is
/// the reported time divided by it (one stencil build per solve included).
fn stage(c: &mut Criterion) {
    let stages = 8;
    // The stationary middle of each problem: constant M = M_0.
    let problem = |sys: &voi::System| {
        let ncs = NcsProblem::new(sys).unwrap();
        ncs.trigger
            .with_constant_weight(ncs.trigger.m(0).clone())
            .with_stages(stages)
            .unwrap()
    };
    let paper = problem(&voi::preset("paper").unwrap());
    let three = problem(&voi::config::parse_system(THREE).unwrap());
    let reactor = problem(&voi::preset("batch_reactor").unwrap());
    let mut g = c.benchmark_group("dp/stage");
    g.sample_size(10);
    for (name, tp, grid) in [
        ("paper_2d", &paper, 129usize),
        ("paper_2d", &paper, 257),
        ("paper_2d", &paper, 513),
        ("3d", &three, 65),
        ("batch_reactor_4d", &reactor, 33),
    ] {
        let dim = tp.a().nrows();
        let opts = SolveOptions::on_grid(grid).unwrap();
        let prep = Arc::new(dp::prepare(tp, 0.3, &opts).unwrap());
        let sol = dp::solve_prepared(prep.clone(), 0.3, &opts).unwrap();
        eprintln!(
            "{name} grid {grid}^{dim}: V_0(0) = {:.9} over {stages} stages",
            sol.expected_cost
        );
        g.bench_with_input(
            BenchmarkId::new(
                format!("{name}_theta0.3"),
                format!("{grid}^{dim}_x{stages}stages"),
            ),
            &grid,
            |b, _| b.iter(|| dp::solve_prepared(prep.clone(), 0.3, &opts).unwrap()),
        );
    }
    g.finish();
}

fn sweep(c: &mut Criterion) {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let tp = &ncs.trigger;
    let target = Target::Plant(&ncs);
    let thetas: Vec<f64> = (0..=10).map(|i| (3 * i) as f64 / 100.0).collect();
    let opts = SolveOptions::default();
    let run = || {
        thetas
            .par_iter()
            .map(|&t| {
                let cmp = compare(&target, t, &PolicyId::STATE_AND_AGE, &opts).unwrap();
                let coarse = opts.with_grid((opts.grid() - 1) / 2 + 1).unwrap();
                let _ = dp::solve(tp, t, &coarse).unwrap();
                let total = |id| cmp.metrics(id).unwrap().total_cost;
                (total(PolicyId::Optimal), total(PolicyId::Voip))
            })
            .collect::<Vec<_>>()
    };
    let r = run();
    let (o, v) = r[10];
    eprintln!(
        "sweep: theta 0.3 optimal {o:.6}, voip {v:.6}, gap {:.2} %",
        100.0 * (v - o) / o
    );
    let mut g = c.benchmark_group("dp/sweep");
    g.sample_size(10);
    g.bench_function(format!("paper_11theta_grid{}", opts.grid()), |b| {
        b.iter(run)
    });
    g.finish();
}

criterion_group!(benches, stage, sweep);
criterion_main!(benches);
