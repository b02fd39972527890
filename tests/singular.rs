//! Plants with fewer inputs than states: singular stage weights M_k
//! (MODEL.md §5b, docs/singular.md). The DP's predictions of the optimum
//! and of the proxy agree with Monte Carlo of the same rules, the optimum
//! is below the proxy at every θ, the result converges in grid and box,
//! and an almost singular weight tends to the singular result.

use crate::common;
use crate::common::{assert_dp_matches_mc, entries};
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
    let opts = SolveOptions::on_grid(grid).unwrap();
    dp_matches_mc_on(sys, theta, &opts, trials, what);
}

fn dp_matches_mc_on(
    sys: &voi::System,
    theta: f64,
    opts: &SolveOptions,
    trials: usize,
    what: &str,
) -> voi_solvers::Comparison {
    let ncs = NcsProblem::new(sys).unwrap();
    let cmp = compare(&Target::Plant(&ncs), theta, &TWO, opts).unwrap();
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
    cmp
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

/// A chain of three states with one input at its end (x₁ ← x₂ ← x₃ ← u)
/// and noise on every state: a singular weight with a two-axis strip.
fn chain() -> voi::System {
    voi::config::parse_system(
        r#"
[system]
A = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 0.95]]
B = [[0.0], [0.0], [1.0]]
W = [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]
Q = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
R = [[1.0]]
delay = 2
horizon = 60
"#,
    )
    .unwrap()
}

/// On a graded grid the boxes of the singular stages hold the error of a
/// pilot Monte Carlo of VoIP, and a strip of two or more axes is turned
/// onto that error's principal axes (docs/graded.md): the one-input
/// rotation (a one-axis strip) and the three-state chain (a two-axis
/// strip) agree with 20 000 Monte Carlo trials (the chain's Ψ and mse are
/// 2 se from it, within 0.7 %, at grids 25 to 41 alike), and their strip
/// axes are graded.
#[test]
fn piloted_graded_grids_match_monte_carlo() {
    let params = |grid| voi_solvers::SolveParams {
        grid,
        grade: 3.0,
        ..Default::default()
    };
    for (sys, theta, grid, what) in [
        (rotation(), 0.1, 49, "rotation, graded"),
        (chain(), 0.05, 33, "chain, graded"),
    ] {
        let opts = params(grid).check().unwrap();
        let cmp = dp_matches_mc_on(&sys, theta, &opts, 20000, what);
        let g = &cmp.solution.as_ref().unwrap().prep.grid(0).grid;
        let graded = (0..g.dim)
            .filter(|&a| g.grade[a] > 0.0 && g.cell_width(a, g.nodes / 2) < g.cell_width(a, 0))
            .count();
        assert_eq!(
            graded, g.dim,
            "{what}: every axis graded (the strip to the pilot's error): {:?}",
            g.grade
        );
    }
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

/// M_ε = M + ε vv' (v spanning null(M)) tends to the singular result
/// across the switch from the box rule to the strip (the whitened weight's
/// condition number 1/ε against `STRIP_CONDITION`; ε from 0.1 to 1e-8, so
/// both sides are solved, and each on the side its condition says), and every
/// one lies in [v_0 − δ, v_0 + ε·N + δ]: M_ε ⪰ M, so V(ε) ≥ v_0, the
/// singular optimum; and V(ε) is at most the cost under M_ε of the ε = 0
/// optimum, v_0 + ε E Σ (1 − δ_k)(v'η_k)², which its mse part N (weight
/// I ⪰ vv') bounds; δ is the grid's own error (|v_0 at 65 nodes − v_0 at
/// 33|). A box rule that sized a wrong box near
/// the switch, or a strip taken for definite, breaks it.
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
    let theta = 2.0;
    let solve = |eps: f64, grid: usize| {
        dp::solve(&problem(eps), theta, &SolveOptions::on_grid(grid).unwrap()).unwrap()
    };
    let s0 = solve(0.0, 65);
    let v0 = s0.expected_cost;
    let delta = (v0 - solve(0.0, 33).expected_cost).abs();
    // N ≥ E Σ (1 − δ_k)(v'η_k)² under the ε = 0 optimum: its mse part
    // (the abstract problem's mse weight is I ⪰ vv').
    let n_energy = s0
        .evaluate(&SolveOptions::on_grid(65).unwrap())
        .unwrap()
        .mse_part;
    let mut paths = [false; 2];
    for eps in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8] {
        // The whitened weight is diag(1, ε): definite iff ε > 1/condition.
        let singular = eps <= 1.0 / voi_solvers::dp::STRIP_CONDITION;
        paths[usize::from(singular)] = true;
        let sol = solve(eps, 65);
        assert_eq!(
            sol.prep.singular.iter().any(|&x| x),
            singular,
            "ε = {eps}: solved as {} (the switch is at condition {})",
            if singular { "definite" } else { "singular" },
            voi_solvers::dp::STRIP_CONDITION
        );
        let v = sol.expected_cost;
        assert!(
            v >= v0 - delta && v <= v0 + eps * n_energy + delta,
            "ε = {eps}: V {v} outside [{}, {}] (v_0 {v0}, N {n_energy}, δ {delta})",
            v0 - delta,
            v0 + eps * n_energy + delta
        );
    }
    assert_eq!(paths, [true, true], "both sides of the switch are tried");
}

/// A plant with a mode that neither the input nor the cost reaches
/// (x₂ is driven by x₁, costs nothing and never feeds back): (A, M_k) is
/// unobservable, and MODEL.md §5b's exact reduction solves it on a 1-D
/// grid. The mse still charges x₂ (E = (A^τ)'A^τ sees it), which the
/// reduction's forward pass adds; DP and Monte Carlo agree on Ψ, rate and
/// mse of every compared policy.
fn uncontrolled_mode() -> voi::System {
    voi::config::parse_system(
        r#"
[system]
A = [[1.05, 0.0], [0.3, 0.8]]
B = [[1.0], [0.0]]
W = [[0.01, 0.004], [0.004, 0.02]]
Q = [[1.0, 0.0], [0.0, 0.0]]
R = [[1.0]]
delay = 2
horizon = 60
"#,
    )
    .unwrap()
}

#[test]
fn an_unseen_direction_is_reduced_and_matches_monte_carlo() {
    let sys = uncontrolled_mode();
    let ncs = NcsProblem::new(&sys).unwrap();
    let opts = SolveOptions::on_grid(257).unwrap();
    let five = common::FIVE;
    for theta in [0.02, 0.08] {
        let cmp = compare(&Target::Plant(&ncs), theta, &five, &opts).unwrap();
        let sol = cmp.solution.as_ref().unwrap();
        assert_eq!(sol.prep.dim(), 1, "the grid has the seen dimension only");
        assert_eq!(sol.prep.state_dim(), 2);
        assert!(sol.prep.unseen.is_some());
        let mc = run(
            &ncs,
            &entries(&cmp),
            &McConfig {
                trials: 6000,
                seed: 5,
                trace_trial: None,
            },
        )
        .unwrap();
        assert_dp_matches_mc(
            &cmp,
            &mc.reports,
            &format!("uncontrolled mode, θ = {theta}"),
        );
    }
}

/// Fewer dimensions, same answer: a 2-D problem whose second coordinate
/// no weight sees (A lower triangular, M = diag(1, 0), correlated noise)
/// has the cost and sends of the 1-D problem of its first coordinate, for
/// the optimum and for VoIP; its mse adds E Σ (1−δ_k)η₂², which a direct
/// simulation of the 2-D error under the same decisions estimates.
#[test]
fn the_reduction_gives_the_lower_dimensional_answer() {
    let two = TriggerSpec {
        a: vec![vec![1.1, 0.0], vec![0.5, 0.9]],
        w: vec![vec![1.0, 0.3], vec![0.3, 2.0]],
        m: vec![vec![1.0, 0.0], vec![0.0, 0.0]],
        stages: 30,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    let one = TriggerSpec {
        a: vec![vec![1.1]],
        w: vec![vec![1.0]],
        m: vec![vec![1.0]],
        stages: 30,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    let opts = SolveOptions::on_grid(513).unwrap();
    let theta = 3.0;
    let pols = [PolicyId::Optimal, PolicyId::Voip];
    let c2 = compare(&Target::Abstract(&two), theta, &pols, &opts).unwrap();
    let c1 = compare(&Target::Abstract(&one), theta, &pols, &opts).unwrap();
    assert_eq!(c2.solution.as_ref().unwrap().prep.dim(), 1);
    for p in pols {
        let (a, b) = (c2.get(p).unwrap().evaluation, c1.get(p).unwrap().evaluation);
        for (what, x, y) in [("cost", a.cost, b.cost), ("sends", a.sends, b.sends)] {
            assert!(
                (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                "{}: {what} {x} (2-D, reduced) vs {y} (1-D)",
                p.name()
            );
        }
        // The mse's second coordinate by simulation of the 2-D error
        // under the policy's own decisions (η₀ = 0).
        let policy = c2.get(p).unwrap().rule.as_policy();
        let (mean, se) = simulate_mse(&two, policy, 100_000, 3);
        let dp = a.mse_part;
        eprintln!(
            "{}: DP mse {dp:.4}, simulated {mean:.4} ± {se:.4}",
            p.name()
        );
        assert!(
            (dp - mean).abs() <= 3.0 * se,
            "{}: DP mse {dp} vs simulated {mean} ± {se}",
            p.name()
        );
        assert!(dp > b.mse_part, "the unseen coordinate adds to the mse");
    }
}

/// E Σ_k (1−δ_k)|η_k|² of a 2-D trigger problem (η₀ = 0) under `policy`:
/// (mean, standard error) over `trials` runs.
fn simulate_mse(
    tp: &voi::problem::TriggerProblem,
    policy: &dyn voi::policy::Policy,
    trials: usize,
    seed: u64,
) -> (f64, f64) {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let a = tp.a();
    let w = tp.w();
    // Cholesky of the 2×2 noise covariance.
    let l11 = w[(0, 0)].sqrt();
    let l21 = w[(1, 0)] / l11;
    let l22 = (w[(1, 1)] - l21 * l21).sqrt();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let normal = |rng: &mut rand::rngs::StdRng| -> f64 { StandardNormal.sample(rng) };
    let (mut sum, mut sq) = (0.0, 0.0);
    for _ in 0..trials {
        let mut eta = [0.0f64; 2];
        let mut total = 0.0;
        for k in 0..tp.stages() {
            let send = policy.decide(&voi::policy::SensorView {
                k,
                eta: &eta,
                since_send: None,
            });
            if !send {
                total += eta[0] * eta[0] + eta[1] * eta[1];
            }
            let next = if send {
                [0.0, 0.0]
            } else {
                [
                    a[(0, 0)] * eta[0] + a[(0, 1)] * eta[1],
                    a[(1, 0)] * eta[0] + a[(1, 1)] * eta[1],
                ]
            };
            let (z1, z2) = (normal(&mut rng), normal(&mut rng));
            eta = [next[0] + l11 * z1, next[1] + l21 * z1 + l22 * z2];
        }
        sum += total;
        sq += total * total;
    }
    let n = trials as f64;
    let mean = sum / n;
    (mean, ((sq / n - mean * mean) / (n - 1.0)).sqrt())
}

/// Every stage weight zero: nothing to solve, said so.
#[test]
fn all_zero_weights_are_refused_with_the_reason() {
    let tp = TriggerSpec {
        a: vec![vec![1.1, 0.0], vec![0.0, 0.9]],
        w: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        m: vec![vec![0.0, 0.0], vec![0.0, 0.0]],
        stages: 10,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    let e = dp::solve(&tp, 1.0, &SolveOptions::on_grid(17).unwrap()).unwrap_err();
    assert!(
        e.to_string().contains("every stage weight M_k is zero"),
        "{e}"
    );
}
