//! The computed checks of `reproduce` (REPORT.md): optimality of the
//! optimum (DP; Monte Carlo on paired differences), DP-versus-Monte-Carlo
//! agreement, VoIP against periodic at equal rates.

use super::results::*;
use voi::montecarlo::Estimate;

/// At every θ the optimum is below VoIP, AoI and age-optimal (DP, to the
/// grid's resolution) and below VoIP and AoI in Monte Carlo (within the
/// family-wise bound on the standard error of the paired difference:
/// `pairs` holds (θ, other policy, optimal − other over the same draws)).
pub(crate) fn optimality_checks(points: &[Point], pairs: &[(f64, &str, Estimate)]) -> Vec<Check> {
    let mut dp_fail = Vec::new();
    let mut mc_z: Vec<(f64, String)> = Vec::new();
    let mut ties = 0;
    let mut n = 0;
    for o in points.iter().filter(|p| p.policy == "optimal") {
        for q in points.iter().filter(|q| {
            q.parameter == o.parameter
                && ["voip", "aoi", "age_optimal"].contains(&q.policy.as_str())
        }) {
            n += 1;
            if o.dp.total_cost > q.dp.total_cost * (1.0 + 1e-4) {
                dp_fail.push(label(&q.policy, q.parameter));
            }
            if let Some((_, _, d)) = pairs
                .iter()
                .find(|(t, name, _)| *t == q.parameter && *name == q.policy)
            {
                // Identical decisions on every draw give a difference of
                // exactly 0 with SE 0: no evidence either way, counted
                // apart.
                if d.mean == 0.0 && d.se == 0.0 {
                    ties += 1;
                } else {
                    mc_z.push((d.mean / d.se, label(&q.policy, q.parameter)));
                }
            }
        }
    }
    let zc = family_z(mc_z.len() + ties, false);
    let worst_z = mc_z.iter().map(|z| z.0).fold(f64::NEG_INFINITY, f64::max);
    let mc_fail: Vec<String> = mc_z
        .iter()
        .filter(|z| z.0 > zc)
        .map(|z| z.1.clone())
        .collect();
    vec![
        Check {
            what: "DP: optimal total cost ≤ VoIP, AoI and age-optimal at every θ (relative tolerance 1e-4)".into(),
            passed: dp_fail.is_empty(),
            detail: if dp_fail.is_empty() {
                format!("{n} comparisons")
            } else {
                format!("fails against {}", dp_fail.join(", "))
            },
        },
        Check {
            what: "Monte Carlo: optimal total cost ≤ VoIP and AoI at every θ, within Monte Carlo error (standard error of the paired difference over the shared draws; one-sided family-wise 1 % Bonferroni bound)".into(),
            passed: mc_fail.is_empty(),
            detail: if mc_fail.is_empty() {
                format!(
                    "{} comparisons ({ties} with the same cost on every draw), bound {zc:.2}, largest (optimal − other)/SE(paired) of the others = {}",
                    mc_z.len() + ties,
                    if mc_z.is_empty() { "-".to_string() } else { format!("{worst_z:.2}") }
                )
            } else {
                format!("fails against {}", mc_fail.join(", "))
            },
        },
    ]
}

/// The z beyond which one of `n` comparisons fails, for a family-wise
/// false-alarm probability of 1 % (Bonferroni; two-sided or one-sided).
pub(crate) fn family_z(n: usize, two_sided: bool) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    let alpha = 0.01 / n.max(1) as f64 / if two_sided { 2.0 } else { 1.0 };
    Normal::new(0.0, 1.0).map_or(3.0, |d| d.inverse_cdf(1.0 - alpha))
}

/// The DP predictions of rate, mse and total cost agree with the Monte
/// Carlo means (schedule-only policies have a deterministic rate: its SE
/// is rounding, so their rates must agree to rounding), each within the
/// family-wise 1 % bound of all comparisons made.
pub(crate) fn agreement_check(points: &[Point]) -> Check {
    let mut n = 0;
    let mut worst = (0.0f64, String::new());
    for p in points {
        let Some(m) = &p.mc else { continue };
        for (what, dpv, e) in [
            ("rate", p.dp.rate, m.rate),
            ("mse", p.dp.mse, m.mse),
            ("total cost", p.dp.total_cost, m.total_cost),
        ] {
            n += 1;
            // A rounding-level floor on the SE: a deterministic rate has
            // an SE of ~1e-18 from summation alone.
            let se = e.se.max(1e-9 * dpv.abs().max(1e-12));
            let z = (dpv - e.mean).abs() / se;
            if z > worst.0 {
                worst = (z, format!("{what} of {}", label(&p.policy, p.parameter)));
            }
        }
    }
    let zc = family_z(n, true);
    Check {
        what: "DP predictions agree with Monte Carlo (rate, mse, total cost of every simulated point; |DP − MC|/SE below the family-wise 1 % Bonferroni bound)".into(),
        passed: worst.0 <= zc,
        detail: format!("{n} comparisons, bound {zc:.2}, largest |DP − MC|/SE = {:.2} ({})", worst.0, worst.1),
    }
}

pub(crate) fn equal_rate_checks(rows: &[EqualRateRow]) -> Vec<Check> {
    let mut fails = Vec::new();
    let mut n = 0;
    for v in rows.iter().filter(|r| r.policy == "voip") {
        if let Some(p) = rows
            .iter()
            .find(|r| r.policy == "periodic" && r.target_rate == v.target_rate)
        {
            n += 1;
            if v.dp.mse >= p.dp.mse {
                fails.push(format!("rate {}", v.target_rate));
            }
        }
    }
    vec![Check {
        what: "Equal rate: VoIP's mse is below periodic's at every target rate (DP)".into(),
        passed: fails.is_empty() && n > 0,
        detail: if fails.is_empty() {
            format!("{n} rates")
        } else {
            format!("fails at {}", fails.join(", "))
        },
    }]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(policy: &str, theta: f64, total: f64) -> Point {
        Point {
            policy: policy.into(),
            parameter: theta,
            dp: DpPoint {
                rate: 0.1,
                mse: 0.01,
                lqg_cost: total,
                total_cost: total,
            },
            mc: None,
        }
    }

    fn estimate(mean: f64, se: f64) -> Estimate {
        Estimate {
            mean,
            se,
            ci_low: mean - 2.0 * se,
            ci_high: mean + 2.0 * se,
        }
    }

    /// The Monte Carlo optimality check judges the paired difference: an
    /// optimum 5 paired SEs above VoIP fails, even where the separate SEs
    /// of the two runs would have hidden it; a tie is no evidence.
    #[test]
    fn the_paired_optimality_check_can_fail() {
        let points = [point("optimal", 0.3, 0.1), point("voip", 0.3, 0.2)];
        let mc = |pairs: &[(f64, &str, Estimate)]| optimality_checks(&points, pairs)[1].clone();
        let bad = mc(&[(0.3, "voip", estimate(0.005, 0.001))]);
        assert!(!bad.passed, "{}", bad.detail);
        assert!(bad.detail.contains("voip θ = 0.3"), "{}", bad.detail);
        let good = mc(&[(0.3, "voip", estimate(-0.005, 0.001))]);
        assert!(good.passed, "{}", good.detail);
        let tie = mc(&[(0.3, "voip", estimate(0.0, 0.0))]);
        assert!(
            tie.passed && tie.detail.contains("1 with the same cost"),
            "{}",
            tie.detail
        );
        // And the DP check fails when the optimum's DP cost is the larger.
        let worse = [point("optimal", 0.3, 0.3), point("voip", 0.3, 0.2)];
        assert!(!optimality_checks(&worse, &[])[0].passed);
    }
}
