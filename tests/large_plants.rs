//! The plants beyond the grid's four dimensions (`mass_chain_3`, n = 6;
//! `mass_chain_6`, n = 12): the grid solver refuses them by name, and the
//! exact valuation of the schedule-only policies (a covariance recursion
//! over the schedule, no grid) agrees with Monte Carlo of the same rules
//! within three standard errors in every figure (MODEL.md §8) — the
//! simulator's generic path above `voi::fixed::FIXED_MAX` checked against
//! an independent method.

use crate::common::{assert_dp_matches_mc, entries};
use voi::montecarlo::{run, McConfig};
use voi::NcsProblem;
use voi_solvers::report::Mode;
use voi_solvers::{compare, plan, Model, PolicyId, SolveOptions, SolveParams, SolverError, Target};

#[test]
fn the_grid_solver_refuses_plants_beyond_four_states() {
    for (name, n) in [("mass_chain_3", 6), ("mass_chain_6", 12)] {
        let model = Model::Plant(NcsProblem::new(&voi::preset(name).unwrap()).unwrap());
        let mode = Mode::FiniteHorizon { box_check: true };
        let e = plan(&model, &[1.0], SolveParams::default(), None, None, mode).unwrap_err();
        assert_eq!(
            e,
            SolverError::DimensionTooLarge { dim: n, max: 4 },
            "{name}"
        );
    }
}

#[test]
fn schedule_policies_on_large_plants_agree_with_monte_carlo() {
    let ids = [
        PolicyId::Aoi,
        PolicyId::AgeOptimal,
        PolicyId::Periodic {
            period: 3,
            offset: 1,
        },
        PolicyId::Always,
        PolicyId::Never,
    ];
    for (name, seed) in [("mass_chain_3", 5), ("mass_chain_6", 6)] {
        let ncs = NcsProblem::new(&voi::preset(name).unwrap()).unwrap();
        let theta = 1.0;
        let cmp = compare(&Target::Plant(&ncs), theta, &ids, &SolveOptions::default()).unwrap();
        // The θ-driven rules send at all, and not always.
        for id in [PolicyId::Aoi, PolicyId::AgeOptimal] {
            let rate = cmp.metrics(id).unwrap().rate;
            assert!(
                rate > 0.0 && rate < 1.0,
                "{name} {}: rate {rate}",
                id.label()
            );
        }
        let mc = run(
            &ncs,
            &entries(&cmp),
            &McConfig {
                trials: 20_000,
                seed,
                trace_trial: None,
            },
        )
        .unwrap();
        assert_dp_matches_mc(&cmp, &mc.reports, name);
    }
}
