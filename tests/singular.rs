//! Plants with fewer inputs than states: singular stage weights M_k
//! (MODEL.md §5b, docs/singular.md). The DP's predictions of the optimum
//! and of the proxy agree with Monte Carlo of the same rules, the optimum
//! is below the proxy at every θ, the result converges in grid and box,
//! and an almost singular weight tends to the singular result.

mod common;
use common::{assert_dp_matches_mc, entries};
use voi::montecarlo::{run, McConfig};
use voi::problem::TriggerSpec;
use voi::NcsProblem;
use voi_solvers::{compare, dp, PolicyId, SolveOptions, Target};

const TWO: [PolicyId; 2] = [PolicyId::Optimal, PolicyId::Voip];

/// An unstable rotation with one input (ρ(A) ≈ 1.04), B = [0; 1].
fn rotation() -> voi::System {
    voi::config::parse_system(
        r#"
[system]
A = [[0.9671, -0.3894], [0.3894, 0.9671]]
B = [[0.0], [1.0]]
W = [[0.01, 0.0], [0.0, 0.01]]
Q = [[1.0, 0.0], [0.0, 1.0]]
R = [[1.0]]
delay = 2
horizon = 80
"#,
    )
    .unwrap()
}

fn dp_matches_mc(sys: &voi::System, theta: f64, grid: usize, trials: usize, what: &str) {
    let ncs = NcsProblem::new(sys).unwrap();
    let opts = SolveOptions::on_grid(grid).unwrap();
    let cmp = compare(&Target::Plant(&ncs), theta, &TWO, &opts).unwrap();
    let sol = cmp.solution.as_ref().unwrap();
    assert!(
        sol.prep.singular.iter().any(|&s| s),
        "{what}: some stage weight is singular"
    );
    let mass = sol.box_mass().unwrap();
    assert!(
        mass.value_bound <= 1e-3 * sol.expected_cost,
        "{what}: the box can move V_0 by {} (mass near the edge {})",
        mass.value_bound,
        mass.total
    );
    let mc = run(
        &ncs,
        &entries(&cmp),
        &McConfig {
            trials,
            seed: 11,
            trace_trial: None,
        },
    )
    .unwrap();
    assert_dp_matches_mc(&cmp, &mc.reports, &format!("{what}, θ = {theta}"));
    let (o, v) = (
        cmp.metrics(PolicyId::Optimal).unwrap().total_cost,
        cmp.metrics(PolicyId::Voip).unwrap().total_cost,
    );
    assert!(
        o < v,
        "{what}, θ = {theta}: optimum {o} not below the proxy {v}"
    );
}

#[test]
fn double_integrator_dp_matches_monte_carlo() {
    let sys = voi::preset("double_integrator").unwrap();
    assert!(sys.m() < sys.n(), "fewer inputs than states");
    for theta in [0.05, 0.15] {
        dp_matches_mc(&sys, theta, 129, 4000, "double integrator");
    }
}

#[test]
fn single_input_rotation_dp_matches_monte_carlo() {
    dp_matches_mc(&rotation(), 0.1, 97, 4000, "rotation");
}

/// Qf = 0 makes the last stage weight zero (L_T = 0, so Γ_T = 0): the
/// paper's plant then has definite weights and one zero weight.
#[test]
fn a_zero_stage_weight_is_accepted() {
    let mut spec = voi::model::paper_spec();
    spec.qf = Some(vec![vec![0.0, 0.0], vec![0.0, 0.0]]);
    let sys = spec.check().unwrap();
    let ncs = NcsProblem::new(&sys).unwrap();
    let last = ncs.trigger.m(ncs.trigger.stages() - 1);
    assert!(voi::linalg::fro(last) == 0.0, "M_(K-1) = 0");
    dp_matches_mc(&sys, 0.15, 65, 2000, "paper with Qf = 0");
}

#[test]
fn the_optimum_is_below_the_proxy_at_every_theta() {
    let ncs = NcsProblem::new(&voi::preset("double_integrator").unwrap()).unwrap();
    let opts = SolveOptions::on_grid(33).unwrap();
    for i in 1..=10 {
        let theta = 0.03 * i as f64;
        let cmp = compare(&Target::Plant(&ncs), theta, &TWO, &opts).unwrap();
        let (o, v) = (
            cmp.metrics(PolicyId::Optimal).unwrap().total_cost,
            cmp.metrics(PolicyId::Voip).unwrap().total_cost,
        );
        assert!(o < v, "θ = {theta}: optimum {o} vs proxy {v}");
    }
}

/// The optimal cost converges as the grid is refined (the change halves
/// at least with each doubling) and does not move with a wider box.
#[test]
fn the_result_converges_in_grid_and_box() {
    let tp = NcsProblem::new(&voi::preset("double_integrator").unwrap())
        .unwrap()
        .trigger;
    let theta = 0.15;
    let cost = |o: &SolveOptions| dp::solve(&tp, theta, o).unwrap().expected_cost;
    let c: Vec<f64> = [33, 65, 129]
        .iter()
        .map(|&g| cost(&SolveOptions::on_grid(g).unwrap()))
        .collect();
    let (d1, d2) = ((c[1] - c[0]).abs(), (c[2] - c[1]).abs());
    assert!(d2 < 0.5 * d1, "grid: {c:?}");
    let base = SolveOptions::on_grid(65).unwrap();
    let wide = base.with_larger_box(1.5).unwrap();
    let (b, w) = (cost(&base), cost(&wide));
    assert!((b - w).abs() <= d1, "box: {b} vs {w} (grid change {d1})");
}

/// M_ε = M + ε vv' (v spanning null(M)) tends to the singular result:
/// the optimal cost changes by O(ε).
#[test]
fn an_almost_singular_weight_tends_to_the_singular_result() {
    let problem = |eps: f64| {
        TriggerSpec {
            a: vec![vec![1.0, 0.1], vec![0.0, 1.0]],
            w: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
            m: vec![vec![1.0, 0.0], vec![0.0, eps]],
            stages: 40,
            eta0_cov: None,
        }
        .check()
        .unwrap()
    };
    let opts = SolveOptions::on_grid(65).unwrap();
    let v = |eps: f64| dp::solve(&problem(eps), 2.0, &opts).unwrap().expected_cost;
    let v0 = v(0.0);
    let d: Vec<f64> = [1e-7, 1e-8, 1e-9]
        .iter()
        .map(|&e| (v(e) - v0).abs())
        .collect();
    assert!(d[0] < 1e-4 * v0, "ε = 1e-7: {} vs {v0}", d[0]);
    assert!(d[1] <= d[0] && d[2] <= d[1], "not decreasing: {d:?}");
}

/// A weight that leaves a direction unseen by every stage is refused with
/// the reason (the reduction of MODEL.md §5b is not implemented).
#[test]
fn an_unseen_direction_is_refused() {
    let tp = TriggerSpec {
        a: vec![vec![1.1, 0.0], vec![0.0, 0.9]],
        w: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        m: vec![vec![1.0, 0.0], vec![0.0, 0.0]],
        stages: 10,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    let e = dp::solve(&tp, 1.0, &SolveOptions::on_grid(17).unwrap()).unwrap_err();
    assert!(e.to_string().contains("unobservable"), "{e}");
}
