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

/// The DP's Ψ, rate, mse and LQG cost of each policy (exact evaluation on
/// `ncs`'s triggering problem) against its Monte Carlo report, within
/// three standard errors (MODEL.md §8).
pub fn assert_dp_matches_mc(
    ncs: &voi::NcsProblem,
    theta: f64,
    policies: &[&dyn voi::policy::Policy],
    reports: &[voi::montecarlo::PolicyReport],
    what: &str,
) {
    let opts = voi_solvers::SolveOptions::default();
    for (p, rep) in policies.iter().zip(reports) {
        let ev = voi_solvers::evaluate(&ncs.trigger, theta, *p, &opts).unwrap();
        let m = ncs.metrics(theta, ev.cost, ev.sends, ev.mse_part);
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

/// The five policies the DP-versus-Monte-Carlo tests compare, built for
/// one triggering problem and θ: the optimum, VoIP, AoI, periodic (period
/// 3, offset 1) and age-optimal.
pub struct FivePolicies {
    pub solution: voi_solvers::Solution,
    pub optimal: voi_solvers::ExactVoi,
    pub voip: voi::policy::Voip,
    pub aoi: voi::policy::Aoi,
    pub periodic: voi::policy::Periodic,
    pub age_optimal: voi_solvers::age::FixedSchedule,
}

impl FivePolicies {
    pub fn new(tp: &voi::TriggerProblem, theta: f64) -> FivePolicies {
        let solution =
            voi_solvers::dp::solve(tp, theta, &voi_solvers::SolveOptions::default()).unwrap();
        FivePolicies {
            optimal: solution.policy(),
            solution,
            voip: voi::policy::Voip::new(tp, theta).unwrap(),
            aoi: voi::policy::Aoi::new(tp, theta).unwrap(),
            periodic: voi::policy::Periodic::new(3, 1).unwrap(),
            age_optimal: voi_solvers::age::age_optimal(tp, theta).unwrap().1,
        }
    }
    pub fn list(&self) -> Vec<&dyn voi::policy::Policy> {
        vec![
            &self.optimal,
            &self.voip,
            &self.aoi,
            &self.periodic,
            &self.age_optimal,
        ]
    }
}
