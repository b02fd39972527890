//! The Monte Carlo of the abstract triggering problem
//! (`voi::montecarlo::trigger`) against closed forms and against the
//! plant simulator, an independent method (MODEL.md §4, §8).

use std::sync::atomic::AtomicBool;
use voi::linalg::trace_prod;
use voi::montecarlo::{run, trigger, Entry, McConfig};
use voi::policy::{Always, Aoi, Never, Policy, Voip};
use voi::NcsProblem;

fn cfg(trials: usize, seed: u64) -> McConfig {
    McConfig {
        trials,
        seed,
        trace_trial: None,
    }
}

fn go(ncs: &NcsProblem, entries: &[Entry], c: &McConfig) -> trigger::TriggerRun {
    trigger::run(&ncs.trigger, entries, c, &AtomicBool::new(false)).unwrap()
}

/// Never sending: E Σ η_k'M_kη_k = tr(S_0 R0) + Σ_k tr(S_{k+1} W) with
/// S_k = M_k + A'S_{k+1}A (MODEL.md §8), and the mse part the same with
/// the mse weight; sending always: exactly Kθ and no error cost (η_0 is
/// sent at once).
#[test]
fn never_and_always_meet_their_closed_forms() {
    for preset in ["paper", "double_integrator", "batch_reactor"] {
        let ncs = NcsProblem::new(&voi::preset(preset).unwrap()).unwrap();
        let tp = &ncs.trigger;
        let k_stages = tp.stages();
        let closed = |weight: &dyn Fn(usize) -> voi::linalg::Matrix| {
            // S_K = 0; S_k = E_k + A'S_{k+1}A; expected total
            // tr(S_0 Cov η_0) + Σ_{k<K−1} tr(S_{k+1} W).
            let mut s = voi::linalg::Matrix::zeros(tp.n(), tp.n());
            let mut noise = 0.0;
            for k in (0..k_stages).rev() {
                if k + 1 < k_stages {
                    noise += trace_prod(&s, tp.w());
                }
                s = weight(k) + tp.a().transpose() * &s * tp.a();
            }
            trace_prod(&s, tp.eta0_cov()) + noise
        };
        let cost = closed(&|k| tp.m(k).clone());
        let mse = closed(&|_| tp.mse_weight().clone());
        let r = go(
            &ncs,
            &[
                Entry {
                    policy: &Never,
                    theta: 0.3,
                },
                Entry {
                    policy: &Always,
                    theta: 0.3,
                },
            ],
            &cfg(20_000, 3),
        );
        for (f, want) in [(0, cost), (2, mse)] {
            let e = r.estimate(0, |t| t[f]);
            assert!(
                (e.mean - want).abs() <= 4.0 * e.se,
                "{preset} f{f}: {} ± {} against {want}",
                e.mean,
                e.se
            );
            // The check has power: the se is a small part of the value.
            assert!(e.se < 0.02 * want, "{preset}: se {} of {want}", e.se);
        }
        for t in &r.totals[1] {
            assert_eq!(t[1], k_stages as f64, "{preset}: always sends every stage");
            assert!((t[0] - 0.3 * k_stages as f64).abs() <= 1e-9 * t[0]);
            assert_eq!(t[2], 0.0);
        }
    }
}

/// The conditional-expectation estimator and the plant simulator have the
/// same mean for VoIP and AoI (the difference of two independent-method
/// estimates within 3.5 combined se), and the former's se of Ψ is
/// several times smaller at the same number of trials.
#[test]
fn the_triggering_problem_and_the_plant_agree() {
    for preset in ["paper", "double_integrator"] {
        let ncs = NcsProblem::new(&voi::preset(preset).unwrap()).unwrap();
        let theta = if preset == "paper" { 0.3 } else { 0.01 };
        let voip = Voip::new(&ncs.trigger, theta).unwrap();
        let aoi = Aoi::new(&ncs.trigger, theta).unwrap();
        let pols: [&dyn Policy; 2] = [&voip, &aoi];
        let entries: Vec<Entry> = pols.iter().map(|&p| Entry { policy: p, theta }).collect();
        let c = cfg(20_000, 11);
        let abs = go(&ncs, &entries, &c);
        let plant = run(&ncs, &entries, &c).unwrap();
        for (i, rep) in plant.reports.iter().enumerate() {
            let m = |t: &[f64; 3]| ncs.metrics(theta, t[0], t[1], t[2]);
            for (name, a, p) in [
                ("Ψ", abs.estimate(i, |t| m(t).total_cost), rep.total_cost),
                ("rate", abs.estimate(i, |t| m(t).rate), rep.rate),
                ("mse", abs.estimate(i, |t| m(t).mse), rep.mse),
            ] {
                let se = a.se.hypot(p.se);
                assert!(
                    (a.mean - p.mean).abs() <= 3.5 * se,
                    "{preset} {} {name}: {} ± {} against the plant's {} ± {}",
                    rep.policy,
                    a.mean,
                    a.se,
                    p.mean,
                    p.se
                );
                if name == "Ψ" {
                    assert!(
                        a.se < 0.5 * p.se,
                        "{preset} {}: se {} against the plant's {}",
                        rep.policy,
                        a.se,
                        p.se
                    );
                }
            }
        }
    }
}

/// Common random numbers: a policy's totals do not depend on which other
/// policies share the run, nor on the number of threads.
#[test]
fn a_policy_sees_the_same_draws_in_any_company() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let voip = Voip::new(&ncs.trigger, 0.1).unwrap();
    let c = cfg(500, 5);
    let alone = go(
        &ncs,
        &[Entry {
            policy: &voip,
            theta: 0.1,
        }],
        &c,
    );
    let both = go(
        &ncs,
        &[
            Entry {
                policy: &Never,
                theta: 0.1,
            },
            Entry {
                policy: &voip,
                theta: 0.1,
            },
        ],
        &c,
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| {
            go(
                &ncs,
                &[Entry {
                    policy: &voip,
                    theta: 0.1,
                }],
                &c,
            )
        });
    assert_eq!(alone.totals[0], both.totals[1]);
    assert_eq!(alone.totals[0], one.totals[0]);
    // And a trial's η_0 is the run's draw: the never-sent cost of stage 0
    // differs between trials.
    let first: Vec<f64> = both.totals[0].iter().map(|t| t[0]).collect();
    assert!(first.windows(2).any(|w| w[0] != w[1]));
}
