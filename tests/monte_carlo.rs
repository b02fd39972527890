//! Monte Carlo invariants on the paper preset (issue: core library).

use voi::montecarlo::{run, Entry, McConfig};
use voi::policy::{Periodic, Policy, Voip};
use voi::NcsProblem;

fn paper() -> NcsProblem {
    NcsProblem::new(&voi::preset("paper").unwrap()).unwrap()
}

fn cfg(trials: usize) -> McConfig {
    McConfig {
        trials,
        seed: 0,
        trace_trial: Some(3),
    }
}

#[test]
fn cost_decomposition_holds_in_monte_carlo() {
    // (T+1)Ψ = tr(P0R0) + Σ tr(P_{k+1}W) + Σ E e'Γe + θ E Σ δ: the paired
    // per-trial difference between the realised cost and the realised
    // right-hand side has mean zero.
    let ncs = paper();
    let tp = &ncs.trigger;
    let voip = Voip::new(tp, 0.1).unwrap();
    let per = Periodic::new(4, 0).unwrap();
    let r = run(
        &ncs,
        &[
            Entry {
                policy: &voip,
                theta: 0.1,
            },
            Entry {
                policy: &per,
                theta: 0.1,
            },
        ],
        &cfg(1000),
    )
    .unwrap();
    for rep in &r.reports {
        let g = rep.decomposition_gap;
        assert!(
            g.mean.abs() <= 3.0 * g.se,
            "{}: gap {} ± {}",
            rep.policy,
            g.mean,
            g.se
        );
        // The expectation form: constant part + mean Σ e'Γe against lqg_cost.
        let d = rep.decomposition;
        assert!((d.mean - rep.lqg_cost.mean).abs() <= 3.0 * (d.se + rep.lqg_cost.se));
    }
}

#[test]
fn periodic_rate_is_exact() {
    let ncs = paper();
    let (t, tau) = (ncs.system.horizon(), ncs.system.delay());
    for p in 2..=7 {
        let per = Periodic::new(p, 0).unwrap();
        let r = run(
            &ncs,
            &[Entry {
                policy: &per,
                theta: 0.0,
            }],
            &cfg(20),
        )
        .unwrap();
        let expected = (t - tau + 1).div_ceil(p) as f64 / (t + 1) as f64;
        assert!((r.reports[0].rate.mean - expected).abs() < 1e-12, "p = {p}");
    }
}

#[test]
fn voip_at_zero_theta_sends_whenever_eta_is_nonzero() {
    let ncs = paper();
    let voip = Voip::new(&ncs.trigger, 0.0).unwrap();
    let r = run(
        &ncs,
        &[Entry {
            policy: &voip,
            theta: 0.0,
        }],
        &cfg(10),
    )
    .unwrap();
    let tr = &r.traces[0];
    let k_last = ncs.system.stages();
    for k in 0..tr.delta.len() {
        let nonzero = tr.eta[k].iter().any(|&x| x != 0.0);
        assert_eq!(tr.delta[k], k < k_last && nonzero, "k = {k}");
    }
}

#[test]
fn voip_beats_periodic_at_the_nearest_rate() {
    let ncs = paper();
    let voip = Voip::new(&ncs.trigger, 0.3).unwrap();
    let periodic: Vec<Periodic> = (2..=12).map(|p| Periodic::new(p, 0).unwrap()).collect();
    let mut entries = vec![Entry {
        policy: &voip as &dyn Policy,
        theta: 0.3,
    }];
    entries.extend(periodic.iter().map(|p| Entry {
        policy: p as &dyn Policy,
        theta: 0.3,
    }));
    let r = run(&ncs, &entries, &cfg(1000)).unwrap();
    let v = &r.reports[0];
    let nearest = r.reports[1..]
        .iter()
        .min_by(|a, b| {
            (a.rate.mean - v.rate.mean)
                .abs()
                .total_cmp(&(b.rate.mean - v.rate.mean).abs())
        })
        .unwrap();
    assert!(
        v.mse.mean + 3.0 * v.mse.se < nearest.mse.mean - 3.0 * nearest.mse.se,
        "voip mse {} (rate {}) vs periodic mse {} (rate {})",
        v.mse.mean,
        v.rate.mean,
        nearest.mse.mean,
        nearest.rate.mean
    );
}

#[test]
fn results_are_bit_identical_for_any_thread_count() {
    let ncs = paper();
    let voip = Voip::new(&ncs.trigger, 0.2).unwrap();
    let go = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let r = run(
                    &ncs,
                    &[Entry {
                        policy: &voip,
                        theta: 0.2,
                    }],
                    &cfg(301),
                )
                .unwrap();
                serde_json::to_string(&r.reports).unwrap()
            })
    };
    assert_eq!(go(1), go(2));
    assert_eq!(go(2), go(3));
}

#[test]
fn common_random_numbers_pair_the_policies() {
    // Two policies that never send before the end see identical states.
    let ncs = paper();
    let never = voi::policy::Never;
    let r = run(
        &ncs,
        &[
            Entry {
                policy: &never,
                theta: 0.0,
            },
            Entry {
                policy: &never,
                theta: 1.0,
            },
        ],
        &cfg(50),
    )
    .unwrap();
    assert_eq!(r.traces[0].x, r.traces[1].x);
    assert_eq!(r.reports[0].lqg_cost, r.reports[1].lqg_cost);
}

#[test]
fn controller_estimate_is_the_open_loop_prediction_from_the_freshest_packet() {
    // With τ = 2 and a send at every step, the controller's estimate is
    // rebuilt from x_{k−2}: x̂_k = A²x_{k−2} + A B u_{k−2} + B u_{k−1}
    // (MODEL.md §1), recomputed here from the traced states and controls;
    // before the first arrival it is the prior-mean prediction, and the
    // age at the controller is τ from k = τ on.
    let ncs = paper();
    let always = voi::policy::Always;
    let r = run(
        &ncs,
        &[Entry {
            policy: &always,
            theta: 0.0,
        }],
        &cfg(5),
    )
    .unwrap();
    let tr = &r.traces[0];
    let (a, b) = (
        voi::linalg::to_row_major(ncs.system.a()),
        voi::linalg::to_row_major(ncs.system.b()),
    );
    let step = |x: &[f64], u: &[f64]| {
        let mut y = vec![0.0; 2];
        voi::linalg::mat_vec(&a, x, &mut y);
        voi::linalg::mat_vec_add(&b, u, &mut y);
        y
    };
    assert_eq!(tr.xhat[0], vec![0.0, 0.0]);
    assert_eq!(tr.xhat[1], step(&tr.xhat[0], &tr.u[0]));
    for k in 2..=ncs.system.horizon() {
        assert_eq!(tr.age[k], Some(2));
        let want = step(&step(&tr.x[k - 2], &tr.u[k - 2]), &tr.u[k - 1]);
        for i in 0..2 {
            assert!((tr.xhat[k][i] - want[i]).abs() <= 1e-12 * want[i].abs().max(1.0));
        }
    }
    assert_eq!(tr.age[0], None);
    assert_eq!(tr.age[1], None);
}

#[test]
fn zero_trials_is_an_error() {
    let ncs = paper();
    let r = run(
        &ncs,
        &[Entry {
            policy: &voi::policy::Always,
            theta: 0.0,
        }],
        &McConfig {
            trials: 0,
            seed: 0,
            trace_trial: None,
        },
    );
    assert!(r.is_err());
}
