//! The grid's valuation of the optimum and of the paper's proxy (VoIP)
//! against a Monte Carlo of the same rules on a preset: DP, MC ± se and
//! z = (DP − MC)/se for the total cost Ψ, the rate and the mse per step
//! (the convergence tables of docs/presets.md).
//!
//! `cargo run --release -p voi-solvers --example dp_vs_mc -- PRESET THETA
//! GRID [MARGIN] [TRIALS] [GRADE] [BOX_SCALE] [SEED]` (defaults: the
//! solver's margin, 4000 trials, grade 0 = uniform grids (docs/graded.md),
//! box scale 1 (a larger value widens every box by that factor, keeping
//! the nodes per axis), seed 7; the constant-delay channel of the preset).
//! One seed is one draw: compare several before reading a 2-se gap.

use std::sync::atomic::AtomicBool;
use voi::montecarlo::{Channel, McConfig};
use voi_solvers::{compare, PolicyId, SolveParams, Target};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "arguments: PRESET THETA GRID [MARGIN] [TRIALS] [GRADE] [BOX_SCALE] [SEED]";
    let name = args.first().expect(usage);
    let num = |i: usize| -> Option<f64> { args.get(i).map(|s| s.parse().expect(usage)) };
    let theta = num(1).expect(usage);
    let grid = num(2).expect(usage) as usize;
    let defaults = SolveParams::default();
    let opts = SolveParams {
        grid,
        margin: num(3).unwrap_or(defaults.margin),
        grade: num(5).unwrap_or(0.0),
        box_scale: num(6).unwrap_or(1.0),
        ..defaults
    }
    .check()
    .unwrap();
    let trials = num(4).map_or(4000, |t| t as usize);
    let seed = num(7).map_or(7, |s| s as u64);
    let system = voi::preset(name).unwrap();
    let ncs = voi::NcsProblem::new(&system).unwrap();
    let ids = [PolicyId::Optimal, PolicyId::Voip];
    let start = std::time::Instant::now();
    let cmp = compare(&Target::Plant(&ncs), theta, &ids, &opts).unwrap();
    let solved = start.elapsed().as_secs_f64();
    let channel = Channel::constant(system.delay());
    let cfg = McConfig {
        trials,
        seed,
        trace_trial: None,
    };
    println!(
        "{name}, theta = {theta}, grid {grid}, margin {}, grade {}, box scale {}: solve and \
         valuation {solved:.1} s; Monte Carlo {trials} trials, seed {seed}",
        opts.margin(),
        opts.grade(),
        opts.box_scale()
    );
    if let Some(sol) = cmp.solution.as_ref() {
        let g = &sol.prep.grid(0).grid;
        let f = |v: &[f64], p: usize| {
            v.iter()
                .map(|x| format!("{x:.prec$}", prec = p))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "stage 0: box half-widths [{}], grades [{}]{}",
            f(&g.half, 1),
            f(&g.grade, 2),
            if sol.prep.piloted {
                " (sized by the pilot)"
            } else {
                ""
            }
        );
    }
    if let Some(b) = cmp.solution.as_ref().and_then(|s| s.box_mass().ok()) {
        println!(
            "mass near or beyond the box edge under the optimum: {:.1e} stage-visits",
            b.total
        );
    }
    println!("policy | Ψ: DP / MC ± se (z) | rate: DP / MC ± se (z) | mse: DP / MC ± se (z)");
    let mut backward = None;
    for id in ids {
        let m = cmp.metrics(id).unwrap();
        let sim = voi_solvers::simulate::simulate_policy(
            &ncs,
            id,
            theta,
            &channel,
            &cfg,
            &opts,
            &AtomicBool::new(false),
        )
        .unwrap();
        let r = &sim.report;
        if id == PolicyId::Optimal {
            if let Some(sol) = &cmp.solution {
                let psi = Target::Plant(&ncs).cost_of(sol.expected_cost);
                backward = Some((psi, (psi - r.total_cost.mean) / r.total_cost.se));
            }
        }
        let cell = |dp: f64, mean: f64, se: f64| {
            format!("{dp:.5} / {mean:.5} ± {se:.5} ({:+.1})", (dp - mean) / se)
        };
        println!(
            "{} | {} | {} | {}",
            id.name(),
            cell(m.total_cost, r.total_cost.mean, r.total_cost.se),
            cell(m.rate, r.rate.mean, r.rate.se),
            cell(m.mse, r.mse.mean, r.mse.se)
        );
    }
    if let Some((psi, z)) = backward {
        println!(
            "(the rows' DP values are the exact evaluation of each rule's decisions; the optimum's Ψ \
             of the backward pass itself, dp_solve's optimal_cost: {psi:.4}, z {z:+.1})"
        );
    }
}
