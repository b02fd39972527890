//! The grid's valuation of the optimum, the paper's proxy (VoIP) and the
//! AoI rule against a Monte Carlo of the same rules on a preset
//! ([`voi_solvers::validate`]: the triggering problem with the
//! conditional-expectation stage cost, common random numbers): DP,
//! MC ± se, z = (DP − MC)/se and the relative error for the total cost
//! Ψ, the rate and the mse per step, and each gap to the optimum, paired
//! (the tables of docs/validation.md).
//!
//! `cargo run --release -p voi-solvers --example dp_vs_mc -- PRESET THETA
//! GRID [MARGIN] [TRIALS] [GRADE] [BOX_SCALE] [SEED]` (defaults: the
//! solver's margin, 4000 trials, grade 0 = uniform grids (docs/graded.md),
//! box scale 1 (a larger value widens every box by that factor, keeping
//! the nodes per axis), seed 7; the constant-delay channel of the preset).
//! One seed is one draw: compare several before reading a 2-se gap.

use std::sync::atomic::AtomicBool;
use voi::montecarlo::McConfig;
use voi_solvers::{compare, validate, PolicyId, SolveParams, Target};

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
    let ids = [PolicyId::Optimal, PolicyId::Voip, PolicyId::Aoi];
    let start = std::time::Instant::now();
    let cmp = compare(&Target::Plant(&ncs), theta, &ids, &opts).unwrap();
    let solved = start.elapsed().as_secs_f64();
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
    let target = Target::Plant(&ncs);
    let start = std::time::Instant::now();
    let v = validate(&target, &cmp, &cfg, &AtomicBool::new(false)).unwrap();
    println!(
        "Monte Carlo of the triggering problem (conditional-expectation stage cost, common random \
         numbers): {:.1} s",
        start.elapsed().as_secs_f64()
    );
    println!(
        "policy | Ψ: DP / MC ± se (z, rel) | rate: DP / MC ± se (z, rel) | mse: DP / MC ± se (z, rel)"
    );
    let cell = |a: &voi_solvers::validate::Agreement| {
        format!(
            "{:.6} / {:.6} ± {:.6} ({:+.1}, {:+.3} %)",
            a.dp,
            a.mc.mean,
            a.mc.se,
            a.z(),
            100.0 * a.relative()
        )
    };
    for p in &v.policies {
        println!(
            "{} | {} | {} | {}",
            p.name,
            cell(&p.total_cost),
            cell(&p.rate),
            cell(&p.mse)
        );
    }
    for p in v.policies.iter().skip(1) {
        let g = p.gap.as_ref().unwrap();
        println!(
            "gap {} − {}: DP {:.6} / MC {:.6} ± {:.6} (paired; z {:+.1})",
            p.name,
            v.policies[0].name,
            g.dp,
            g.mc.mean,
            g.mc.se,
            g.z()
        );
    }
    if let (Some(sol), Some(opt)) = (&cmp.solution, v.get(PolicyId::Optimal)) {
        let psi = target.cost_of(sol.expected_cost);
        let mc = opt.total_cost.mc;
        println!(
            "(DP values are the exact evaluation of each rule's decisions; the optimum's Ψ of the \
             backward pass itself, dp_solve's optimal_cost: {psi:.6}, z {:+.1}, {:+.3} %)",
            (psi - mc.mean) / mc.se,
            100.0 * (psi - mc.mean) / mc.mean
        );
    }
    println!(
        "largest |z| {:.2}; se of Ψ at most {:.4} % of Ψ",
        v.max_abs_z(),
        100.0 * v.max_se_relative()
    );
}
