//! The control-variate valuation of MODEL.md §11 against the plain
//! estimator on the same trials and against the grid's exact valuation:
//! the same mean (its paired difference within 3 se of zero, whatever V̂
//! is: the estimator is unbiased for any V̂), a smaller standard error, and
//! both within their stated errors of the grid (paper preset, whose grid
//! is verified exact at its default resolution: docs/validation.md; the
//! grid's own error there is its discretisation estimate d).

use std::sync::atomic::AtomicBool;
use voi::montecarlo::McConfig;
use voi::NcsProblem;
use voi_solvers::certify::{GridPenalty, Penalty};
use voi_solvers::control_variate::{cost, Expectation};
use voi_solvers::fitted::{fit, FitOptions};
use voi_solvers::{compare, discretisation_error, PolicyId, SolveOptions, Target};

/// V̂ = c·V*: a deliberately wrong value (an affine error), for the
/// unbiasedness check.
struct Scaled<'a>(&'a GridPenalty<'a>, f64);

impl Penalty for Scaled<'_> {
    fn value(&self, k: usize, y: &[f64]) -> f64 {
        self.1 * self.0.value(k, y)
    }
    fn rho(&self, k: usize, eta: &[f64]) -> f64 {
        self.1 * self.0.rho(k, eta)
    }
    fn e0(&self, k: usize) -> f64 {
        self.1 * self.0.e0(k)
    }
}

#[test]
fn the_control_variate_is_unbiased_and_cuts_the_standard_error() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let t = Target::Plant(&ncs);
    let tp = &ncs.trigger;
    let opts = SolveOptions::default();
    let cancel = AtomicBool::new(false);
    let theta = 0.3;
    let cmp = compare(&t, theta, &[PolicyId::Optimal, PolicyId::Voip], &opts).unwrap();
    let sol = cmp.solution.as_ref().unwrap();
    let d = discretisation_error(&t, theta, &opts, cmp.backward_cost(&t).unwrap())
        .unwrap()
        .error;
    // d is in Ψ per step; the estimates are triggering-problem totals.
    let d_total = d * ncs.steps();
    let grid_value = GridPenalty::new(tp, sol);
    let cfg = McConfig {
        trials: 4000,
        seed: 17,
        trace_trial: None,
    };
    for id in [PolicyId::Optimal, PolicyId::Voip] {
        let c = cmp.get(id).unwrap();
        let exact = c.evaluation.cost;
        let e = cost(
            tp,
            theta,
            c.rule.as_policy(),
            &grid_value,
            &cfg,
            Expectation::Inner(4),
            &cancel,
        )
        .unwrap();
        eprintln!(
            "{}: grid {exact:.5} (d {d_total:.1e}), plain {:.5} ± {:.1e}, cv {:.5} ± {:.1e}",
            id.label(),
            e.plain.mean,
            e.plain.se,
            e.cv.mean,
            e.cv.se
        );
        // Unbiased: the paired difference has mean zero.
        assert!(
            e.difference.mean.abs() <= 3.0 * e.difference.se,
            "{}: {:?}",
            id.label(),
            e.difference
        );
        // Smaller se (MODEL.md §11's check).
        assert!(
            e.cv.se < e.plain.se,
            "{}: {} vs {}",
            id.label(),
            e.cv.se,
            e.plain.se
        );
        // Both agree with the exact valuation within their errors.
        for (what, est) in [("plain", e.plain), ("cv", e.cv)] {
            assert!(
                (est.mean - exact).abs() <= 3.0 * est.se + d_total,
                "{} {what}: {} ± {} against the grid's {exact}",
                id.label(),
                est.mean,
                est.se
            );
        }
    }
    // Any V̂ keeps the estimate unbiased, a poor one only costs variance.
    let voip = cmp.get(PolicyId::Voip).unwrap();
    for scale in [0.0, 0.5, 3.0] {
        let bad = Scaled(&grid_value, scale);
        let e = cost(
            tp,
            theta,
            voip.rule.as_policy(),
            &bad,
            &cfg,
            Expectation::Inner(2),
            &cancel,
        )
        .unwrap();
        assert!(
            e.difference.mean.abs() <= 3.0 * e.difference.se.max(1e-12),
            "V̂ = {scale}·V*: {:?}",
            e.difference
        );
        if scale == 0.0 {
            // No control variate at all: the plain estimator itself.
            assert_eq!(e.cv, e.plain);
        }
    }
}

/// With the fitted value of MODEL.md §10 as V̂, whose Gaussian expectation
/// is in closed form, Ê_k is exact and no inner draw is needed: the same
/// mean as the plain estimator and the grid, a far smaller se.
#[test]
fn the_fitted_value_with_its_exact_expectation_is_a_strong_control_variate() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let t = Target::Plant(&ncs);
    let tp = &ncs.trigger;
    let opts = SolveOptions::default();
    let cancel = AtomicBool::new(false);
    let theta = 0.3;
    let cmp = compare(&t, theta, &[PolicyId::Optimal, PolicyId::Voip], &opts).unwrap();
    let d = discretisation_error(&t, theta, &opts, cmp.backward_cost(&t).unwrap())
        .unwrap()
        .error
        * ncs.steps();
    let values = std::sync::Arc::new(fit(tp, theta, &FitOptions::default(), &cancel).unwrap());
    let cfg = McConfig {
        trials: 4000,
        seed: 23,
        trace_trial: None,
    };
    let fitted_rule = values.policy();
    let rules: [(&str, &dyn voi::policy::Policy, Option<f64>); 2] = [
        (
            "voip",
            cmp.get(PolicyId::Voip).unwrap().rule.as_policy(),
            Some(cmp.get(PolicyId::Voip).unwrap().evaluation.cost),
        ),
        ("voi_fitted", &fitted_rule, None),
    ];
    for (name, rule, exact) in rules {
        let e = cost(
            tp,
            theta,
            rule,
            values.as_ref(),
            &cfg,
            Expectation::Exact,
            &cancel,
        )
        .unwrap();
        eprintln!(
            "{name}: plain {:.5} ± {:.1e}, cv {:.5} ± {:.1e}, grid {exact:?} (d {d:.1e})",
            e.plain.mean, e.plain.se, e.cv.mean, e.cv.se
        );
        assert!(
            e.difference.mean.abs() <= 3.0 * e.difference.se,
            "{name}: {:?}",
            e.difference
        );
        assert!(e.cv.se < e.plain.se, "{name}");
        if let Some(exact) = exact {
            assert!(
                (e.cv.mean - exact).abs() <= 3.0 * e.cv.se + d,
                "{name}: {} ± {} vs {exact}",
                e.cv.mean,
                e.cv.se
            );
        }
    }
}
