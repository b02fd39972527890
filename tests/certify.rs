//! The fitted VoI trigger and the information-relaxation bound (MODEL.md
//! §10) against the exact optimum where a grid holds the problem.
//!
//! Expected values come from the exact DP (the optimum of the grid, with
//! its discretisation estimate d) and from the bound's invariant (with the
//! optimum's own value as penalty every path gives V*_0), never from the
//! method itself. The tolerances: the bound is a Monte Carlo mean, so "at
//! or below the optimum" is bound ≤ optimum + 3 se + d; the 2 % and 0.5 %
//! are the accuracy targets, loosened by d.

use std::sync::atomic::AtomicBool;
use voi::montecarlo::{Estimate, McConfig};
use voi::NcsProblem;
use voi_solvers::certify::{certify, lower_bound_trials, CertifyOptions, GridPenalty};
use voi_solvers::{compare, discretisation_error, PolicyId, SolveParams, Target};

fn options(grid: usize, grade: f64) -> voi_solvers::SolveOptions {
    SolveParams {
        grid,
        grade,
        ..SolveParams::default()
    }
    .check()
    .unwrap()
}

/// At every θ: the bound at or below the optimum and within 2 % of it;
/// the fitted trigger, valued exactly on the optimum's grids, within
/// 0.5 % of it; the certified interval [bound, best] holds the optimum;
/// the tuned proxy lies between the optimum and VoIP.
fn check(preset: &str, grid: usize, grade: f64, thetas: &[f64]) {
    let ncs = NcsProblem::new(&voi::preset(preset).unwrap()).unwrap();
    let t = Target::Plant(&ncs);
    let opts = options(grid, grade);
    let cancel = AtomicBool::new(false);
    for &theta in thetas {
        let ids = [PolicyId::Optimal, PolicyId::VoiFitted];
        let cmp = compare(&t, theta, &ids, &opts).unwrap();
        let opt = cmp.metrics(PolicyId::Optimal).unwrap().total_cost;
        let fitted = cmp.metrics(PolicyId::VoiFitted).unwrap().total_cost;
        let d = discretisation_error(&t, theta, &opts, cmp.backward_cost(&t).unwrap())
            .unwrap()
            .error;
        let d = if d.is_nan() { 0.0 } else { d.abs() };
        let c = certify(&t, theta, &CertifyOptions::default(), &cancel).unwrap();
        let (lb, se) = (c.lower_bound, c.lower_bound_se);
        eprintln!(
            "{preset} θ = {theta}: optimum {opt:.6} (d {d:.1e}), bound {lb:.6} ± {se:.1e} ({:+.3} %), fitted {:+.4} %, best {} {:+.3} %",
            100.0 * (lb / opt - 1.0),
            100.0 * (fitted / opt - 1.0),
            c.best,
            100.0 * c.width_relative
        );
        assert!(se > 0.0 && se.is_finite());
        assert!(
            lb <= opt + 3.0 * se + d,
            "{preset} θ = {theta}: bound {lb} ± {se} above the optimum {opt} (d {d})"
        );
        assert!(
            lb >= 0.98 * opt - d,
            "{preset} θ = {theta}: bound {lb} more than 2 % below the optimum {opt}"
        );
        assert!(
            fitted <= 1.005 * opt + d,
            "{preset} θ = {theta}: fitted trigger {fitted} more than 0.5 % above {opt}"
        );
        assert!(fitted >= opt - d, "{preset} θ = {theta}: {fitted} < {opt}");
        // Every implementable policy's cost is at least the bound (each
        // within its own and the bound's error).
        for p in &c.policies {
            assert!(
                p.cost >= lb - 3.0 * (p.gap_se + se),
                "{preset} θ = {theta}: {} costs {} below the bound {lb}",
                p.label,
                p.cost
            );
        }
        let best = c.policies.iter().find(|p| p.label == c.best).unwrap();
        assert!(best.cost >= opt - 3.0 * best.cost_se - d);
        // The tuned proxy (its θ′ by Monte Carlo here, valued on the
        // bound's trials) between the optimum and VoIP: each within 3 se
        // (of its own cost; of the two gaps, taken as independent, which
        // only widens the test for these paired figures).
        let of = |name: &str| c.policies.iter().find(|p| p.name == name).unwrap();
        let (tuned, voip) = (of("voip_tuned"), of("voip"));
        assert!(
            tuned.cost >= opt - 3.0 * tuned.cost_se - d,
            "{preset} θ = {theta}: tuned {} below the optimum {opt}",
            tuned.cost
        );
        assert!(
            tuned.gap <= voip.gap + 3.0 * tuned.gap_se.hypot(voip.gap_se),
            "{preset} θ = {theta}: tuned {} above VoIP {}",
            tuned.cost,
            voip.cost
        );
    }
}

// The default suite checks three θ per plant (the ends and the middle of
// the benchmark range); every θ of the benchmark spec, and the four-state
// plants, in the ignored sweep below.
const PAPER: [f64; 7] = [0.01, 0.03, 0.06, 0.1, 0.15, 0.2, 0.3];
const DOUBLE_INTEGRATOR: [f64; 7] = [0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05];
const DC_MOTOR: [f64; 5] = [0.001, 0.003, 0.01, 0.03, 0.1];

#[test]
fn bound_and_fitted_trigger_on_paper() {
    check("paper", 65, 0.0, &[0.01, 0.1, 0.3]);
}

#[test]
fn bound_and_fitted_trigger_on_the_double_integrator() {
    check("double_integrator", 65, 3.0, &[0.001, 0.01, 0.05]);
}

#[test]
fn bound_and_fitted_trigger_on_the_dc_motor() {
    check("dc_motor", 33, 3.0, &[0.001, 0.01, 0.1]);
}

/// Every θ of the benchmark spec on every preset, the four-state ones
/// included (about 9 min on two cores, so not in the default run):
/// `cargo test --release --test all certify:: -- --ignored`.
#[test]
#[ignore]
fn bound_and_fitted_trigger_on_every_preset_every_theta() {
    check("paper", 65, 0.0, &PAPER);
    check("double_integrator", 65, 3.0, &DOUBLE_INTEGRATOR);
    check("dc_motor", 33, 3.0, &DC_MOTOR);
    check("batch_reactor", 21, 3.0, &[0.01, 0.03, 0.1, 0.3, 1.0]);
    check("cart_pole", 21, 3.0, &[0.001, 0.003, 0.01, 0.03]);
}

/// With the grid's own V as penalty the bound is the optimum: every path's
/// inner minimum telescopes to V_0 (MODEL.md §10), so the mean agrees with
/// the grid's E V_0 within 3 se plus the grid's own discretisation error,
/// and the per-path spread collapses: far below the spread of the optimal
/// policy's own per-path cost on the same paths.
#[test]
fn bound_with_the_optimums_own_value_is_the_optimum() {
    for (preset, grid, grade, theta) in [
        ("paper", 65, 0.0, 0.1),
        ("paper", 65, 0.0, 0.3),
        ("dc_motor", 33, 3.0, 0.01),
    ] {
        let ncs = NcsProblem::new(&voi::preset(preset).unwrap()).unwrap();
        let t = Target::Plant(&ncs);
        let problem = &ncs.trigger;
        let opts = options(grid, grade);
        let sol = voi_solvers::solve(problem, theta, &opts).unwrap();
        let d = discretisation_error(&t, theta, &opts, t.cost_of(sol.expected_cost))
            .unwrap()
            .error
            .abs()
            * ncs.steps();
        let cfg = McConfig {
            trials: 2000,
            seed: 5,
            trace_trial: None,
        };
        let cancel = AtomicBool::new(false);
        let penalty = GridPenalty::new(problem, &sol);
        let xs = lower_bound_trials(problem, theta, &penalty, &cfg, &cancel).unwrap();
        let bound = Estimate::of(&xs);
        let policy = sol.policy();
        let run = voi::montecarlo::trigger::run(
            problem,
            &[voi::montecarlo::Entry {
                policy: &policy,
                theta,
            }],
            &cfg,
            &cancel,
        )
        .unwrap();
        let raw = run.estimate(0, |x| x[0]);
        let sd = |e: &Estimate| e.se * (cfg.trials as f64).sqrt();
        eprintln!(
            "{preset} θ = {theta}: E V_0 {:.6} (d {d:.1e}), bound {:.6} ± {:.1e} (sd {:.2e}), the optimum's own cost sd {:.2e}",
            sol.expected_cost,
            bound.mean,
            bound.se,
            sd(&bound),
            sd(&raw)
        );
        assert!(
            (bound.mean - sol.expected_cost).abs() <= 3.0 * bound.se + d,
            "{preset} θ = {theta}: bound {} ± {} against E V_0 {}",
            bound.mean,
            bound.se,
            sol.expected_cost
        );
        assert!(
            sd(&bound) < 0.05 * sd(&raw),
            "{preset} θ = {theta}: the spread did not collapse: {} against {}",
            sd(&bound),
            sd(&raw)
        );
    }
}

/// An interval is an interval: at few trials the best policy's estimated
/// gap over the bound lies within its noise (or below zero), and the run
/// says "unresolved", never "certified"; the 95 % confidence interval it
/// gives instead holds the exact optimum of the grid (paper preset, whose
/// grid is verified: docs/validation.md). At the default 4000 trials the
/// interval is resolved.
#[test]
fn few_trials_give_an_unresolved_interval_whose_confidence_holds_the_optimum() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let t = Target::Plant(&ncs);
    let cancel = AtomicBool::new(false);
    let theta = 1.0;
    let opts = options(65, 0.0);
    let cmp = compare(&t, theta, &[PolicyId::Optimal], &opts).unwrap();
    let opt = cmp.metrics(PolicyId::Optimal).unwrap().total_cost;
    let d = discretisation_error(&t, theta, &opts, cmp.backward_cost(&t).unwrap())
        .unwrap()
        .error;
    for (trials, want) in [(100, "unresolved"), (4000, "certified")] {
        let o = CertifyOptions {
            trials,
            ..CertifyOptions::default()
        };
        let c = certify(&t, theta, &o, &cancel).unwrap();
        let gap = c.width_relative * c.lower_bound;
        let gap_se = c.width_relative_se * c.lower_bound;
        // The status follows from the figures it is reported with.
        assert_eq!(
            c.interval == "certified",
            gap > voi_solvers::certify::RESOLVED_SE * gap_se
        );
        assert_eq!(c.interval, want, "{trials} trials: gap {gap} ± {gap_se}");
        let [lo, hi] = c.confidence;
        assert!(lo <= c.lower_bound && hi >= c.lower_bound * (1.0 + c.width_relative));
        assert!(
            lo - d <= opt && opt <= hi + d,
            "{trials} trials: optimum {opt} (d {d}) outside [{lo}, {hi}]"
        );
    }
}
