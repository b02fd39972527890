//! Properties on random valid systems (proptest): Riccati and DARE
//! residuals, P_k symmetric positive semidefinite, the DP's monotonicity in
//! θ and the evenness of V. Case counts are small so the suite stays fast;
//! raise PROPTEST_CASES for a longer search.

use proptest::prelude::*;
use voi::linalg::{fro, min_eigenvalue, Matrix};
use voi::lqg::{dare, dare_residual, Lqg};
use voi::model::SystemSpec;
use voi::problem::TriggerSpec;
use voi_solvers::{dp, SolveOptions};

fn mat(n: usize, m: usize, v: &[f64]) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..m).map(|j| v[i * m + j]).collect())
        .collect()
}

/// L L' + eps I from the entries of L (symmetric positive definite).
fn spd(n: usize, v: &[f64], eps: f64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let s: f64 = (0..n).map(|k| v[i * n + k] * v[j * n + k]).sum();
                    s + if i == j { eps } else { 0.0 }
                })
                .collect()
        })
        .collect()
}

/// A random valid plant with n states and m inputs.
fn system(n: usize, m: usize) -> impl Strategy<Value = voi::System> {
    (
        prop::collection::vec(-1.4..1.4f64, n * n),
        prop::collection::vec(-1.0..1.0f64, n * m),
        prop::collection::vec(-1.0..1.0f64, n * n),
        prop::collection::vec(-1.0..1.0f64, n * n),
        prop::collection::vec(-1.0..1.0f64, m * m),
        0i64..4,
        5i64..40,
    )
        .prop_map(move |(a, b, w, q, r, delay, horizon)| {
            SystemSpec {
                a: mat(n, n, &a),
                b: mat(n, m, &b),
                w: spd(n, &w, 0.05),
                q: spd(n, &q, 0.1),
                r: spd(m, &r, 0.1),
                qf: None,
                r0: None,
                delay,
                horizon: horizon.max(delay + 1),
            }
            .check()
            .expect("the generator builds valid systems")
        })
}

type Rows = Vec<Vec<f64>>;
fn mm(x: &[Vec<f64>], y: &[Vec<f64>]) -> Rows {
    let m = y[0].len();
    x.iter()
        .map(|xr| {
            (0..m)
                .map(|j| xr.iter().zip(y).map(|(u, yr)| u * yr[j]).sum())
                .collect()
        })
        .collect()
}
fn tr(x: &[Vec<f64>]) -> Rows {
    (0..x[0].len())
        .map(|j| x.iter().map(|r| r[j]).collect())
        .collect()
}
fn add(x: &[Vec<f64>], y: &[Vec<f64>]) -> Rows {
    x.iter()
        .zip(y)
        .map(|(u, v)| u.iter().zip(v).map(|(a, b)| a + b).collect())
        .collect()
}
fn neg(x: &[Vec<f64>]) -> Rows {
    x.iter().map(|r| r.iter().map(|v| -v).collect()).collect()
}
/// X = M⁻¹Y by Gauss–Jordan elimination with partial pivoting.
fn solve(m: &[Vec<f64>], y: &[Vec<f64>]) -> Rows {
    let n = m.len();
    let mut a: Rows = m
        .iter()
        .zip(y)
        .map(|(r, s)| [r.clone(), s.clone()].concat())
        .collect();
    for c in 0..n {
        let piv = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, piv);
        let d = a[c][c];
        a[c].iter_mut().for_each(|v| *v /= d);
        for i in 0..n {
            if i != c {
                let f = a[i][c];
                let rc = a[c].clone();
                a[i].iter_mut().zip(&rc).for_each(|(v, w)| *v -= f * w);
            }
        }
    }
    a.into_iter().map(|r| r[n..].to_vec()).collect()
}

fn any_system() -> impl Strategy<Value = voi::System> {
    prop_oneof![system(1, 1), system(2, 1), system(2, 2), system(3, 2)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn riccati_iterates_are_symmetric_psd_and_satisfy_the_recursion(sys in any_system()) {
        let l = Lqg::finite_horizon(&sys).unwrap();
        let t = sys.horizon();
        for k in 0..=t {
            let p = &l.p[k];
            let scale = fro(p).max(1.0);
            prop_assert!(fro(&(p - p.transpose())) <= 1e-12 * scale);
            prop_assert!(min_eigenvalue("P", p).unwrap() >= -1e-9 * scale);
        }
        // Against an independent computation: the Joseph form
        // P_k = Q + L_k'RL_k + (A + BL_k)'P_{k+1}(A + BL_k), in plain
        // row arithmetic with its own elimination (no code of the library).
        let rows = voi::linalg::to_rows;
        let (a, b, q, r) = (rows(sys.a()), rows(sys.b()), rows(sys.q()), rows(sys.r()));
        let mut p = rows(sys.qf());
        let close = |x: &[Vec<f64>], y: &Matrix| {
            let y = rows(y);
            let scale = x.iter().flatten().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
            let d = x.iter().flatten().zip(y.iter().flatten()).map(|(u, v)| (u - v) * (u - v));
            d.sum::<f64>().sqrt() <= 1e-8 * scale
        };
        prop_assert!(close(&p, &l.p[t + 1]));
        for k in (0..=t).rev() {
            let pb = mm(&p, &b);
            let lam = add(&r, &mm(&tr(&b), &pb));
            let lk = neg(&solve(&lam, &mm(&tr(&pb), &a)));
            let acl = add(&a, &mm(&b, &lk));
            let gk = mm(&tr(&lk), &mm(&lam, &lk));
            p = add(&add(&q, &mm(&tr(&lk), &mm(&r, &lk))), &mm(&tr(&acl), &mm(&p, &acl)));
            prop_assert!(close(&lk, &l.l[k]), "L at stage {k}");
            prop_assert!(close(&gk, &l.gamma[k]), "Γ at stage {k}");
            prop_assert!(close(&p, &l.p[k]), "P at stage {k}");
        }
    }

    #[test]
    fn dare_solves_with_a_small_residual_or_refuses(sys in any_system()) {
        match dare(sys.a(), sys.b(), sys.q(), sys.r()) {
            Ok(d) => {
                let res = dare_residual(sys.a(), sys.b(), sys.q(), sys.r(), &d.p).unwrap();
                prop_assert!(res <= 1e-9, "residual {res}");
                prop_assert!(min_eigenvalue("P", &d.p).unwrap() >= -1e-9 * fro(&d.p).max(1.0));
            }
            // Random B can leave an unstable mode unreachable: refused with
            // the stabilisability error, never a wrong answer — and only
            // then. The Popov–Belevitch–Hautus test, computed here on its
            // own, must find a mode with |λ| ≥ 1 that B (nearly) misses:
            // a refusal of a clearly stabilisable pair fails.
            Err(e) => {
                prop_assert!(e.to_string().contains("stabilisable"), "{e}");
                let margin = pbh_margin(sys.a(), sys.b());
                prop_assert!(margin < 1e-3, "refused, yet PBH margin {margin}: {e}");
            }
        }
    }
}

/// min over the eigenvalues λ of A with |λ| ≥ 1 of the smallest singular
/// value of [A − λI, B], relative to ‖[A, B]‖ (the PBH test: (A, B) is
/// stabilisable iff it is positive); +∞ when A is stable.
fn pbh_margin(a: &Matrix, b: &Matrix) -> f64 {
    use nalgebra::{Complex, DMatrix};
    let (n, m) = (a.nrows(), b.ncols());
    let an = DMatrix::from_fn(n, n, |i, j| a[(i, j)]);
    let scale = 1.0 + fro(a).max(fro(b));
    an.complex_eigenvalues()
        .iter()
        .filter(|l| l.norm() >= 1.0 - 1e-12)
        .map(|&l| {
            let pbh = DMatrix::from_fn(n, n + m, |i, j| {
                if j < n {
                    Complex::new(a[(i, j)], 0.0) - if i == j { l } else { Complex::new(0.0, 0.0) }
                } else {
                    Complex::new(b[(i, j - n)], 0.0)
                }
            });
            pbh.singular_values().min() / scale
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_pbh_margin_tells_an_unreachable_unstable_mode() {
    // A = diag(1.1, 0.5): the unstable mode is reached by B = e_1 and
    // missed by B = e_2 (the closed forms of the test it checks with).
    let a = Matrix::from_fn(2, 2, |i, j| if i == j { [1.1, 0.5][i] } else { 0.0 });
    let reach = Matrix::from_fn(2, 1, |i, _| if i == 0 { 1.0 } else { 0.0 });
    let miss = Matrix::from_fn(2, 1, |i, _| if i == 1 { 1.0 } else { 0.0 });
    assert!(pbh_margin(&a, &reach) > 0.1);
    assert!(pbh_margin(&a, &miss) < 1e-12);
    assert!(dare(&a, &miss, &a, &Matrix::from_fn(1, 1, |_, _| 1.0)).is_err());
}

/// A random triggering problem with n ≤ 2 and a positive-definite weight.
fn trigger(n: usize) -> impl Strategy<Value = voi::TriggerProblem> {
    (
        prop::collection::vec(-1.2..1.2f64, n * n),
        prop::collection::vec(-1.0..1.0f64, n * n),
        prop::collection::vec(-1.0..1.0f64, n * n),
        4i64..16,
    )
        .prop_map(move |(a, w, m, stages)| {
            TriggerSpec {
                a: mat(n, n, &a),
                w: spd(n, &w, 0.2),
                m: spd(n, &m, 0.3),
                stages,
                eta0_cov: None,
            }
            .check()
            .expect("valid trigger problem")
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn dp_is_monotone_in_theta_and_even(
        tp in prop_oneof![trigger(1), trigger(2)],
        t1 in 0.0..3.0f64,
        dt in 0.01..3.0f64,
    ) {
        let opts = SolveOptions::on_grid(65).unwrap();
        // One grid for both θ (the box of the larger θ holds both no-send
        // sets), so that the comparison is not blurred by two different
        // discretisations: each grid's own box follows its θ, and where
        // never sending is optimal at both θ (equal true values) two boxes
        // differ by discretisation noise (~1e-7 relative at grid 33, found
        // by this property before it shared the grid).
        let prep = std::sync::Arc::new(dp::prepare(&tp, t1 + dt, &opts).unwrap());
        let lo = dp::solve_prepared(prep.clone(), t1, &opts).unwrap();
        let hi = dp::solve_prepared(prep, t1 + dt, &opts).unwrap();
        // A dearer transmission can only raise the optimal cost, and by no
        // more than dt per stage. Up to the scheme's own error: the
        // curvature-corrected interpolation and the lumped projection are
        // second order but not monotone operators, and the boundary nodes
        // (which must send) carry θ into the interior. The violations this
        // property found reach 1e-5 relative at grid 33 on coarse boxes
        // (h ≈ 0.7 σ, where never sending is optimal at both θ); at grid 65
        // 3000 random cases stay within the bound below.
        let tol = 1e-5 * lo.expected_cost.abs().max(1e-9);
        prop_assert!(hi.expected_cost >= lo.expected_cost - tol, "{} < {}", hi.expected_cost, lo.expected_cost);
        prop_assert!(hi.expected_cost <= lo.expected_cost + dt * tp.stages() as f64 + 1e-9);
        let rl = lo.evaluate(&opts).unwrap().sends;
        let rh = hi.evaluate(&opts).unwrap().sends;
        // Sends fall with θ, up to the same scheme error (when sending is
        // almost never optimal the evaluated sends are up to ~1e-5 from zero,
        // of either sign: found by this property).
        prop_assert!(rh <= rl + 1e-4, "sends {rl} at θ {t1} < {rh} at θ {}", t1 + dt);
        for k in 0..tp.stages() {
            let v = lo.stage_tables(k).v;
            let n = v.len();
            for j in 0..n {
                prop_assert!((v[j] - v[n - 1 - j]).abs() <= 1e-12 * v[j].abs().max(1.0));
            }
        }
    }
}

#[test]
fn generator_sanity() {
    // The helpers build what the properties assume.
    let s = spd(2, &[1.0, 2.0, 3.0, 4.0], 0.5);
    let m = Matrix::from_fn(2, 2, |i, j| s[i][j]);
    assert!(min_eigenvalue("S", &m).unwrap() >= 0.5 - 1e-12);
    assert_eq!(
        mat(2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])[1],
        vec![4.0, 5.0, 6.0]
    );
}
