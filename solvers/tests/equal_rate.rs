//! Equal rate: the matched rules meet the target rate, and no rule with
//! the optimum's rate costs less than the optimum (Lagrangian duality: the
//! optimum at θ minimises J + θ·rate).

use voi_solvers::equal_rate::{match_rate, RATE_TOL};
use voi_solvers::{compare, PolicyId, SolveOptions, Target};

#[test]
fn matched_rules_meet_the_optimum_rate_and_cost_no_less() {
    let ncs = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let target = Target::Plant(&ncs);
    let opts = SolveOptions::on_grid(33).unwrap();
    for theta in [0.03, 0.3] {
        let cmp = compare(&target, theta, &[PolicyId::Optimal, PolicyId::Voip], &opts).unwrap();
        let opt = cmp.metrics(PolicyId::Optimal).unwrap();
        // The optimum's own J at its rate, and the grid's resolution of it.
        let tol = (opt.total_cost - cmp.backward_cost(&target).unwrap()).abs();
        for id in [PolicyId::Voip, PolicyId::Aoi, PolicyId::AgeOptimal] {
            let m = match_rate(&target, &cmp, id, opt.rate, &opts)
                .unwrap()
                .unwrap_or_else(|| panic!("{} reaches the rate {}", id.name(), opt.rate));
            assert!(
                (m.rate() - opt.rate).abs() <= RATE_TOL * opt.rate * 1.0001,
                "{} θ = {theta}: rate {} against {}",
                id.name(),
                m.rate(),
                opt.rate
            );
            // The bracket holds the target: lo sends at least it, hi at most.
            assert!(m.lo.metrics.rate >= opt.rate * (1.0 - RATE_TOL));
            assert!(m.hi.metrics.rate <= opt.rate * (1.0 + RATE_TOL));
            assert!(
                m.lqg_cost() >= opt.lqg_cost - tol,
                "{} θ = {theta}: J {} below the optimum's {} − {tol}",
                id.name(),
                m.lqg_cost(),
                opt.lqg_cost
            );
            if id == PolicyId::Voip {
                // A continuous rate: one rule, found in a few valuations.
                assert!(m.is_single(), "VoIP matched by one θ′");
                assert!(m.evaluations <= 15, "{} valuations", m.evaluations);
                // The same rule valued on its own grids (prepared for its
                // θ′) has the same rate to the grid's resolution.
                let own = compare(&target, m.theta(), &[PolicyId::Voip], &opts)
                    .unwrap()
                    .metrics(PolicyId::Voip)
                    .unwrap();
                assert!(
                    (own.rate - opt.rate).abs() < 2e-3 * opt.rate,
                    "θ′ = {}: own-grid rate {} against {}",
                    m.theta(),
                    own.rate,
                    opt.rate
                );
            } else {
                // A stepped rate: the mixture's rate is the target exactly.
                assert!(
                    m.residual() <= 1e-12,
                    "{} residual {}",
                    id.name(),
                    m.residual()
                );
            }
        }
    }
}

#[test]
fn a_rate_out_of_reach_is_none() {
    let ncs = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let target = Target::Plant(&ncs);
    let opts = SolveOptions::on_grid(33).unwrap();
    let cmp = compare(&target, 0.1, &[PolicyId::Optimal, PolicyId::Voip], &opts).unwrap();
    // More than one send per step is beyond every rule.
    assert!(match_rate(&target, &cmp, PolicyId::Voip, 1.5, &opts)
        .unwrap()
        .is_none());
    assert!(match_rate(&target, &cmp, PolicyId::Aoi, 1.5, &opts)
        .unwrap()
        .is_none());
    // A policy without a price is refused.
    assert!(match_rate(&target, &cmp, PolicyId::periodic(2), 0.5, &opts).is_err());
}
