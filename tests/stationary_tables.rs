//! The relative value function returned by `solve_stationary_tables`:
//! the exact value of sending, η'Mη + G(Aη) − G(0), against closed forms.

use voi::linalg::from_rows;
use voi::problem::{StageWeights, TriggerProblem};
use voi_solvers::dp::SolveOptions;
use voi_solvers::stationary::{solve_stationary, solve_stationary_tables};

fn scalar(a: f64, w: f64, m: f64) -> TriggerProblem {
    TriggerProblem {
        a: from_rows("A", &[vec![a]]).unwrap(),
        w: from_rows("W", &[vec![w]]).unwrap(),
        weights: StageWeights::Constant(from_rows("M", &[vec![m]]).unwrap()),
        stages: 1,
        eta0_cov: from_rows("eta0", &[vec![0.0]]).unwrap(),
        mse_weight: from_rows("E", &[vec![1.0]]).unwrap(),
        loss: 0.0,
    }
}

#[test]
fn send_value_is_zero_at_the_origin_and_theta_at_the_threshold() {
    let p = scalar(1.0, 1.0, 1.0);
    let opts = SolveOptions {
        grid: 401,
        ..SolveOptions::default()
    };
    let theta = 2.0;
    let (st, tab) = solve_stationary_tables(&p, theta, &opts, 1e-10, 100_000).unwrap();
    // The plain solve is the same computation.
    let plain = solve_stationary(&p, theta, &opts, 1e-10, 100_000).unwrap();
    assert_eq!(plain.average_cost, st.average_cost);
    assert_eq!(tab.send_value(&[0.0]), 0.0);
    // The optimal rule sends iff send_value > θ: at its threshold the
    // value of sending equals θ.
    let x = st.threshold.unwrap();
    assert!(
        (tab.send_value(&[x]) - theta).abs() < 1e-6,
        "{}",
        tab.send_value(&[x])
    );
    // Even, and at least the proxy's η'Mη (ρ ≥ 0 in 1-D).
    for &e in &[0.3, 0.9, 1.4] {
        let v = tab.send_value(&[e]);
        assert!((v - tab.send_value(&[-e])).abs() < 1e-9);
        assert!(v >= e * e - 1e-9, "{e}: {v}");
    }
}

#[test]
fn far_from_sending_the_value_is_the_lyapunov_quadratic() {
    // Stable a = 0.5 and a price so high that no send happens near 0:
    // G(y) = y'Sy + const there, S = M/(1 − a²), so the value of sending
    // is η²(M + a²S) = η²(1 + 1/3).
    let p = scalar(0.5, 1.0, 1.0);
    let opts = SolveOptions {
        grid: 201,
        ..SolveOptions::default()
    };
    let (_, tab) = solve_stationary_tables(&p, 400.0, &opts, 1e-10, 100_000).unwrap();
    for &e in &[0.5, 1.0, 2.0] {
        let v = tab.send_value(&[e]);
        let want = e * e * (1.0 + 1.0 / 3.0);
        assert!(
            (v - want).abs() < 1e-3 * want.max(1.0),
            "{e}: {v} vs {want}"
        );
    }
}
