//! Riccati recursion and DARE against closed forms (MODEL.md §3, §8).

use voi::linalg::{fro, from_rows, Matrix};
use voi::lqg::{dare, dare_residual, Lqg};
use voi::Error;

fn m(rows: &[&[f64]]) -> Matrix {
    from_rows("M", &rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>()).unwrap()
}

fn scalar(a: f64, b: f64, q: f64, r: f64, qf: f64, t: i64) -> voi::System {
    voi::model::SystemSpec {
        a: vec![vec![a]],
        b: vec![vec![b]],
        w: vec![vec![1.0]],
        q: vec![vec![q]],
        r: vec![vec![r]],
        qf: Some(vec![vec![qf]]),
        r0: None,
        delay: 0,
        horizon: t,
    }
    .check()
    .unwrap()
}

/// Positive root of b²P² + ((1−a²)r − q b²)P − q r = 0.
fn scalar_dare(a: f64, b: f64, q: f64, r: f64) -> f64 {
    let bb = (1.0 - a * a) * r - q * b * b;
    (-bb + (bb * bb + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b)
}

#[test]
fn scalar_riccati_step_closed_form() {
    let (a, b, q, r, qf) = (1.3, 0.7, 2.0, 0.5, 3.0);
    let l = Lqg::finite_horizon(&scalar(a, b, q, r, qf, 1)).unwrap();
    // One step from P_2 = Qf: Λ = r + b²qf, L = −b qf a/Λ, P = q + a²qf − (a b qf)²/Λ.
    let lam = r + b * b * qf;
    let gain = -b * qf * a / lam;
    let p1 = q + a * a * qf - (a * b * qf).powi(2) / lam;
    assert!((l.lambda[1][(0, 0)] - lam).abs() < 1e-14);
    assert!((l.l[1][(0, 0)] - gain).abs() < 1e-14);
    assert!((l.p[1][(0, 0)] - p1).abs() < 1e-12);
    assert!((l.gamma[1][(0, 0)] - gain * gain * lam).abs() < 1e-12);
}

#[test]
fn riccati_iterates_are_symmetric_psd_and_converge_to_the_dare() {
    let sys = voi::preset("paper").unwrap();
    let long = sys.with_horizon(2000).unwrap();
    let l = Lqg::finite_horizon(&long).unwrap();
    for p in &l.p {
        assert!(fro(&(p - p.transpose())) == 0.0);
        assert!(voi::linalg::min_eigenvalue("P", p).unwrap() >= -1e-12);
    }
    let d = dare(sys.a(), sys.b(), sys.q(), sys.r()).unwrap();
    assert!(fro(&(&l.p[0] - &d.p)) / fro(&d.p) < 1e-10);
    assert!(d.residual < 1e-12, "residual {}", d.residual);
}

#[test]
fn scalar_dare_closed_form() {
    for (a, b, q, r) in [
        (1.15, 0.1, 1.0, 1.0),
        (0.5, 2.0, 3.0, 0.1),
        (2.0, 1.0, 1.0, 1.0),
    ] {
        let d = dare(&m(&[&[a]]), &m(&[&[b]]), &m(&[&[q]]), &m(&[&[r]])).unwrap();
        let p = scalar_dare(a, b, q, r);
        assert!(
            (d.p[(0, 0)] - p).abs() / p < 1e-12,
            "{a} {b}: {} vs {p}",
            d.p[(0, 0)]
        );
    }
}

#[test]
fn benner_laub_mehrmann_darex_example_1() {
    // DAREX Example 1: A = [4 3; −4.5 −3.5], B = [1; −1], R = 1,
    // Q = [9 6; 6 4]; X = (1+√5)/2 · [9 6; 6 4].
    let a = m(&[&[4.0, 3.0], &[-4.5, -3.5]]);
    let b = m(&[&[1.0], &[-1.0]]);
    let q = m(&[&[9.0, 6.0], &[6.0, 4.0]]);
    let r = m(&[&[1.0]]);
    let d = dare(&a, &b, &q, &r).unwrap();
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let x = &q * faer::Scale(phi);
    assert!(fro(&(&d.p - &x)) / fro(&x) < 1e-10);
    assert!(dare_residual(&a, &b, &q, &r, &d.p).unwrap() < 1e-12);
}

#[test]
fn decoupled_two_dimensional_dare() {
    let a = m(&[&[1.15, 0.0], &[0.0, 1.1]]);
    let b = m(&[&[0.1, 0.0], &[0.0, 0.1]]);
    let q = m(&[&[1.0, 0.0], &[0.0, 1.0]]);
    let d = dare(&a, &b, &q, &q).unwrap();
    assert!((d.p[(0, 0)] - scalar_dare(1.15, 0.1, 1.0, 1.0)).abs() < 1e-9);
    assert!((d.p[(1, 1)] - scalar_dare(1.1, 0.1, 1.0, 1.0)).abs() < 1e-9);
    assert!(d.p[(0, 1)].abs() < 1e-12);
}

#[test]
fn unstabilisable_pair_is_refused() {
    // The second mode (|λ| = 1.2) is not reachable from B.
    let a = m(&[&[0.5, 0.0], &[0.0, 1.2]]);
    let b = m(&[&[1.0], &[0.0]]);
    let q = m(&[&[1.0, 0.0], &[0.0, 1.0]]);
    let r = m(&[&[1.0]]);
    assert!(matches!(
        dare(&a, &b, &q, &r),
        Err(Error::NotStabilisable { .. })
    ));
    // A stable uncontrollable mode is fine.
    let a = m(&[&[1.5, 0.0], &[0.0, 0.5]]);
    assert!(dare(&a, &m(&[&[1.0], &[0.0]]), &q, &r).is_ok());
}

#[test]
fn riccati_overflow_is_reported() {
    let sys = scalar(1e60, 1e-200, 1.0, 1.0, 1.0, 50);
    assert!(matches!(
        Lqg::finite_horizon(&sys),
        Err(Error::Overflow { .. })
    ));
}

/// Outcome of a DARE on an ill-conditioned case: a solution that matches
/// the closed form to `tol` (relative) with a small residual, or a clear
/// refusal; never a silent wrong answer.
fn solves_or_refuses(
    case: &str,
    a: &Matrix,
    b: &Matrix,
    q: &Matrix,
    r: &Matrix,
    x: &Matrix,
    tol: f64,
) -> bool {
    match dare(a, b, q, r) {
        Ok(d) => {
            let err = fro(&(&d.p - x)) / fro(x);
            eprintln!(
                "{case}: solved, relative error {err:e}, residual {:e}, {} iterations",
                d.residual, d.iterations
            );
            assert!(
                err < tol,
                "{case}: returned a solution {err:e} away from the closed form"
            );
            true
        }
        Err(e) => {
            let msg = e.to_string();
            eprintln!("{case}: refused: {msg}");
            assert!(
                matches!(
                    e,
                    Error::DareNotConverged { .. } | Error::DareResidual { .. }
                ),
                "{case}: unexpected error {msg}"
            );
            assert!(
                msg.contains("DARE") || msg.contains("Riccati"),
                "{case}: unclear message {msg}"
            );
            false
        }
    }
}

#[test]
fn benner_laub_mehrmann_ill_conditioned_examples() {
    // DAREX Example 12: A = [0 d; 0 0], B = [0; 1], R = 1, Q = I,
    // X = diag(1, 1 + d²); cond(X) = 1 + d² grows without bound.
    for d in [1e1, 1e2, 1e3, 1e4, 1e6] {
        let a = m(&[&[0.0, d], &[0.0, 0.0]]);
        let b = m(&[&[0.0], &[1.0]]);
        let q = m(&[&[1.0, 0.0], &[0.0, 1.0]]);
        let r = m(&[&[1.0]]);
        let x = m(&[&[1.0, 0.0], &[0.0, 1.0 + d * d]]);
        let ok = solves_or_refuses(&format!("example 12, d = {d:e}"), &a, &b, &q, &r, &x, 1e-8);
        // A is nilpotent: the doubling is exact after one step, whatever d.
        assert!(ok, "example 12 must solve");
    }
    // DAREX Example 13: U = I − (2/3)·11', A = U diag(0, 1, 3) U, B = I,
    // R = Q = d·I, X = d·U diag(1, (1+√5)/2, (9+√85)/2) U.
    for d in [1e-6, 1e-2, 1.0, 1e2, 1e6] {
        let u = Matrix::from_fn(3, 3, |i, j| if i == j { 1.0 } else { 0.0 } - 2.0 / 3.0);
        let diag = |v: [f64; 3]| Matrix::from_fn(3, 3, |i, j| if i == j { v[i] } else { 0.0 });
        let a = &u * diag([0.0, 1.0, 3.0]) * &u;
        let eye = diag([1.0; 3]);
        let dq = &eye * faer::Scale(d);
        let x = &u
            * diag([1.0, (1.0 + 5f64.sqrt()) / 2.0, (9.0 + 85f64.sqrt()) / 2.0])
            * &u
            * faer::Scale(d);
        assert!(solves_or_refuses(
            &format!("example 13, d = {d:e}"),
            &a,
            &eye,
            &dq,
            &dq,
            &x,
            1e-8
        ));
    }
    // DAREX Example 14 (τ = 1e8 default; smaller τ better conditioned):
    // a near-integrator with input gain β = KD/τ.
    for tau in [1e2, 1e4, 1e6, 1e8] {
        let (rr, k, dd) = (0.25, 1.0, 1.0);
        let alpha = 1.0 - dd / tau;
        let beta = k * dd / tau;
        let a = Matrix::from_fn(4, 4, |i, j| {
            if i == 0 && j == 0 {
                alpha
            } else if i == j + 1 {
                1.0
            } else {
                0.0
            }
        });
        let b = Matrix::from_fn(4, 1, |i, _| if i == 0 { beta } else { 0.0 });
        let q = Matrix::from_fn(4, 4, |i, j| if i == 3 && j == 3 { 1.0 } else { 0.0 });
        let r = m(&[&[rr]]);
        let dprod = (alpha + 1.0) * (alpha - 1.0);
        let ddd = (rr * tau / k / dd) * tau / k / dd;
        let x11 = ddd * dprod / 2.0 + 0.5 + (0.25 * (ddd * dprod + 1.0).powi(2) + ddd).sqrt();
        let x = Matrix::from_fn(4, 4, |i, j| {
            if i != j {
                0.0
            } else if i == 0 {
                x11
            } else {
                1.0
            }
        });
        // The extreme τ = 1e8 may be refused; the rest must solve.
        let ok = solves_or_refuses(
            &format!("example 14, tau = {tau:e}"),
            &a,
            &b,
            &q,
            &r,
            &x,
            1e-6,
        );
        assert!(ok || tau >= 1e8, "example 14, tau = {tau:e} must solve");
    }
    // DAREX Example 15: the n-step shift, X = diag(1..n), n = 100.
    let n = 100;
    let a = Matrix::from_fn(n, n, |i, j| if j == i + 1 { 1.0 } else { 0.0 });
    let b = Matrix::from_fn(n, 1, |i, _| if i == n - 1 { 1.0 } else { 0.0 });
    let q = Matrix::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 });
    let x = Matrix::from_fn(n, n, |i, j| if i == j { (i + 1) as f64 } else { 0.0 });
    assert!(solves_or_refuses(
        "example 15, n = 100",
        &a,
        &b,
        &q,
        &m(&[&[1.0]]),
        &x,
        1e-10
    ));
    // DAREX Example 5: nilpotent A, rank-one Q, X = [1 2; 2 2+√5].
    let a = m(&[&[0.0, 1.0], &[0.0, 0.0]]);
    let b = m(&[&[0.0], &[1.0]]);
    let q = m(&[&[1.0, 2.0], &[2.0, 4.0]]);
    let x = m(&[&[1.0, 2.0], &[2.0, 2.0 + 5f64.sqrt()]]);
    assert!(solves_or_refuses(
        "example 5",
        &a,
        &b,
        &q,
        &m(&[&[1.0]]),
        &x,
        1e-12
    ));
    // DAREX Example 3 has R = 0: this solver needs R positive definite
    // and says so.
    let a = m(&[&[2.0, -1.0], &[1.0, 0.0]]);
    let b = m(&[&[1.0], &[0.0]]);
    let q = m(&[&[0.0, 0.0], &[0.0, 1.0]]);
    let err = dare(&a, &b, &q, &m(&[&[0.0]])).unwrap_err().to_string();
    assert!(
        err.contains('R') && err.contains("positive definite"),
        "{err}"
    );
}
