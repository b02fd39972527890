//! The relative value function returned by `solve_stationary_tables`:
//! the exact value of sending, η'Mη + G(Aη) − G(0), against closed forms.

use voi::problem::{TriggerProblem, TriggerSpec};
use voi_solvers::dp::SolveOptions;
use voi_solvers::stationary::solve_stationary_tables;

#[path = "common/renewal.rs"]
mod renewal;

fn scalar(a: f64, w: f64, m: f64) -> TriggerProblem {
    TriggerSpec {
        a: vec![vec![a]],
        w: vec![vec![w]],
        m: vec![vec![m]],
        stages: 1,
        eta0_cov: None,
    }
    .check()
    .unwrap()
}

#[test]
fn average_cost_and_threshold_match_the_renewal_oracle() {
    // An independent method (common/renewal.rs): renewal–reward over
    // symmetric thresholds, each valued by a Nyström solve, minimised
    // over the threshold. Nothing of the grid solver is shared.
    for (a, w, m, theta) in [
        (1.0, 1.0, 1.0, 2.0),
        (0.8, 1.0, 1.0, 0.5),
        (1.1, 0.5, 2.0, 3.0),
    ] {
        let p = scalar(a, w, m);
        let opts = SolveOptions::on_grid(401).unwrap();
        let (st, tab) = solve_stationary_tables(&p, theta, &opts, 1e-10, 100_000).unwrap();
        let oracle = renewal::Scalar { a, w, m, theta };
        let (g, beta) = oracle.optimum(4.0 * (theta / m).sqrt());
        let x = st.threshold.unwrap();
        eprintln!(
            "a {a} w {w} m {m} θ {theta}: RVI g {} threshold {x}; oracle g {g} β {beta}",
            st.average_cost
        );
        assert!(
            (st.average_cost - g).abs() <= 1e-6 * g,
            "average cost {} vs oracle {g}",
            st.average_cost
        );
        assert!(
            (x - beta).abs() <= 1e-5 * beta,
            "threshold {x} vs oracle {beta}"
        );
        // The oracle's cost at the solver's threshold is within the
        // solver's cost error of the optimum (g is flat at its minimum).
        assert!(oracle.average_cost(x) - g <= 1e-6 * g);
        // The value of sending is 0 at the origin, even, and at least the
        // proxy's η'Mη (ρ ≥ 0 in 1-D).
        assert_eq!(tab.send_value(&[0.0]), 0.0);
        for &e in &[0.3 * x, 0.9 * x, 1.4 * x] {
            let v = tab.send_value(&[e]);
            assert!((v - tab.send_value(&[-e])).abs() < 1e-9);
            assert!(v >= m * e * e - 1e-9, "{e}: {v}");
        }
    }
}

#[test]
fn far_from_sending_the_value_is_the_lyapunov_quadratic() {
    // Stable a = 0.5 and a price so high that no send happens near 0:
    // G(y) = y'Sy + const there, S = M/(1 − a²), so the value of sending
    // is η²(M + a²S) = η²(1 + 1/3).
    let p = scalar(0.5, 1.0, 1.0);
    let opts = SolveOptions::on_grid(201).unwrap();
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
