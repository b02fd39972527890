//! The tuned proxy (MODEL.md §10, `PolicyId::VoipTuned`): on the grid
//! presets of up to three states at every θ of the benchmark spec, its
//! exact cost is not below the optimum's (less the solve's discretisation
//! estimate) and no θ′ of an independent scan does better by more than
//! the scan's resolution (tuned ≤ VoIP and θ′ ≤ θ hold by construction and
//! are not tested); its search reports a θ′ inside a bracket of the stated
//! resolution; and its grid valuation, charged θ with its own threshold
//! θ′, agrees with a Monte Carlo of the same rule within three standard
//! errors.

use crate::common::{assert_dp_matches_mc, entries};
use voi::montecarlo::{run, McConfig};
use voi::NcsProblem;
use voi_solvers::{compare, discretisation_error, tuned, PolicyId, SolveParams, Target};

fn check(preset: &str, grid: usize, grade: f64, thetas: &[f64]) {
    let ncs = NcsProblem::new(&voi::preset(preset).unwrap()).unwrap();
    let t = Target::Plant(&ncs);
    let opts = SolveParams {
        grid,
        grade,
        ..SolveParams::default()
    }
    .check()
    .unwrap();
    let ids = [PolicyId::Optimal, PolicyId::Voip, PolicyId::VoipTuned];
    for &theta in thetas {
        let cmp = compare(&t, theta, &ids, &opts).unwrap();
        let opt = cmp.metrics(PolicyId::Optimal).unwrap().total_cost;
        let voip = cmp.metrics(PolicyId::Voip).unwrap().total_cost;
        let c = cmp.get(PolicyId::VoipTuned).unwrap();
        let tuned = c.metrics.total_cost;
        let d = discretisation_error(&t, theta, &opts, cmp.backward_cost(&t).unwrap())
            .unwrap()
            .error;
        // No estimate (the half-resolution grid is too coarse for the
        // boxes): the tuned cost must then not fall below the optimum's.
        let d = if d.is_nan() { 0.0 } else { d };
        eprintln!(
            "{preset} θ = {theta}: optimal {opt:.6} tuned {tuned:.6} voip {voip:.6} (disc {d:.2e}), θ′/θ = {:.3}",
            c.tuned.unwrap().threshold / theta
        );
        assert!(
            tuned >= opt - d,
            "{preset} θ = {theta}: {tuned} below the optimum {opt} by more than {d}"
        );
        // The search found the best θ′: an independent dense scan of θ′/θ
        // over [1/64, 1] (25 log-spaced points, spacing 1.19 in θ′ against the
        // search's final bracket of 1.1), each valued exactly on the same grids,
        // finds nothing cheaper than the tuned cost by more than the cost's
        // change between the scan's neighbours at its minimum (the scan's
        // own resolution). A search that stopped early, or at θ′ = θ, fails.
        let prep = voi_solvers::dp::prepare(&ncs.trigger, theta, &opts).unwrap();
        let scan: Vec<f64> = (0..25)
            .map(|i| {
                let ratio = tuned::MIN_RATIO.powf(1.0 - i as f64 / 24.0);
                let rule = voi::policy::Voip::tuned(&ncs.trigger, theta * ratio).unwrap();
                let ev = voi_solvers::dp::evaluate_prepared(&prep, theta, &rule, &opts).unwrap();
                t.metrics(theta, &ev).total_cost
            })
            .collect();
        let (i, best) = scan
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let step = [i.saturating_sub(1), (i + 1).min(24)]
            .iter()
            .map(|&j| (scan[j] - best).abs())
            .fold(0.0, f64::max);
        assert!(
            tuned <= best + step,
            "{preset} θ = {theta}: tuned {tuned} above the scan's best {best} (θ′/θ = {:.4}) by more than {step}",
            tuned::MIN_RATIO.powf(1.0 - i as f64 / 24.0)
        );
        // And the scan at θ′ = θ is VoIP itself (the same valuation).
        assert!(
            (scan[24] - voip).abs() <= 1e-12 * voip.abs(),
            "{} vs {voip}",
            scan[24]
        );
        let s = c.tuned.unwrap();
        let (lo, hi) = s.bracket;
        assert!(lo <= s.threshold * (1.0 + 1e-12) && s.threshold <= hi * (1.0 + 1e-12));
        assert!(
            hi / lo <= tuned::RESOLUTION * (1.0 + 1e-9),
            "bracket {lo}..{hi}"
        );
        assert!(s.evaluations > 0);
    }
}

#[test]
fn tuned_proxy_lies_between_the_optimum_and_voip_on_paper() {
    check("paper", 65, 0.0, &[0.01, 0.03, 0.06, 0.1, 0.15, 0.2, 0.3]);
}

#[test]
fn tuned_proxy_lies_between_the_optimum_and_voip_on_the_double_integrator() {
    check(
        "double_integrator",
        65,
        3.0,
        &[0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05],
    );
}

#[test]
fn tuned_proxy_lies_between_the_optimum_and_voip_on_the_dc_motor() {
    check("dc_motor", 17, 3.0, &[0.001, 0.003, 0.01, 0.03, 0.1]);
}

#[test]
fn tuned_valuation_agrees_with_monte_carlo() {
    // Charged θ = 0.3 with its own threshold θ′ < θ: the path of the
    // valuation the other proxies do not take.
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let opts = SolveParams::default().check().unwrap();
    let cmp = compare(
        &Target::Plant(&ncs),
        0.3,
        &[PolicyId::Voip, PolicyId::VoipTuned],
        &opts,
    )
    .unwrap();
    let s = cmp.get(PolicyId::VoipTuned).unwrap().tuned.unwrap();
    assert!(s.threshold < 0.3, "the tuned rule is not VoIP here: {s:?}");
    let mc = run(
        &ncs,
        &entries(&cmp),
        &McConfig {
            trials: 40_000,
            seed: 12,
            trace_trial: None,
        },
    )
    .unwrap();
    assert_dp_matches_mc(&cmp, &mc.reports, "tuned");
}

#[test]
fn the_monte_carlo_search_finds_a_threshold_the_grid_values_near_the_grids() {
    // The search beyond the grid (paired Monte Carlo over θ′), run where a
    // grid exists: the θ′ it finds, valued exactly on the grid, removes
    // most of VoIP's gap, as the grid's own search does (paper, θ = 0.3:
    // VoIP 18.4 % above the optimum, the grid-tuned rule 0.16 %).
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let t = Target::Plant(&ncs);
    let theta = 0.3;
    let opts = SolveParams::default().check().unwrap();
    let cmp = compare(&t, theta, &[PolicyId::Optimal, PolicyId::Voip], &opts).unwrap();
    let opt = cmp.metrics(PolicyId::Optimal).unwrap().total_cost;
    let voip = cmp.metrics(PolicyId::Voip).unwrap().total_cost;
    let cfg = McConfig {
        trials: 4000,
        seed: 3,
        trace_trial: None,
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let channel = voi::montecarlo::Channel::constant(ncs.system.delay());
    let found = tuned::tune_mc(&ncs, theta, &channel, &cfg, &stop).unwrap();
    let ev = voi_solvers::evaluate(&ncs.trigger, theta, &found.rule, &opts).unwrap();
    let exact = t.metrics(theta, &ev).total_cost;
    eprintln!(
        "θ′ = {:.4} by Monte Carlo: exact cost {exact:.6} (optimum {opt:.6}, VoIP {voip:.6})",
        found.search.threshold
    );
    assert!(found.search.threshold < theta);
    assert!(
        exact - opt <= 0.1 * (voip - opt),
        "removes only {:.0} % of VoIP's gap",
        100.0 * (voip - exact) / (voip - opt)
    );
}

#[test]
fn beyond_the_grid_simulate_tunes_by_monte_carlo_and_beats_voip() {
    // mass_chain_3 (n = 6): the same trials for both rules (paired).
    let ncs = NcsProblem::new(&voi::preset("mass_chain_3").unwrap()).unwrap();
    let channel = voi::montecarlo::Channel::constant(ncs.system.delay());
    let cfg = McConfig {
        trials: 10_000,
        seed: 9,
        trace_trial: None,
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let run = |id: PolicyId| {
        let opts = voi_solvers::simulate::rule_options(
            &ncs.trigger,
            id,
            1.0,
            SolveParams::default(),
            None,
            None,
        )
        .unwrap();
        voi_solvers::simulate::simulate_policy(&ncs, id, 1.0, &channel, &cfg, &opts, &stop, None)
            .unwrap()
    };
    let (v, tu) = (run(PolicyId::Voip), run(PolicyId::VoipTuned));
    let th = tu.threshold.unwrap();
    assert!(th > 0.0 && th < 1.0, "θ′ = {th}");
    assert_eq!(tu.report.policy, "voip_tuned");
    assert!(
        tu.report.total_cost.mean < v.report.total_cost.mean,
        "tuned {:?} against VoIP {:?}",
        tu.report.total_cost,
        v.report.total_cost
    );
}
