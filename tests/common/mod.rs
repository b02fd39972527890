//! Helpers shared by the integration tests.
#![allow(dead_code)]

use voi::montecarlo::Estimate;

/// |dp − mc| within three Monte Carlo standard errors (plus a hair for
/// deterministic quantities whose standard error is zero).
pub fn within_3se(what: &str, dp: f64, mc: &Estimate) {
    let tol = 3.0 * mc.se + 1e-9 * dp.abs().max(1e-12);
    assert!(
        (dp - mc.mean).abs() <= tol,
        "{what}: DP {dp} vs MC {} ± {} (diff {:.3} se)",
        mc.mean,
        mc.se,
        (dp - mc.mean).abs() / mc.se
    );
}

/// A scalar plant with a Gaussian initial state and delay 1.
pub fn scalar_system() -> voi::System {
    voi::config::parse_system(
        r#"
[system]
A = [[1.1]]
B = [[1.0]]
W = [[1.0]]
Q = [[1.0]]
R = [[1.0]]
R0 = [[0.5]]
delay = 1
horizon = 40
"#,
    )
    .unwrap()
}

/// The DP's Ψ, rate, mse and LQG cost of each compared policy against its
/// Monte Carlo report (`reports` in the comparison's order), within three
/// standard errors (MODEL.md §8).
pub fn assert_dp_matches_mc(
    cmp: &voi_solvers::Comparison,
    reports: &[voi::montecarlo::PolicyReport],
    what: &str,
) {
    assert_eq!(
        cmp.results.len(),
        reports.len(),
        "{what}: one report a policy"
    );
    let theta = cmp.theta;
    for (c, rep) in cmp.results.iter().zip(reports) {
        let m = c.metrics;
        assert_eq!(
            c.rule.as_policy().name(),
            rep.policy,
            "{what}: report order"
        );
        eprintln!(
            "{what} theta {theta} {:>12}: DP psi {:.6} rate {:.5} mse {:.6} | MC psi {:.6}±{:.1e} rate {:.5}±{:.1e} mse {:.6}±{:.1e}",
            rep.policy, m.total_cost, m.rate, m.mse, rep.total_cost.mean, rep.total_cost.se,
            rep.rate.mean, rep.rate.se, rep.mse.mean, rep.mse.se
        );
        within_3se(
            &format!("{what} {} total cost", rep.policy),
            m.total_cost,
            &rep.total_cost,
        );
        within_3se(&format!("{what} {} rate", rep.policy), m.rate, &rep.rate);
        within_3se(&format!("{what} {} mse", rep.policy), m.mse, &rep.mse);
        within_3se(
            &format!("{what} {} lqg", rep.policy),
            m.lqg_cost,
            &rep.lqg_cost,
        );
    }
}

/// The five policies the DP-versus-Monte-Carlo tests compare: the
/// optimum, VoIP, AoI, periodic (period 3, offset 1) and age-optimal.
pub const FIVE: [voi_solvers::PolicyId; 5] = [
    voi_solvers::PolicyId::Optimal,
    voi_solvers::PolicyId::Voip,
    voi_solvers::PolicyId::Aoi,
    voi_solvers::PolicyId::Periodic {
        period: 3,
        offset: 1,
    },
    voi_solvers::PolicyId::AgeOptimal,
];

/// The [`FIVE`] policies compared on a plant at θ (default grid).
pub fn compare_five(ncs: &voi::NcsProblem, theta: f64) -> voi_solvers::Comparison {
    voi_solvers::compare(
        &voi_solvers::Target::Plant(ncs),
        theta,
        &FIVE,
        &voi_solvers::SolveOptions::default(),
    )
    .unwrap()
}

/// Monte Carlo entries of every compared policy at the comparison's θ.
pub fn entries(cmp: &voi_solvers::Comparison) -> Vec<voi::montecarlo::Entry<'_>> {
    cmp.results
        .iter()
        .map(|c| voi::montecarlo::Entry {
            policy: c.rule.as_policy(),
            theta: cmp.theta,
        })
        .collect()
}
