//! Helpers shared by the integration tests.
#![allow(dead_code)]

use voi::montecarlo::Estimate;

/// |dp − mc| within three Monte Carlo standard errors (plus a hair for
/// deterministic quantities whose standard error is zero).
pub fn within_3se(what: &str, dp: f64, mc: &Estimate) {
    let tol = 3.0 * mc.se + 1e-9 * dp.abs().max(1e-12);
    assert!(
        (dp - mc.mean).abs() <= tol,
        "{what}: DP {dp} vs MC {} ± {} (diff {:.3} se)",
        mc.mean,
        mc.se,
        (dp - mc.mean).abs() / mc.se
    );
}

/// A scalar plant with a Gaussian initial state and delay 1.
pub fn scalar_system() -> voi::System {
    voi::model::parse_system(
        r#"
[system]
A = [[1.1]]
B = [[1.0]]
W = [[1.0]]
Q = [[1.0]]
R = [[1.0]]
R0 = [[0.5]]
delay = 1
horizon = 40
"#,
    )
    .unwrap()
}
