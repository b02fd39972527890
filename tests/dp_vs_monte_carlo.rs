//! The DP's predictions of every policy agree with Monte Carlo of the same
//! policy within three standard errors (MODEL.md §8), on the paper preset
//! and on a scalar plant with Gaussian x_0.

mod common;
use common::{scalar_system, within_3se};
use voi::montecarlo::{run, Entry, McConfig};
use voi::policy::{Aoi, Periodic, Policy, Voip};
use voi::NcsProblem;
use voi_solvers::{age, dp, SolveOptions};

fn check(ncs: &NcsProblem, theta: f64, trials: usize, seed: u64) {
    let tp = &ncs.trigger;
    let opts = SolveOptions::default();
    let sol = dp::solve(tp, theta, &opts).unwrap();
    let opt = sol.policy();
    let voip = Voip::new(tp, theta).unwrap();
    let aoi = Aoi::new(tp, theta).unwrap();
    let per = Periodic::new(3, 1).unwrap();
    let (_, age_opt) = age::age_optimal(tp, theta).unwrap();
    let policies: Vec<&dyn Policy> = vec![&opt, &voip, &aoi, &per, &age_opt];
    let entries: Vec<Entry> = policies
        .iter()
        .map(|p| Entry { policy: *p, theta })
        .collect();
    let mc = run(
        ncs,
        &entries,
        &McConfig {
            trials,
            seed,
            trace_trial: None,
        },
    )
    .unwrap();
    let mut checks = Vec::new();
    for (p, rep) in policies.iter().zip(&mc.reports) {
        let ev = dp::evaluate(tp, theta, *p, &opts).unwrap();
        let m = ncs.metrics(theta, ev.cost, ev.sends, ev.mse_part);
        eprintln!(
            "theta {theta} {:>12}: DP psi {:.6} rate {:.5} mse {:.6} | MC psi {:.6}±{:.1e} rate {:.5}±{:.1e} mse {:.6}±{:.1e}",
            rep.policy, m.total_cost, m.rate, m.mse, rep.total_cost.mean, rep.total_cost.se,
            rep.rate.mean, rep.rate.se, rep.mse.mean, rep.mse.se
        );
        checks.push((
            format!("{} total cost", rep.policy),
            m.total_cost,
            rep.total_cost,
        ));
        checks.push((format!("{} rate", rep.policy), m.rate, rep.rate));
        checks.push((format!("{} mse", rep.policy), m.mse, rep.mse));
        checks.push((format!("{} lqg", rep.policy), m.lqg_cost, rep.lqg_cost));
    }
    for (what, dp, mc) in &checks {
        within_3se(what, *dp, mc);
    }
    // The solve's value and the evaluation of its policy agree to the
    // discretisation level (they place the switching surface differently:
    // the solve where the interpolated VoI is 0, the evaluation by
    // bisection on the off-grid VoI).
    let ev = dp::evaluate(tp, theta, &opt, &opts).unwrap();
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
