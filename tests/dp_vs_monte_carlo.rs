//! The DP's predictions of every policy agree with Monte Carlo of the same
//! policy within three standard errors (MODEL.md §8), on the paper preset
//! and on a scalar plant with Gaussian x_0.

use crate::common;
use crate::common::{assert_dp_matches_mc, compare_five, entries, scalar_system};
use voi::montecarlo::{run, McConfig};
use voi::NcsProblem;
use voi_solvers::{PolicyId, Rule, SolveOptions};

fn check(ncs: &NcsProblem, theta: f64, trials: usize, seed: u64) {
    let tp = &ncs.trigger;
    let opts = SolveOptions::default();
    let cmp = compare_five(ncs, theta);
    let mc = run(
        ncs,
        &entries(&cmp),
        &McConfig {
            trials,
            seed,
            trace_trial: None,
        },
    )
    .unwrap();
    assert_dp_matches_mc(&cmp, &mc.reports, "lossless");
    // The solve's value and the evaluation of its policy (on a grid
    // prepared afresh) agree to the discretisation level (they place the
    // switching surface differently: the solve where the interpolated VoI
    // is 0, the evaluation by bisection on the off-grid VoI).
    let sol = cmp.solution.as_ref().unwrap();
    let Some(Rule::Optimal(opt)) = cmp.get(PolicyId::Optimal).map(|c| &c.rule) else {
        panic!("no optimum")
    };
    let ev = voi_solvers::evaluate(tp, theta, opt, &opts).unwrap();
    assert!(
        (ev.cost - sol.expected_cost).abs() <= 1e-4 * sol.expected_cost.abs(),
        "solve {} vs evaluation {}",
        sol.expected_cost,
        ev.cost
    );
}

#[test]
fn paper_preset_dp_matches_monte_carlo() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    for theta in [0.06, 0.3] {
        check(&ncs, theta, 2000, 11);
    }
}

#[test]
fn scalar_plant_dp_matches_monte_carlo() {
    let ncs = NcsProblem::new(&scalar_system()).unwrap();
    for theta in [0.5, 3.0] {
        check(&ncs, theta, 4000, 5);
    }
}

/// A no-send set a few cells across on a coarse graded grid (θ = 0.002,
/// 17 nodes, grade 3; rate ≈ 0.78): where the set ends between two lines
/// along the first axis, the node lines alone put the send count 0.13–0.3 %
/// off (−7 se against these 40 000 trials); the sub-lines of the
/// evaluation (docs/graded.md) bring both rules' rates within 3 se.
#[test]
fn a_coarse_graded_grid_values_the_send_rate_of_a_small_no_send_set() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let opts = voi_solvers::SolveParams {
        grid: 17,
        grade: 3.0,
        ..Default::default()
    }
    .check()
    .unwrap();
    let theta = 0.002;
    let cmp = voi_solvers::compare(
        &voi_solvers::Target::Plant(&ncs),
        theta,
        &[PolicyId::Optimal, PolicyId::Voip],
        &opts,
    )
    .unwrap();
    let mc = run(
        &ncs,
        &entries(&cmp),
        &McConfig {
            trials: 40_000,
            seed: 8,
            trace_trial: None,
        },
    )
    .unwrap();
    for (c, rep) in cmp.results.iter().zip(&mc.reports) {
        common::within_3se(&format!("{} rate", rep.policy), c.metrics.rate, &rep.rate);
    }
}

/// Issue 28's standard at the default grid on the paper preset: every
/// policy's Ψ within 0.1 % and its rate and mse within 0.5 % of a Monte
/// Carlo of the same rule (the triggering problem with the
/// conditional-expectation stage cost, `voi_solvers::validate`), whose
/// standard error is below a third of each tolerance (asserted: a check
/// without that power would pass whatever the grid did).
#[test]
fn paper_preset_default_grid_is_within_a_tenth_of_a_percent() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let target = voi_solvers::Target::Plant(&ncs);
    let ids = [
        PolicyId::Optimal,
        PolicyId::Voip,
        PolicyId::Aoi,
        PolicyId::AgeOptimal,
    ];
    for theta in [0.03, 0.3] {
        let cmp = voi_solvers::compare(&target, theta, &ids, &SolveOptions::default()).unwrap();
        let cfg = McConfig {
            trials: 200_000,
            seed: 21,
            trace_trial: None,
        };
        let stop = std::sync::atomic::AtomicBool::new(false);
        let v = voi_solvers::validate(&target, &cmp, &cfg, &stop).unwrap();
        for p in &v.policies {
            for (what, a, tol) in [
                ("Ψ", &p.total_cost, 1e-3),
                ("rate", &p.rate, 5e-3),
                ("mse", &p.mse, 5e-3),
            ] {
                assert!(
                    a.se_relative() < tol / 3.0,
                    "θ {theta} {} {what}: se {:.2e} of the value, too weak for {tol}",
                    p.name,
                    a.se_relative()
                );
                assert!(
                    a.relative().abs() <= tol,
                    "θ {theta} {} {what}: DP {} against MC {} ± {} ({:+.3} %)",
                    p.name,
                    a.dp,
                    a.mc.mean,
                    a.mc.se,
                    100.0 * a.relative()
                );
            }
        }
    }
}
