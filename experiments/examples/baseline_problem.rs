//! The Rust side of the NumPy comparison (`benches/compare.sh`): writes
//! the paper problem of the default sweep as `problem.npz` for the NumPy
//! baseline, times the same backward induction and the same Monte Carlo
//! here, and prints the figures as JSON.
//!
//! `cargo run --release -p voi-experiments --example baseline_problem -- OUT.npz [REPEATS]`

use ndarray::{Array1, Array2, Array3};
use ndarray_npy::NpzWriter;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;
use voi::linalg::Matrix;
use voi::montecarlo::{plant_steps, run, Entry, McConfig};
use voi::policy::Voip;
use voi_solvers::dp::{self, SolveOptions};

fn mat(m: &Matrix) -> Array2<f64> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)])
}

fn stack(ms: &[Matrix]) -> Array3<f64> {
    let (r, c) = (ms[0].nrows(), ms[0].ncols());
    Array3::from_shape_fn((ms.len(), r, c), |(k, i, j)| ms[k][(i, j)])
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = args
        .first()
        .expect("usage: baseline_problem OUT.npz [REPEATS]");
    let repeats: usize = args
        .get(1)
        .map_or(5, |r| r.parse().expect("REPEATS: an integer"));
    let ncs = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let tp = &ncs.trigger;
    let thetas: Vec<f64> = (0..=10).map(|i| (3 * i) as f64 / 100.0).collect();
    let opts = SolveOptions::default();
    let preps: Vec<Arc<dp::Prepared>> = thetas
        .iter()
        .map(|&t| Arc::new(dp::prepare(tp, t, &opts).unwrap()))
        .collect();
    let n = tp.n();
    let k_stages = tp.stages();
    // Per θ and stage: the half-widths of the grid of G_k, k = 0..=K.
    let halves = Array3::from_shape_fn((thetas.len(), k_stages + 1, n), |(t, k, i)| {
        preps[t].grids[k].grid.half[i]
    });
    let p0 = &preps[0];
    let a_t = Array2::from_shape_fn((n, n), |(i, j)| p0.a_tilde[i * n + j]);
    let m_t = Array3::from_shape_fn((k_stages, n, n), |(k, i, j)| p0.m(k)[i * n + j]);
    let noisy = Array1::from_iter(p0.whitening.noisy.iter().map(|&b| b as u8));
    // The backward induction of the sweep: solves on prepared grids.
    let solve_all = || -> Vec<f64> {
        thetas
            .par_iter()
            .zip(&preps)
            .map(|(&t, p)| {
                dp::solve_prepared(p.clone(), t, &opts)
                    .unwrap()
                    .expected_cost
            })
            .collect()
    };
    let costs = solve_all();
    let dp_times: Vec<f64> = (0..repeats)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(solve_all());
            s.elapsed().as_secs_f64()
        })
        .collect();
    // Monte Carlo: VoIP at θ = 0.3, 1000 trials.
    let theta_mc = 0.3;
    let voip = Voip::new(tp, theta_mc).unwrap();
    let cfg = McConfig {
        trials: 1000,
        seed: 1,
        trace_trial: None,
    };
    let entries = [Entry {
        policy: &voip,
        theta: theta_mc,
    }];
    let mc = run(&ncs, &entries, &cfg).unwrap();
    let mc_times: Vec<f64> = (0..repeats)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(run(&ncs, &entries, &cfg).unwrap());
            s.elapsed().as_secs_f64()
        })
        .collect();
    let sys = &ncs.system;
    let weights: Vec<Matrix> = (0..k_stages).map(|k| tp.m(k).clone()).collect();
    let mut npz = NpzWriter::new(std::fs::File::create(out).expect("cannot create OUT.npz"));
    let mut add = |name: &str, a: ndarray::ArrayD<f64>| npz.add_array(name, &a).unwrap();
    add("a_tilde", a_t.into_dyn());
    add("m_tilde", m_t.into_dyn());
    add("halves", halves.into_dyn());
    add("thetas", Array1::from(thetas.clone()).into_dyn());
    add("rust_cost", Array1::from(costs.clone()).into_dyn());
    add("nodes", Array1::from(vec![opts.grid() as f64]).into_dyn());
    add("A", mat(sys.a()).into_dyn());
    add("B", mat(sys.b()).into_dyn());
    add("W", mat(sys.w()).into_dyn());
    add("Q", mat(sys.q()).into_dyn());
    add("R", mat(sys.r()).into_dyn());
    add("Qf", mat(sys.qf()).into_dyn());
    add("R0", mat(sys.r0()).into_dyn());
    add("L", stack(&ncs.lqg.l).into_dyn());
    add("M", stack(&weights).into_dyn());
    add(
        "delay_horizon",
        Array1::from(vec![sys.delay() as f64, sys.horizon() as f64]).into_dyn(),
    );
    npz.add_array("noisy", &noisy).unwrap();
    npz.finish().unwrap();
    let r = &mc.reports[0];
    println!(
        "{}",
        serde_json::json!({
            "dp_seconds": median(dp_times),
            "dp_cost": costs,
            "mc_seconds": median(mc_times),
            "mc_plant_steps": plant_steps(&ncs, cfg.trials, 1),
            "mc_total_cost": r.total_cost.mean,
            "mc_total_cost_se": r.total_cost.se,
            "mc_theta": theta_mc,
            "threads": rayon::current_num_threads(),
        })
    );
}
