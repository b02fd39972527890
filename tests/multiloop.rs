//! Many loops on one channel (`voi::multiloop`): closed-form oracles,
//! the price calibration on an independent seed, determinism across
//! thread counts, the ordering of schedulers, and refused inputs.

use std::sync::Arc;
use voi::model::SystemSpec;
use voi::multiloop::{
    bytes_per_loop, calibrate_price, simulate, FamilySpec, LoopType, PriceOptions, Scheduler,
    ScoreFn, Simulation,
};

fn eye(n: usize, v: f64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { v } else { 0.0 }).collect())
        .collect()
}

fn loop_type(a: Vec<Vec<f64>>, b: Vec<Vec<f64>>, w: Vec<Vec<f64>>, delay: i64) -> LoopType {
    let n = a.len();
    let m = b[0].len();
    let sys = SystemSpec {
        a,
        b,
        w,
        q: eye(n, 1.0),
        r: eye(m, 1.0),
        qf: None,
        r0: None,
        delay,
        horizon: 10,
    }
    .check()
    .unwrap();
    LoopType::from_system(&sys).unwrap()
}

fn scalar(a: f64, w: f64, delay: i64) -> LoopType {
    loop_type(vec![vec![a]], vec![vec![1.0]], vec![vec![w]], delay)
}

fn stable_2d() -> LoopType {
    loop_type(
        vec![vec![0.7, 0.3], vec![-0.2, 0.6]],
        vec![vec![0.0], vec![1.0]],
        vec![vec![1.0, 0.3], vec![0.3, 0.5]],
        1,
    )
}

fn unstable_2d() -> LoopType {
    let (r, p) = (1.1f64, 0.5f64);
    loop_type(
        vec![
            vec![r * p.cos(), -r * p.sin()],
            vec![r * p.sin(), r * p.cos()],
        ],
        vec![vec![0.0], vec![1.0]],
        eye(2, 1.0),
        2,
    )
}

/// 2×2 row-major helpers for the oracles (independent of the library's
/// linear algebra).
fn mul(a: &[f64], b: &[f64]) -> [f64; 4] {
    [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    ]
}
fn transpose(a: &[f64]) -> [f64; 4] {
    [a[0], a[2], a[1], a[3]]
}
fn tr_prod(a: &[f64], b: &[f64]) -> f64 {
    let p = mul(a, b);
    p[0] + p[3]
}

#[test]
fn full_capacity_costs_exactly_the_constant() {
    let types = vec![stable_2d(), unstable_2d()];
    let assignment: Vec<u32> = (0..500).map(|i| (i % 2) as u32).collect();
    let m = types.clone();
    let exact: ScoreFn = Arc::new(move |t, e: &[f64]| {
        let mm = &m[t].m;
        e[0] * (mm[0] * e[0] + mm[1] * e[1]) + e[1] * (mm[2] * e[0] + mm[3] * e[1])
    });
    for sched in [
        Scheduler::TopVoip,
        Scheduler::TopAoi,
        Scheduler::TopExactVoi(exact),
        Scheduler::RoundRobin,
        Scheduler::Random,
        Scheduler::Price { theta: -1.0 },
    ] {
        let name = sched.name();
        for c in [500, 501, 10_000] {
            let r = simulate(&types, &assignment, c, sched.clone(), 200, 5).unwrap();
            for (i, &j) in r.costs.iter().enumerate() {
                // Every loop delivers at every step: δ̄ = 1, no scheduling cost.
                assert_eq!(
                    j, types[assignment[i] as usize].constant,
                    "{name} c={c} loop {i}"
                );
            }
            assert_eq!(r.summary.delivered, 500 * 200, "{name}");
            assert_eq!(r.summary.drops, 0);
            assert_eq!(r.summary.attempt_rate, 1.0);
            assert!((r.summary.utilisation - 500.0 / c as f64).abs() < 1e-12);
        }
    }
    // The constant itself: tr(PW) + tr(ΓΣ_τ) for a scalar loop without
    // delay is tr(PW) = P·W with P the scalar DARE root.
    let (a, w) = (1.2, 0.5);
    let t = scalar(a, w, 0);
    // P = 1 + a²P − a²P²/(1+P)  ⇔  P² − a²P − 1 = 0 (B = Q = R = 1).
    let p = 0.5 * (a * a + (a.powi(4) + 4.0).sqrt());
    assert!(
        (t.constant - p * w).abs() < 1e-9 * p,
        "{} vs {}",
        t.constant,
        p * w
    );
}

#[test]
fn zero_capacity_on_a_stable_type_matches_the_lyapunov_sum() {
    let t = stable_2d();
    let (n_loops, steps) = (4000usize, 1000usize);
    let assignment = vec![0u32; n_loops];
    let r = simulate(
        std::slice::from_ref(&t),
        &assignment,
        0,
        Scheduler::TopVoip,
        steps,
        11,
    )
    .unwrap();
    assert_eq!(r.summary.delivered, 0);
    // E mean_k η_k'Mη_k = (1/T) Σ_{k<T} tr(M Σ_k), Σ_{k+1} = AΣ_kA' + W.
    let (a, w, m) = (&t.a, &t.w, &t.m);
    let mut sigma = [0.0; 4];
    let mut total = 0.0;
    for _ in 0..steps {
        total += tr_prod(m, &sigma);
        let asa = mul(&mul(a, &sigma), &transpose(a));
        sigma = [asa[0] + w[0], asa[1] + w[1], asa[2] + w[2], asa[3] + w[3]];
    }
    let expected = t.constant + total / steps as f64;
    let s = &r.summary;
    assert!(
        (s.mean_cost - expected).abs() < 3.0 * s.cost_se,
        "mean {} expected {} se {}",
        s.mean_cost,
        expected,
        s.cost_se
    );
    // And the stationary limit tr(MΣ_∞) (Lyapunov Σ = AΣA' + W, solved
    // here by the doubling iteration) is close: the start at η = 0 only
    // lowers the first few steps.
    let (mut s_inf, mut ak) = ([w[0], w[1], w[2], w[3]], [a[0], a[1], a[2], a[3]]);
    for _ in 0..40 {
        let add = mul(&mul(&ak, &s_inf), &transpose(&ak));
        s_inf = [
            s_inf[0] + add[0],
            s_inf[1] + add[1],
            s_inf[2] + add[2],
            s_inf[3] + add[3],
        ];
        ak = mul(&ak, &ak);
    }
    let limit = tr_prod(m, &s_inf);
    let finite = expected - t.constant;
    assert!(
        finite < limit && finite > 0.98 * limit,
        "{finite} vs {limit}"
    );
}

#[test]
fn round_robin_follows_the_deterministic_age_cycle() {
    // N identical scalar loops, c = 1: loop i is delivered at the steps
    // k ≡ i (mod N); between deliveries its η has variance Σ_age, with
    // Σ_j = W(1 − a^{2j})/(1 − a²) and age j steps since the delivery
    // (j = k before the first one, from η_0 = 0).
    let (a, w, nl, steps) = (1.1f64, 0.7f64, 8usize, 4000usize);
    let t = scalar(a, w, 1);
    let m = t.m[0];
    let sigma = |j: usize| w * (1.0 - a.powi(2 * j as i32)) / (1.0 - a * a);
    let mut expected = 0.0;
    for i in 0..nl {
        let mut last: Option<usize> = None;
        let mut total = 0.0;
        for k in 0..steps {
            if k % nl == i {
                last = Some(k);
                continue;
            }
            let age = match last {
                Some(s) => k - s,
                None => k,
            };
            total += m * sigma(age);
        }
        expected += t.constant + total / steps as f64;
    }
    expected /= nl as f64;
    let assignment = vec![0u32; nl];
    let seeds = 40;
    let means: Vec<f64> = (0..seeds)
        .map(|s| {
            let r = simulate(
                std::slice::from_ref(&t),
                &assignment,
                1,
                Scheduler::RoundRobin,
                steps,
                100 + s,
            )
            .unwrap();
            // The schedule itself: exactly one delivery per loop per N steps.
            assert_eq!(r.summary.delivered, steps as u64);
            for d in &r.delivery_rates {
                assert_eq!(*d, (steps / nl) as f64 / steps as f64);
            }
            r.summary.mean_cost
        })
        .collect();
    let mean = means.iter().sum::<f64>() / seeds as f64;
    let var = means.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (seeds - 1) as f64;
    let se = (var / seeds as f64).sqrt();
    assert!(
        (mean - expected).abs() < 3.0 * se,
        "mean {mean} expected {expected} se {se}"
    );
}

#[test]
fn calibrated_price_meets_the_rate_on_another_seed() {
    let family = FamilySpec::new(8, 3, 2);
    let types = family.loop_types().unwrap();
    let nl = 2000;
    let assignment = family.assignment(nl);
    let c = 100;
    // Over the evaluation seeds 2..=11 (calibration seed 1) the rate of
    // this setting deviated from c/N by −0.63 % … +0.55 %: the 1 %
    // requirement holds with that margin, not more.
    let steps = 2000;
    let cal = calibrate_price(&types, &assignment, c, steps, 1, &PriceOptions::default()).unwrap();
    let target = c as f64 / nl as f64;
    assert!((cal.rate - target).abs() <= 1e-3 * target, "{cal:?}");
    let r = simulate(
        &types,
        &assignment,
        c,
        Scheduler::Price { theta: cal.theta },
        steps,
        2,
    )
    .unwrap();
    let rate = r.summary.attempt_rate;
    assert!(
        (rate - target).abs() <= 0.01 * target,
        "rate {rate} target {target} theta {}",
        cal.theta
    );
    // Congestion: some attempts are dropped, the channel is never over
    // capacity, deliveries never exceed attempts.
    let s = &r.summary;
    assert!(s.drops > 0 && s.delivered + s.drops == s.attempts);
    assert!(s.delivered <= (c * steps) as u64);
    // The rate is non-increasing in θ (on one seed, over a coarse ladder).
    let mut last = f64::INFINITY;
    for f in [0.25, 0.5, 1.0, 2.0, 4.0] {
        let r = simulate(
            &types,
            &assignment[..500],
            25,
            Scheduler::Price {
                theta: f * cal.theta,
            },
            500,
            9,
        )
        .unwrap();
        assert!(r.summary.attempt_rate <= last);
        last = r.summary.attempt_rate;
    }
    // A subsample calibration lands near the same price.
    let sub = calibrate_price(
        &types,
        &assignment,
        c,
        1000,
        1,
        &PriceOptions {
            sample: Some(1000),
            ..PriceOptions::default()
        },
    )
    .unwrap();
    assert_eq!((sub.loops, sub.capacity), (1000, 50));
    assert!((sub.theta / cal.theta - 1.0).abs() < 0.1, "{sub:?} {cal:?}");
}

fn all_schedulers(types: &[LoopType]) -> Vec<Scheduler> {
    let m: Vec<Vec<f64>> = types.iter().map(|t| t.m.clone()).collect();
    vec![
        Scheduler::TopVoip,
        Scheduler::TopExactVoi(Arc::new(move |t, e: &[f64]| {
            // Any per-type score will do; this one is not the proxy's.
            let mm = &m[t];
            (e[0] * mm[0] * e[0] + e[1] * mm[3] * e[1]).sqrt() + t as f64
        })),
        Scheduler::TopAoi,
        Scheduler::RoundRobin,
        Scheduler::Random,
        Scheduler::Price { theta: 5.0 },
    ]
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let family = FamilySpec::new(5, 8, 2);
    let types = family.loop_types().unwrap();
    let assignment = family.assignment(30_000);
    let run = |threads: usize, sched: &Scheduler| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| simulate(&types, &assignment, 3000, sched.clone(), 40, 77).unwrap())
    };
    for sched in all_schedulers(&types) {
        let one = run(1, &sched);
        let three = run(3, &sched);
        assert_eq!(one.summary, three.summary, "{}", sched.name());
        assert_eq!(one.costs, three.costs, "{}", sched.name());
        assert_eq!(one.attempt_rates, three.attempt_rates);
        assert_eq!(one.delivery_rates, three.delivery_rates);
    }
}

#[test]
fn top_c_sends_exactly_c_and_the_exact_hook_reproduces_voip() {
    let family = FamilySpec::new(4, 21, 2);
    let types = family.loop_types().unwrap();
    let assignment = family.assignment(3000);
    let voip = simulate(&types, &assignment, 300, Scheduler::TopVoip, 300, 4).unwrap();
    assert_eq!(voip.summary.delivered, 300 * 300);
    assert_eq!(voip.summary.attempt_rate, 0.1);
    assert_eq!(voip.summary.utilisation, 1.0);
    // The same score through the exact-VoI hook gives the same run.
    let m: Vec<Vec<f64>> = types.iter().map(|t| t.m.clone()).collect();
    let proxy = Scheduler::TopExactVoi(Arc::new(move |t, e: &[f64]| {
        let mm = &m[t];
        let mut s = 0.0;
        for i in 0..2 {
            let mut r = 0.0;
            for j in 0..2 {
                r += mm[i * 2 + j] * e[j];
            }
            s += e[i] * r;
        }
        s
    }));
    let hooked = simulate(&types, &assignment, 300, proxy, 300, 4).unwrap();
    assert_eq!(hooked.costs, voip.costs);
    // c above N behaves as c = N.
    let a = simulate(&types, &assignment[..100], 100, Scheduler::TopAoi, 50, 4).unwrap();
    let b = simulate(&types, &assignment[..100], 1000, Scheduler::TopAoi, 50, 4).unwrap();
    assert_eq!(a.costs, b.costs);
}

#[test]
fn voip_beats_round_robin_and_random_on_identical_loops() {
    let t = unstable_2d();
    let assignment = vec![0u32; 1000];
    let types = std::slice::from_ref(&t);
    let part = |s: Scheduler| {
        let r = simulate(types, &assignment, 100, s, 2000, 31).unwrap();
        r.summary.mean_cost - t.constant
    };
    let voip = part(Scheduler::TopVoip);
    let rr = part(Scheduler::RoundRobin);
    let random = part(Scheduler::Random);
    let aoi = part(Scheduler::TopAoi);
    assert!(voip < 0.8 * rr, "voip {voip} rr {rr}");
    assert!(voip < 0.8 * random, "voip {voip} random {random}");
    // On identical loops the AoI ranking serves the oldest first: it is
    // round robin up to ties, and random (ages vary) is worse than both.
    assert!(
        rr < random && aoi < random,
        "rr {rr} aoi {aoi} random {random}"
    );
}

#[test]
fn bad_inputs_are_refused_with_a_reason() {
    let t2 = stable_2d();
    let t1 = scalar(0.5, 1.0, 0);
    let err = |r: voi::Result<voi::multiloop::MultiResult>| r.unwrap_err().to_string();
    let e = err(simulate(
        std::slice::from_ref(&t2),
        &[],
        1,
        Scheduler::TopVoip,
        10,
        1,
    ));
    assert!(e.contains("at least one loop"), "{e}");
    let e = err(simulate(
        &[t2.clone(), t1.clone()],
        &[0, 1],
        1,
        Scheduler::TopVoip,
        10,
        1,
    ));
    assert!(e.contains("dimension"), "{e}");
    let e = err(simulate(&[], &[0], 1, Scheduler::TopVoip, 10, 1));
    assert!(e.contains("at least one loop type"), "{e}");
    let e = err(simulate(
        std::slice::from_ref(&t1),
        &[0, 1],
        1,
        Scheduler::TopVoip,
        10,
        1,
    ));
    assert!(e.contains("assignment[1]"), "{e}");
    for theta in [f64::NAN, f64::INFINITY] {
        let e = Simulation::new(
            std::slice::from_ref(&t1),
            &[0],
            1,
            Scheduler::Price { theta },
            1,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("theta"), "{e}");
    }
    let e = err(simulate(
        std::slice::from_ref(&t1),
        &[0],
        1,
        Scheduler::TopVoip,
        0,
        1,
    ));
    assert!(e.contains("steps"), "{e}");
    let e = calibrate_price(
        std::slice::from_ref(&t1),
        &[0, 0],
        0,
        10,
        1,
        &PriceOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("capacity"), "{e}");
    // One state more than the fixed-size kernels.
    let n = voi::multiloop::MAX_DIM + 1;
    let sys = SystemSpec {
        a: eye(n, 0.5),
        b: eye(n, 1.0),
        w: eye(n, 1.0),
        q: eye(n, 1.0),
        r: eye(n, 1.0),
        qf: None,
        r0: None,
        delay: 0,
        horizon: 1,
    }
    .check()
    .unwrap();
    let e = LoopType::from_system(&sys).unwrap_err().to_string();
    assert!(
        e.contains(&format!("n = 1 to {}", voi::multiloop::MAX_DIM)),
        "{e}"
    );
    let mut f = FamilySpec::new(3, 1, 2);
    f.angle = [0.0, 1.0];
    f.single_input = true;
    assert!(f.check().unwrap_err().to_string().contains("angle"));
    let f = FamilySpec::new(0, 1, 2);
    assert!(f.check().is_err());
}

#[test]
fn family_mixes_stable_and_unstable_types_and_memory_is_bounded() {
    let f = FamilySpec::new(32, 5, 2);
    let types = f.loop_types().unwrap();
    assert!(types.iter().any(|t| t.spectral_radius < 1.0));
    assert!(types.iter().any(|t| t.spectral_radius > 1.0));
    assert!(types.iter().all(|t| t.tau <= 3));
    let a = f.assignment(32_000);
    for k in 0..32u32 {
        let count = a.iter().filter(|&&t| t == k).count();
        assert!((800..1200).contains(&count), "type {k}: {count}");
    }
    // η (16) + stream (32) + type (4) + cost (8) + counters (8) + score (8)
    // + flag (1) + selection key (16) + age (4).
    assert_eq!(bytes_per_loop(2), 97);
    assert_eq!(bytes_per_loop(1), 89);
}
