//! The imperfect-network channel of the Monte Carlo engine: the paper's
//! channel as a special case (to the bit), loss and random delay against
//! closed forms of the estimation error, acknowledgements.

use std::sync::atomic::AtomicBool;
use voi::montecarlo::{run, run_with_channel, Channel, Entry, Loss, McConfig, McResult};
use voi::policy::{Always, Policy, Voip};
use voi::NcsProblem;

fn cfg(trials: usize) -> McConfig {
    McConfig {
        trials,
        seed: 5,
        trace_trial: Some(0),
    }
}

fn json(r: &McResult) -> String {
    serde_json::to_string(&r.reports).unwrap() + &serde_json::to_string(&r.traces).unwrap()
}

fn with(ncs: &NcsProblem, entries: &[Entry], c: &McConfig, ch: &Channel) -> McResult {
    run_with_channel(ncs, entries, c, ch, &AtomicBool::new(false)).unwrap()
}

#[test]
fn the_paper_channel_is_a_special_case_to_the_bit() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let voip = Voip::new(&ncs.trigger, 0.3).unwrap();
    let entries = [
        Entry {
            policy: &voip,
            theta: 0.3,
        },
        Entry {
            policy: &Always,
            theta: 0.3,
        },
    ];
    let c = cfg(300);
    let reference = json(&run(&ncs, &entries, &c).unwrap());
    let tau = ncs.system.delay();
    for (what, ch) in [
        ("one-point pmf", Channel::constant(tau)),
        (
            "loss probability 0",
            Channel {
                delay: vec![(tau, 1.0)],
                loss: Loss::Bernoulli(0.0),
                acks: true,
            },
        ),
        (
            "Gilbert-Elliott without loss",
            Channel {
                delay: vec![(tau, 1.0)],
                loss: Loss::GilbertElliott {
                    p_gb: 0.1,
                    p_bg: 0.3,
                    loss_good: 0.0,
                    loss_bad: 0.0,
                },
                acks: false,
            },
        ),
        (
            "pmf with zero-probability delays",
            Channel {
                delay: vec![(tau, 1.0), (tau + 3, 0.0)],
                loss: Loss::None,
                acks: false,
            },
        ),
    ] {
        assert_eq!(json(&with(&ncs, &entries, &c, &ch)), reference, "{what}");
    }
}

#[test]
fn gilbert_elliott_with_equal_loss_in_both_states_is_bernoulli() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let voip = Voip::new(&ncs.trigger, 0.1).unwrap();
    let entries = [Entry {
        policy: &voip,
        theta: 0.1,
    }];
    let c = cfg(200);
    let b = Channel {
        delay: vec![(2, 0.6), (3, 0.4)],
        loss: Loss::Bernoulli(0.25),
        acks: true,
    };
    let ge = Channel {
        loss: Loss::GilbertElliott {
            p_gb: 0.2,
            p_bg: 0.4,
            loss_good: 0.25,
            loss_bad: 0.25,
        },
        ..b.clone()
    };
    assert_eq!(
        json(&with(&ncs, &entries, &c, &b)),
        json(&with(&ncs, &entries, &c, &ge))
    );
}

/// mse of a stable scalar plant under always-send, given the stationary
/// distribution of the controller's age of information: with age a the
/// error is the sum of the last a noises, E e² = Σ_{r<a} α^{2r} w.
fn mse_closed_form(alpha: f64, w: f64, ages: &[(usize, f64)]) -> f64 {
    ages.iter()
        .map(|&(a, p)| p * (0..a).map(|r| alpha.powi(2 * r as i32) * w).sum::<f64>())
        .sum()
}

fn scalar(delay: usize, horizon: usize) -> NcsProblem {
    let sys = voi::config::parse_system(&format!(
        "[system]\nA = [[0.9]]\nB = [[1.0]]\nW = [[1.0]]\nQ = [[1.0]]\nR = [[1.0]]\ndelay = {delay}\nhorizon = {horizon}\n"
    ))
    .unwrap();
    NcsProblem::new(&sys).unwrap()
}

fn mse_of(ncs: &NcsProblem, ch: &Channel, trials: usize) -> (f64, f64) {
    let r = with(
        ncs,
        &[Entry {
            policy: &Always as &dyn Policy,
            theta: 0.0,
        }],
        &cfg(trials),
        ch,
    );
    (r.reports[0].mse.mean, r.reports[0].mse.se)
}

#[test]
fn bernoulli_loss_matches_the_geometric_age_closed_form() {
    // Always send, delay 1, loss p: the freshest packet is 1 + j steps old
    // with probability (1 − p) p^j.
    let (p, horizon) = (0.3, 3000);
    let ncs = scalar(1, horizon);
    let ch = Channel {
        delay: vec![(1, 1.0)],
        loss: Loss::Bernoulli(p),
        acks: false,
    };
    let (mse, se) = mse_of(&ncs, &ch, 200);
    let ages: Vec<(usize, f64)> = (0..200)
        .map(|j| (1 + j, (1.0 - p) * p.powi(j as i32)))
        .collect();
    let want = mse_closed_form(0.9, 1.0, &ages);
    // The first steps (no packet yet) bias the mean by O(1/T).
    let tol = 3.0 * se + 2e-3 * want;
    assert!(
        (mse - want).abs() <= tol,
        "mse {mse} ± {se}, closed form {want}"
    );
    // And loss costs estimation quality against the lossless channel.
    let (lossless, _) = mse_of(&ncs, &Channel::constant(1), 200);
    assert!(lossless < mse);
}

#[test]
fn overtaking_packets_keep_the_freshest_and_match_the_closed_form() {
    // Delay 1 or 4 with probability 1/2 each, always send: the age is 1,
    // 2, 3 with probabilities 1/2, 1/4, 1/8, and 4 with 1/8 (the packet
    // sent 4 steps ago has arrived by then whatever its delay).
    let ncs = scalar(1, 3000);
    let ch = Channel {
        delay: vec![(1, 0.5), (4, 0.5)],
        loss: Loss::None,
        acks: false,
    };
    let (mse, se) = mse_of(&ncs, &ch, 200);
    let want = mse_closed_form(0.9, 1.0, &[(1, 0.5), (2, 0.25), (3, 0.125), (4, 0.125)]);
    let tol = 3.0 * se + 2e-3 * want;
    assert!(
        (mse - want).abs() <= tol,
        "mse {mse} ± {se}, closed form {want}"
    );
    // The trace never shows an age above 4 once the first packet is in.
    let r = with(
        &ncs,
        &[Entry {
            policy: &Always,
            theta: 0.0,
        }],
        &cfg(1),
        &ch,
    );
    let ages: Vec<usize> = r.traces[0].age.iter().flatten().copied().collect();
    assert!(ages.len() > 2900 && ages.iter().all(|&a| (1..=4).contains(&a)));
}

#[test]
fn acknowledgements_let_the_proxy_resend_after_a_loss() {
    // With acknowledgements the sensor keeps its error relative to what
    // the controller has, so after a loss it sends again at once; without
    // them it believes the controller is up to date. Paired (CRN).
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let voip = Voip::new(&ncs.trigger, 0.1).unwrap();
    let entries = [Entry {
        policy: &voip,
        theta: 0.1,
    }];
    let base = Channel {
        delay: vec![(2, 1.0)],
        loss: Loss::Bernoulli(0.4),
        acks: false,
    };
    let acked = Channel {
        acks: true,
        ..base.clone()
    };
    let r0 = with(&ncs, &entries, &cfg(400), &base);
    let r1 = with(&ncs, &entries, &cfg(400), &acked);
    let (m0, m1) = (&r0.reports[0].mse, &r1.reports[0].mse);
    // Without acknowledgements a lost packet on this unstable plant can
    // leave the controller predicting open loop for a long time while the
    // sensor, believing it up to date, stays quiet: the mse is heavy-tailed
    // (several orders of magnitude above the acknowledged case here).
    assert!(m1.mean * 10.0 < m0.mean, "acks {m1:?} vs none {m0:?}");
    assert!(
        m1.se < 0.05 * m1.mean,
        "with acknowledgements the mse is well behaved: {m1:?}"
    );
    assert!(r1.reports[0].rate.mean > r0.reports[0].rate.mean);
}

#[test]
fn bad_channels_are_refused() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let entries = [Entry {
        policy: &Always as &dyn Policy,
        theta: 0.0,
    }];
    for (ch, needle) in [
        (
            Channel {
                delay: vec![(2, 0.5), (3, 0.4)],
                loss: Loss::None,
                acks: false,
            },
            "sum to 1",
        ),
        (
            Channel {
                delay: vec![],
                loss: Loss::None,
                acks: false,
            },
            "at least one delay",
        ),
        (
            Channel {
                delay: vec![(2, 1.0)],
                loss: Loss::Bernoulli(1.5),
                acks: false,
            },
            "probability",
        ),
        (
            Channel {
                delay: vec![(2, 1.0)],
                loss: Loss::GilbertElliott {
                    p_gb: 0.0,
                    p_bg: 0.0,
                    loss_good: 0.1,
                    loss_bad: 0.9,
                },
                acks: false,
            },
            "stationary",
        ),
    ] {
        let e =
            run_with_channel(&ncs, &entries, &cfg(10), &ch, &AtomicBool::new(false)).unwrap_err();
        assert!(e.to_string().contains(needle), "{e}");
    }
}

/// One channel type for the simulator and the DP: the DP's problem for a
/// channel is exact where η is a sufficient state, averaged for a random
/// delay, and refused otherwise, with a message naming why.
#[test]
fn the_dp_problem_of_a_channel() {
    use voi::channel::{Channel, Loss};
    use voi::problem::DpModel;
    let sys = voi::preset("paper").unwrap();
    // A one-point pmf is the constant delay: the plain reduction, exactly.
    let (c3, m3) = NcsProblem::on_channel(&sys, &Channel::constant(3)).unwrap();
    let plain = NcsProblem::new(&sys.with_delay(3)).unwrap();
    assert_eq!(m3, DpModel::Exact);
    assert_eq!(c3.constant, plain.constant);
    assert_eq!(c3.trigger.stages(), plain.trigger.stages());
    for k in 0..plain.trigger.stages() {
        assert_eq!(
            voi::linalg::to_rows(c3.trigger.m(k)),
            voi::linalg::to_rows(plain.trigger.m(k))
        );
    }
    // Acknowledged i.i.d. loss: exact, with the loss on the problem.
    let lossy = Channel {
        delay: vec![(2, 1.0)],
        loss: Loss::Bernoulli(0.3),
        acks: true,
    };
    let (cl, ml) = NcsProblem::on_channel(&sys, &lossy).unwrap();
    assert_eq!((ml, cl.trigger.loss()), (DpModel::Exact, 0.3));
    // A random delay: the averaged weight, as long as the longest horizon
    // of stages (the shortest delay's).
    let random = Channel {
        delay: vec![(1, 0.5), (4, 0.5)],
        loss: Loss::None,
        acks: false,
    };
    let (cr, mr) = NcsProblem::on_channel(&sys, &random).unwrap();
    assert_eq!(mr, DpModel::AveragedWeight);
    assert_eq!(cr.trigger.stages(), sys.with_delay(1).stages());
    // What the DP cannot model is refused.
    for (ch, why) in [
        (
            Channel {
                acks: false,
                ..lossy.clone()
            },
            "without acknowledgements",
        ),
        (
            Channel {
                loss: Loss::GilbertElliott {
                    p_gb: 0.1,
                    p_bg: 0.5,
                    loss_good: 0.0,
                    loss_bad: 0.9,
                },
                ..lossy.clone()
            },
            "bursty loss",
        ),
        (
            Channel {
                loss: Loss::Bernoulli(0.1),
                acks: true,
                ..random.clone()
            },
            "random delay",
        ),
    ] {
        let e = NcsProblem::on_channel(&sys, &ch).unwrap_err().to_string();
        assert!(e.contains(why) && e.contains("simulate it instead"), "{e}");
    }
}

/// The paired model gap of `run_paired_with_model` is an unbiased estimate
/// of E[Ψ_true − Ψ_model]: for the exact model of the channel (the
/// paper's constant delay; acknowledged loss with the lossy problem) it is
/// zero, whatever the policy, within three of its standard errors; and
/// its standard error is far below that of the total cost itself (the
/// point of pairing). Under a spread delay pmf the averaged model's gap is
/// resolved: nonzero by many standard errors for the optimum-like rule.
#[test]
fn the_paired_model_gap_is_zero_for_an_exact_model() {
    let sys = voi::preset("paper").unwrap();
    let ncs = NcsProblem::new(&sys).unwrap();
    let c = McConfig {
        trials: 4000,
        seed: 9,
        trace_trial: None,
    };
    let stop = AtomicBool::new(false);
    for ch in [
        Channel::constant(sys.delay()),
        Channel {
            delay: vec![(sys.delay(), 1.0)],
            loss: Loss::Bernoulli(0.3),
            acks: true,
        },
    ] {
        let (model, _) = NcsProblem::on_channel(&sys, &ch).unwrap();
        let voip = Voip::new(&model.trigger, 0.3).unwrap();
        let entries = [
            Entry {
                policy: &voip,
                theta: 0.3,
            },
            Entry {
                policy: &Always,
                theta: 0.3,
            },
        ];
        let (res, gaps) =
            voi::montecarlo::run_paired_with_model(&ncs, &entries, &c, &ch, &stop, &model).unwrap();
        assert_eq!(gaps.len(), 2);
        for (rep, g) in res.reports.iter().zip(&gaps) {
            eprintln!(
                "{:?} {}: gap {:.2e} ± {:.1e}, total se {:.1e}",
                ch.loss, rep.policy, g.mean, g.se, rep.total_cost.se
            );
            assert!(
                g.mean.abs() <= 3.0 * g.se,
                "{}: gap {} ± {}",
                rep.policy,
                g.mean,
                g.se
            );
            assert!(
                g.se < 0.5 * rep.total_cost.se,
                "{}: pairing does not pay",
                rep.policy
            );
        }
        // The plain run is the same run.
        let plain = with(&ncs, &entries, &c, &ch);
        assert_eq!(json(&plain), json(&res));
    }
}

/// `compare_on_channel` builds each rule for the problem its definition
/// names, against the same rules built and valued one by one: under a
/// random delay the paper's VoIP on the configured system (valued on the
/// averaged problem, boxes widened as needed), the loss-aware proxy on the
/// averaged problem — where it is the plain rule of the averaged weight,
/// `voip_avg_delay` — and the optimum there; under loss the AoI rule and
/// the age optimum on the lossy problem. Equal to the bit: the same
/// recursion on the same grids.
#[test]
fn compare_on_channel_builds_each_rule_for_its_problem() {
    use voi_solvers::compare::{compare_on_channel, evaluate, evaluate_widening, BuiltFor};
    use voi_solvers::{PolicyId, SolveOptions};
    let sys = voi::preset("paper").unwrap();
    let theta = 0.3;
    let opts = SolveOptions::default();
    let d = sys.delay();
    let random = Channel {
        delay: vec![(d, 0.5), (d + 1, 0.5)],
        loss: Loss::None,
        acks: false,
    };
    let ids = [PolicyId::Optimal, PolicyId::Voip, PolicyId::VoipLossAware];
    let on = compare_on_channel(&sys, &random, theta, &ids, &opts).unwrap();
    let (averaged, model) = NcsProblem::on_channel(&sys, &random).unwrap();
    assert_eq!(on.model, model);
    let configured = NcsProblem::new(&sys).unwrap();
    let r = &on.comparison.results;
    let labels: Vec<String> = r.iter().map(|c| c.label()).collect();
    assert_eq!(labels, ["optimal", "voip", "voip_avg_delay"]);
    assert_eq!(r[1].built_for, BuiltFor::Configured);
    assert_eq!(r[2].built_for, BuiltFor::Channel(model));
    let paper = Voip::new(&configured.trigger, theta).unwrap();
    let paper_ev = evaluate_widening(&averaged.trigger, theta, &paper, &opts).unwrap();
    assert_eq!(r[1].evaluation.cost, paper_ev.cost);
    assert_eq!(r[1].evaluation.sends, paper_ev.sends);
    let avg = Voip::new(&averaged.trigger, theta).unwrap();
    let avg_ev = evaluate(&averaged.trigger, theta, &avg, &opts).unwrap();
    assert_eq!(r[2].evaluation.cost, avg_ev.cost);
    let opt = voi_solvers::dp::solve(&averaged.trigger, theta, &opts).unwrap();
    assert_eq!(r[0].evaluation.cost, opt.evaluate(&opts).unwrap().cost);
    // The two rules differ, and neither beats the optimum of the problem
    // by more than the grid's discretisation estimate (the grid's
    // valuations of a rule and of the optimum err by up to about it).
    assert_ne!(paper_ev.cost, avg_ev.cost);
    let target = voi_solvers::Target::Plant(&on.ncs);
    let optimal = on.comparison.optimal_cost().unwrap();
    let backward = on.comparison.backward_cost(&target).unwrap();
    let disc = voi_solvers::discretisation_error(&target, theta, &opts, backward)
        .unwrap()
        .error;
    assert!(disc.is_finite() && disc > 0.0);
    for c in &r[1..] {
        assert!(
            c.metrics.total_cost >= optimal - disc,
            "{}: {} below {optimal} − {disc}",
            c.label(),
            c.metrics.total_cost
        );
    }

    let lossy = Channel {
        delay: vec![(d, 1.0)],
        loss: Loss::Bernoulli(0.3),
        acks: true,
    };
    let ids = [PolicyId::Voip, PolicyId::Aoi, PolicyId::AgeOptimal];
    let on = compare_on_channel(&sys, &lossy, theta, &ids, &opts).unwrap();
    let r = &on.comparison.results;
    let built: Vec<BuiltFor> = r.iter().map(|c| c.built_for).collect();
    let exact = BuiltFor::Channel(voi::problem::DpModel::Exact);
    assert_eq!(built, [BuiltFor::Configured, exact, exact]);
    let lossy_ncs = configured.with_loss(0.3).unwrap();
    // The AoI rule of the lossy problem discounts by the delivery (a rule
    // of its own, not the configured one's).
    let aoi = voi::policy::Aoi::new(&lossy_ncs.trigger, theta).unwrap();
    let aoi_ev = evaluate(&lossy_ncs.trigger, theta, &aoi, &opts).unwrap();
    assert_eq!(r[1].evaluation.cost, aoi_ev.cost);
    let plain = voi::policy::Aoi::new(&configured.trigger, theta).unwrap();
    let plain_ev = evaluate(&lossy_ncs.trigger, theta, &plain, &opts).unwrap();
    assert_ne!(plain_ev.cost, aoi_ev.cost);
    let (age_ev, _) = voi_solvers::age::age_optimal(&lossy_ncs.trigger, theta).unwrap();
    assert_eq!(r[2].evaluation.cost, age_ev.cost);
    // On the configured channel itself every rule is the configured one's.
    let on = compare_on_channel(&sys, &Channel::constant(d), theta, &ids, &opts).unwrap();
    assert!(on
        .comparison
        .results
        .iter()
        .all(|c| c.built_for == BuiltFor::Configured));
}

/// `simulate_policy` builds each rule for the problem its definition names
/// (the same as `compare_on_channel`): under acknowledged loss the AoI rule
/// of the lossy problem, whose run is that of `Aoi::new` on it to the bit;
/// the paper's VoIP of the configured system. The record labels a rule of
/// a random delay's averaged problem by its name there.
#[test]
fn simulate_builds_each_rule_for_its_problem() {
    use voi_solvers::compare::BuiltFor;
    use voi_solvers::simulate::simulate_policy;
    use voi_solvers::{PolicyId, SolveOptions};
    let sys = voi::preset("paper").unwrap();
    let ncs = NcsProblem::new(&sys).unwrap();
    let theta = 0.3;
    let opts = SolveOptions::default();
    let stop = AtomicBool::new(false);
    let c = McConfig {
        trials: 400,
        seed: 3,
        trace_trial: None,
    };
    let lossy = Channel {
        delay: vec![(sys.delay(), 1.0)],
        loss: Loss::Bernoulli(0.3),
        acks: true,
    };
    let sim =
        |id, ch: &Channel| simulate_policy(&ncs, id, theta, ch, &c, &opts, &stop, None).unwrap();
    let aoi = sim(PolicyId::Aoi, &lossy);
    assert_eq!(
        aoi.built_for,
        BuiltFor::Channel(voi::problem::DpModel::Exact)
    );
    let rule = voi::policy::Aoi::new(&ncs.with_loss(0.3).unwrap().trigger, theta).unwrap();
    let direct = with(
        &ncs,
        &[Entry {
            policy: &rule,
            theta,
        }],
        &c,
        &lossy,
    );
    assert_eq!(
        serde_json::to_string(&aoi.report).unwrap(),
        serde_json::to_string(&direct.reports[0]).unwrap()
    );
    assert_eq!(sim(PolicyId::Voip, &lossy).built_for, BuiltFor::Configured);
    let random = Channel {
        delay: vec![(sys.delay(), 0.5), (sys.delay() + 1, 0.5)],
        loss: Loss::None,
        acks: false,
    };
    let avg = sim(PolicyId::VoipLossAware, &random);
    let record = avg.record(&sys, &random, c.seed);
    assert_eq!(record.policy, "voip_avg_delay");
    assert_eq!(record.rule_built_for, avg.built_for.describe());
}
