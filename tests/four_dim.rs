//! The grid solver in four dimensions (issue 14), against references that
//! do not use the 4-D grid: a 4-D problem whose error never leaves a plane
//! is the 2-D problem of that plane, and a direct simulation of the
//! optimum's and the proxy's decisions gives the DP's cost, sends and mse.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use voi::policy::{Policy, SensorView};
use voi::problem::{TriggerProblem, TriggerSpec};
use voi_solvers::{compare, PolicyId, SolveOptions, Target};

fn spec(a: Vec<Vec<f64>>, w: Vec<Vec<f64>>, m: Vec<Vec<f64>>, stages: i64) -> TriggerProblem {
    TriggerSpec {
        a,
        w,
        m,
        stages,
        eta0_cov: None,
    }
    .check()
    .unwrap()
}

/// blockdiag(p, q) of square blocks.
fn blockdiag(p: &[Vec<f64>], q: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let (n, m) = (p.len(), q.len());
    (0..n + m)
        .map(|i| {
            (0..n + m)
                .map(|j| match (i < n, j < n) {
                    (true, true) => p[i][j],
                    (false, false) => q[i - n][j - n],
                    _ => 0.0,
                })
                .collect()
        })
        .collect()
}

/// Noise on the last two axes only, the dynamics block-diagonal: from
/// η_0 = 0 the error stays in the plane of those axes, where the 4-D
/// problem is the 2-D one (the same boxes on those axes, the decisions and
/// values at the plane's nodes read only the plane). The 4-D solve, and the
/// proxy's 4-D evaluation, equal the 2-D ones to rounding.
#[test]
fn a_four_dim_problem_confined_to_a_plane_is_the_planar_problem() {
    let a2 = vec![vec![1.1, 0.2], vec![0.0, 0.9]];
    let w2 = vec![vec![1.0, 0.3], vec![0.3, 0.5]];
    let m2 = vec![vec![1.0, 0.2], vec![0.2, 0.6]];
    let quiet_a = vec![vec![0.8, 0.1], vec![-0.1, 0.7]];
    let quiet_m = vec![vec![0.7, 0.0], vec![0.0, 0.4]];
    let zero = vec![vec![0.0; 2]; 2];
    let stages = 12;
    let planar = spec(a2.clone(), w2.clone(), m2.clone(), stages);
    let four = spec(
        blockdiag(&quiet_a, &a2),
        blockdiag(&zero, &w2),
        blockdiag(&quiet_m, &m2),
        stages,
    );
    let ids = [PolicyId::Optimal, PolicyId::Voip];
    for (theta, grid) in [(1.0, 17), (4.0, 13)] {
        let opts = SolveOptions::on_grid(grid).unwrap();
        let p2 = compare(&Target::Abstract(&planar), theta, &ids, &opts).unwrap();
        let p4 = compare(&Target::Abstract(&four), theta, &ids, &opts).unwrap();
        let (s2, s4) = (p2.solution.as_ref().unwrap(), p4.solution.as_ref().unwrap());
        assert_eq!(s4.prep.dim(), 4, "solved on a 4-D grid");
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
        assert!(
            rel(s4.expected_cost, s2.expected_cost) < 1e-9,
            "θ = {theta}: V_0 {} (4-D) against {} (2-D)",
            s4.expected_cost,
            s2.expected_cost
        );
        for id in ids {
            let (m2, m4) = (p2.metrics(id).unwrap(), p4.metrics(id).unwrap());
            for (what, x, y) in [
                ("cost", m4.total_cost, m2.total_cost),
                ("rate", m4.rate, m2.rate),
                ("mse", m4.mse, m2.mse),
            ] {
                assert!(
                    rel(x, y) < 1e-9,
                    "θ = {theta}, {}: {what} {x} (4-D) against {y} (2-D)",
                    id.name()
                );
            }
        }
        // The quiet axes' boxes are real (the grid is 4-D, not a plane).
        let half = &s4.prep.grid(0).grid.half;
        assert!(half[0] > 0.0 && half[1] > 0.0, "{half:?}");
    }
}

/// (mean, standard error) over `trials` runs of the trigger problem from
/// η_0 = 0 under `policy`: the total cost Σ_k θδ_k + (1 − δ_k)η_k'M_kη_k,
/// the sends Σ_k δ_k and the mse Σ_k (1 − δ_k)|η_k|².
fn simulate(
    tp: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
    trials: usize,
    seed: u64,
) -> [(f64, f64); 3] {
    let n = tp.n();
    let (a, w) = (tp.a(), tp.w());
    // Cholesky factor of W.
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            l[i][j] = if i == j {
                (w[(i, i)] - s).sqrt()
            } else {
                (w[(i, j)] - s) / l[j][j]
            };
        }
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut acc = [(0.0, 0.0); 3];
    let mut z = vec![0.0; n];
    for _ in 0..trials {
        let mut eta = vec![0.0; n];
        let mut tot = [0.0; 3];
        for k in 0..tp.stages() {
            let send = policy.decide(&SensorView {
                k,
                eta: &eta,
                since_send: None,
            });
            let m = tp.m(k);
            if send {
                tot[0] += theta;
                tot[1] += 1.0;
            } else {
                let q: f64 = (0..n)
                    .map(|i| (0..n).map(|j| eta[i] * m[(i, j)] * eta[j]).sum::<f64>())
                    .sum();
                tot[0] += q;
                tot[2] += eta.iter().map(|x| x * x).sum::<f64>();
            }
            z.iter_mut()
                .for_each(|x| *x = StandardNormal.sample(&mut rng));
            let next: Vec<f64> = (0..n)
                .map(|i| {
                    let drift = if send {
                        0.0
                    } else {
                        (0..n).map(|j| a[(i, j)] * eta[j]).sum()
                    };
                    drift + (0..=i).map(|j| l[i][j] * z[j]).sum::<f64>()
                })
                .collect();
            eta = next;
        }
        for (s, t) in acc.iter_mut().zip(tot) {
            s.0 += t;
            s.1 += t * t;
        }
    }
    let nt = trials as f64;
    acc.map(|(s, sq)| {
        let mean = s / nt;
        (mean, ((sq / nt - mean * mean) / (nt - 1.0)).sqrt())
    })
}

/// A coupled 4-D problem with a definite weight: the DP's valuation of the
/// optimum (cost, sends, mse) agrees with a direct simulation of its
/// decisions within 3 standard errors at 25 nodes per axis. The proxy's
/// functionals jump where it switches, and the lumped projection resolves
/// a switching surface along the last axis only: in 4-D its valuation has a
/// first-order error that alternates in sign with the grid
/// (docs/presets.md), so it is held to 3 standard errors plus the grid's
/// own measure of that error, the change of each figure against 21 nodes
/// (for an error that alternates, at least the error itself): no slack
/// chosen from the observed difference. The optimum is below the proxy.
#[test]
fn four_dim_dp_agrees_with_a_direct_simulation() {
    let opts = |grid| SolveOptions::on_grid(grid).unwrap();
    check_against_simulation(&opts(25), &opts(21));
}

/// The same problem on graded grids (docs/graded.md: the nodes finer
/// where the switching surface lies): the optimum again within 3 standard
/// errors, the proxy within 3 standard errors plus the change of each
/// figure against the graded 21-node grid.
#[test]
fn graded_four_dim_dp_agrees_with_a_direct_simulation() {
    let opts = |grid| {
        voi_solvers::SolveParams {
            grid,
            grade: 2.0,
            ..Default::default()
        }
        .check()
        .unwrap()
    };
    check_against_simulation(&opts(25), &opts(21));
}

/// The optimum's and the proxy's DP valuations against 20 000 simulated
/// trials each: within 3 standard errors, the proxy's plus the change of
/// its figure between `opts` and the coarser `coarse`.
fn check_against_simulation(opts: &SolveOptions, coarse: &SolveOptions) {
    let tp = spec(
        vec![
            vec![1.05, 0.1, 0.0, 0.0],
            vec![0.0, 0.9, 0.1, 0.0],
            vec![0.0, 0.0, 0.95, 0.1],
            vec![0.1, 0.0, 0.0, 0.9],
        ],
        (0..4)
            .map(|i| (0..4).map(|j| f64::from(u8::from(i == j))).collect())
            .collect(),
        vec![
            vec![1.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.5, 0.0, 0.0],
            vec![0.0, 0.0, 0.5, 0.0],
            vec![0.0, 0.0, 0.0, 0.3],
        ],
        20,
    );
    let theta = 3.0;
    let cmp = compare(
        &Target::Abstract(&tp),
        theta,
        &[PolicyId::Optimal, PolicyId::Voip],
        opts,
    )
    .unwrap();
    let voip_coarse = compare(&Target::Abstract(&tp), theta, &[PolicyId::Voip], coarse)
        .unwrap()
        .metrics(PolicyId::Voip)
        .unwrap();
    let sol = cmp.solution.as_ref().unwrap();
    assert_eq!(sol.prep.dim(), 4);
    assert_eq!(sol.prep.grid(0).grid.is_graded(), opts.grade() > 0.0);
    let optimal = sol.policy();
    let voip = voi::policy::Voip::new(&tp, theta).unwrap();
    let rules: [(PolicyId, &dyn Policy); 2] =
        [(PolicyId::Optimal, &optimal), (PolicyId::Voip, &voip)];
    let k = tp.stages() as f64;
    for (i, (id, rule)) in rules.into_iter().enumerate() {
        let m = cmp.metrics(id).unwrap();
        let dp = [m.total_cost * k, m.rate * k, m.mse * k];
        let c = voip_coarse;
        let change = [
            (m.total_cost - c.total_cost).abs() * k,
            (m.rate - c.rate).abs() * k,
            (m.mse - c.mse).abs() * k,
        ];
        let mc = simulate(&tp, theta, rule, 20_000, 5 + i as u64);
        for (((what, d), (mean, se)), ch) in
            ["cost", "sends", "mse"].iter().zip(dp).zip(mc).zip(change)
        {
            eprintln!(
                "{}: {what} DP {d:.4}, simulated {mean:.4} ± {se:.4}",
                id.name()
            );
            let slack = if id == PolicyId::Optimal { 0.0 } else { ch };
            assert!(
                (d - mean).abs() <= 3.0 * se + slack,
                "{}: {what} DP {d} against simulated {mean} ± {se} (+ {slack})",
                id.name()
            );
        }
    }
    let cost = |id| cmp.metrics(id).unwrap().total_cost;
    assert!(cost(PolicyId::Optimal) < cost(PolicyId::Voip));
    // The solve's own V_0 and the evaluation of its decisions agree to
    // the grid's resolution.
    let ev = sol.evaluate(opts).unwrap();
    assert!((ev.cost - sol.expected_cost).abs() < 1e-2 * sol.expected_cost);
}
