//! The public oracles of MODEL.md §8 for the solver crate.

use voi::problem::{TriggerProblem, TriggerSpec};
use voi::NcsProblem;
use voi_solvers::{age, dp, stationary, SolveOptions, SolveParams, SolverError};

fn scalar(a: f64, m: f64, stages: i64) -> TriggerProblem {
    TriggerSpec {
        a: vec![vec![a]],
        w: vec![vec![1.0]],
        m: vec![vec![m]],
        stages,
        eta0_cov: None,
    }
    .check()
    .unwrap()
}

fn planar(stages: i64) -> TriggerProblem {
    TriggerSpec {
        a: vec![vec![1.1, 0.2], vec![0.0, 0.9]],
        w: vec![vec![1.0, 0.3], vec![0.3, 0.5]],
        m: vec![vec![1.0, 0.2], vec![0.2, 0.6]],
        stages,
        eta0_cov: None,
    }
    .check()
    .unwrap()
}

fn opts(grid: usize) -> SolveOptions {
    SolveOptions::on_grid(grid).unwrap()
}

#[test]
fn negative_theta_always_sends() {
    for tp in [scalar(1.2, 1.0, 8), planar(6)] {
        let theta = -0.7;
        let sol = dp::solve(&tp, theta, &opts(65)).unwrap();
        let k_stages = tp.stages();
        assert!((sol.expected_cost - k_stages as f64 * theta).abs() < 1e-12);
        for k in 0..k_stages {
            let t = sol.stage_tables(k);
            let want = (k_stages - k) as f64 * theta;
            assert!(t.v.iter().all(|v| (v - want).abs() < 1e-12), "stage {k}");
            assert!(t.decision.iter().all(|&d| d == 1));
        }
    }
}

/// Never-send closed form: S_k = M + A'S_{k+1}A, s_k = s_{k+1} + tr(S_{k+1}W).
fn never_send_value(tp: &TriggerProblem) -> (Vec<voi::linalg::Matrix>, Vec<f64>) {
    let k_stages = tp.stages();
    let n = tp.n();
    let mut s = vec![voi::linalg::Matrix::zeros(n, n); k_stages + 1];
    let mut c = vec![0.0; k_stages + 1];
    for k in (0..k_stages).rev() {
        s[k] = tp.m(k) + tp.a().transpose() * &s[k + 1] * tp.a();
        c[k] = c[k + 1] + voi::linalg::trace_prod(&s[k + 1], tp.w());
    }
    (s, c)
}

#[test]
fn large_theta_never_sends_and_matches_the_closed_form() {
    // θ = 5000 is far above any cost η reaches within the horizon (the
    // chance is below 1e-12), so the optimum is never to send.
    for (tp, grid) in [(scalar(0.9, 1.0, 10), 1025), (planar(8), 513)] {
        let theta = 5000.0;
        let sol = dp::solve(&tp, theta, &opts(grid)).unwrap();
        let (s, c) = never_send_value(&tp);
        assert!(
            (sol.expected_cost - c[0]).abs() < 1e-6 * c[0],
            "{} vs {}",
            sol.expected_cost,
            c[0]
        );
        // Near the origin the value is the never-send quadratic.
        let p = &sol.prep;
        for k in [0, tp.stages() / 2] {
            let t = sol.stage_tables(k);
            let sg = p.grid(k);
            let sk =
                voi::linalg::to_row_major(&(p.whitening.s.transpose() * &s[k] * &p.whitening.s));
            for idx in 0..sg.grid.total {
                let xi = sg.point(idx);
                if xi.iter().map(|x| x * x).sum::<f64>() > 9.0 {
                    continue;
                }
                let want = voi::linalg::quad_form(&sk, xi) + c[k];
                assert!(
                    (t.v[idx] - want).abs() < 1e-6 * want,
                    "k {k}: {} vs {want}",
                    t.v[idx]
                );
                assert_eq!(t.decision[idx], 0);
            }
        }
    }
}

#[test]
fn value_is_even_and_rho_nonnegative_in_one_dimension() {
    let tp = scalar(1.2, 1.0, 30);
    let sol = dp::solve(&tp, 2.0, &opts(129)).unwrap();
    for k in 0..tp.stages() {
        let t = sol.stage_tables(k);
        let n = t.v.len();
        for j in 0..n {
            let scale = t.v[j].abs().max(1.0);
            assert!(
                (t.v[j] - t.v[n - 1 - j]).abs() <= 1e-12 * scale,
                "V_{k} not even"
            );
            assert!(t.rho[j] >= -1e-12 * scale, "rho_{k}[{j}] = {}", t.rho[j]);
            assert_eq!(t.decision[j], t.decision[n - 1 - j]);
        }
        // A symmetric threshold policy: sends exactly outside an interval.
        let c = (n - 1) / 2;
        let first = (c..n).find(|&j| t.decision[j] == 1).unwrap();
        assert!((first..n).all(|j| t.decision[j] == 1));
        assert!((c..first).all(|j| t.decision[j] == 0));
    }
}

#[test]
fn value_is_even_and_rho_checked_in_two_dimensions() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let sol = dp::solve(&ncs.trigger, 0.3, &opts(65)).unwrap();
    let mut min_rho = f64::INFINITY;
    for k in 0..ncs.trigger.stages() {
        let t = sol.stage_tables(k);
        let n = t.v.len();
        for j in 0..n {
            let scale = t.v[j].abs().max(1.0);
            assert!((t.v[j] - t.v[n - 1 - j]).abs() <= 1e-12 * scale);
            min_rho = min_rho.min(t.rho[j] / scale);
        }
    }
    eprintln!("paper preset, theta 0.3: min over nodes and stages of rho/|V| = {min_rho:e}");
    assert!(min_rho >= -1e-12, "rho < 0 found: {min_rho}");
}

#[test]
fn optimal_is_below_every_evaluated_policy_and_monotone_in_theta() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let tp = &ncs.trigger;
    let o = opts(65);
    let mut last: Option<(f64, f64)> = None;
    for theta in [0.0, 0.05, 0.1, 0.2, 0.4] {
        let sol = dp::solve(tp, theta, &o).unwrap();
        let opt = sol.expected_cost;
        let rate = sol.evaluate(&o).unwrap().sends;
        let tol = 1e-4 * opt.abs().max(1e-9);
        let voip = voi::policy::Voip::new(tp, theta).unwrap();
        let aoi = voi::policy::Aoi::new(tp, theta).unwrap();
        let per = voi::policy::Periodic::new(3, 0).unwrap();
        for p in [&voip as &dyn voi::policy::Policy, &aoi, &per] {
            let ev = voi_solvers::evaluate(tp, theta, p, &o).unwrap();
            assert!(
                opt <= ev.cost + tol,
                "theta {theta}: optimal {opt} > {} {}",
                p.name(),
                ev.cost
            );
        }
        let (age_ev, _) = age::age_optimal(tp, theta).unwrap();
        assert!(opt <= age_ev.cost + tol);
        // Age-optimal is the best schedule-only policy: below AoI and periodic.
        let aoi_ev = voi_solvers::evaluate(tp, theta, &aoi, &o).unwrap();
        assert!(age_ev.cost <= aoi_ev.cost + 1e-12);
        if let Some((c0, r0)) = last {
            assert!(opt >= c0 - 1e-12, "cost not monotone");
            assert!(rate <= r0 + 1e-9, "rate not monotone");
        }
        last = Some((opt, rate));
    }
}

#[test]
fn stationary_matches_a_long_finite_horizon() {
    let tp = scalar(1.2, 1.0, 400);
    let o = opts(129);
    let st = stationary::solve_stationary(&tp, 2.0, &o, 1e-10, 100_000).unwrap();
    assert!(st.lower <= st.average_cost && st.average_cost <= st.upper);
    let fin = dp::solve(&tp, 2.0, &o).unwrap();
    let per_stage = fin.expected_cost / tp.stages() as f64;
    assert!(
        (per_stage - st.average_cost).abs() < 0.01 * st.average_cost,
        "{per_stage} vs {}",
        st.average_cost
    );
    // The stationary threshold lies where the finite-horizon policy switches
    // in the middle of the horizon.
    let thr = st.threshold.unwrap();
    let t = fin.stage_tables(200);
    let sg = fin.prep.grid(200);
    let c = (sg.grid.nodes - 1) / 2;
    let first = (c..sg.grid.nodes).find(|&j| t.decision[j] == 1).unwrap();
    let (lo, hi) = (sg.point(first - 1)[0], sg.point(first)[0]);
    assert!(
        lo - 1e-3 <= thr && thr <= hi + 1e-3,
        "threshold {thr} not in [{lo}, {hi}]"
    );
}

#[test]
fn bad_inputs_are_refused() {
    let tp = scalar(1.0, 1.0, 5);
    // One rule each, checked once, when the parameters become options.
    let params = |grid: usize, margin: f64| SolveParams {
        grid,
        margin,
        ..SolveParams::default()
    };
    assert!(matches!(
        params(64, 4.0).check(),
        Err(SolverError::GridEven(64))
    ));
    assert!(matches!(
        params(5, 4.0).check(),
        Err(SolverError::GridTooSmall { grid: 5, min: 9 })
    ));
    for margin in [f64::NAN, -1.0, 0.0, f64::INFINITY] {
        assert!(matches!(
            params(65, margin).check(),
            Err(SolverError::Core(voi::Error::InvalidParameter { ref name, .. })) if name == "margin"
        ));
    }
    assert!(dp::solve(&tp, f64::NAN, &opts(65)).is_err());
    assert!(dp::solve(&tp, f64::INFINITY, &opts(65)).is_err());
    let big = SolveParams {
        grid: 1001,
        max_memory: 1 << 20,
        ..SolveParams::default()
    }
    .check()
    .unwrap();
    assert!(matches!(
        dp::solve(&planar(100), 1.0, &big),
        Err(SolverError::MemoryLimit { .. })
    ));
    let eye = |n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
            .collect()
    };
    let five = TriggerSpec {
        a: eye(5),
        w: eye(5),
        m: eye(5),
        stages: 3,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    assert!(matches!(
        dp::solve(&five, 1.0, &opts(9)),
        Err(SolverError::DimensionTooLarge { dim: 5, max: 4 })
    ));
    let zero = TriggerSpec {
        a: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        w: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        m: vec![vec![0.0, 0.0], vec![0.0, 0.0]],
        stages: 3,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    assert!(matches!(
        dp::solve(&zero, 1.0, &opts(9)),
        Err(SolverError::NothingSeen)
    ));
}

#[test]
fn exact_voi_fast_evaluation_matches_the_generic_path() {
    // `Solution::evaluate` reads the optimal policy's node decisions from
    // the solve's own step; `evaluate_prepared` asks the policy at every
    // node (exact quadratic + interpolated G at S⁻¹Sξ): the same policy
    // must give the same totals up to rounding.
    for (tp, theta) in [(planar(30), 2.0), (scalar(1.2, 1.0, 25), 1.5)] {
        let o = opts(65);
        let sol = dp::solve(&tp, theta, &o).unwrap();
        let policy = sol.policy();
        let fast = sol.evaluate(&o).unwrap();
        let slow = dp::evaluate_prepared(&sol.prep, theta, &policy, &o).unwrap();
        for (a, b) in [
            (fast.cost, slow.cost),
            (fast.sends, slow.sends),
            (fast.mse_part, slow.mse_part),
        ] {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                "{fast:?} vs {slow:?}"
            );
        }
        assert!(fast.sends > 0.5, "the test problem should send: {fast:?}");
        // Evaluated at the solve's θ, the policy's cost is the solve's value.
        assert!((fast.cost - sol.expected_cost).abs() <= 1e-3 * sol.expected_cost);
    }
}
