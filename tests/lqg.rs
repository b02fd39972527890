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
    let long = voi::System {
        horizon: 2000,
        ..sys.clone()
    };
    let l = Lqg::finite_horizon(&long).unwrap();
    for p in &l.p {
        assert!(fro(&(p - p.transpose())) == 0.0);
        assert!(voi::linalg::min_eigenvalue("P", p).unwrap() >= -1e-12);
    }
    let d = dare(&sys.a, &sys.b, &sys.q, &sys.r).unwrap();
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
