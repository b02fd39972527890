//! Proxy against exact, the benchmark a user asks for: the per-decision
//! cost of the VoI proxy and of the exact-VoI lookup (ns per decision),
//! the one-off cost of the exact solve, and the cost gap they buy.
//!
//! `cargo bench --bench proxy_vs_exact`; prints the table of quality next
//! to the criterion timings.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use voi::policy::{Policy, SensorView, Voip};
use voi::NcsProblem;
use voi_solvers::{compare, dp, PolicyId, SolveOptions, Target};

fn bench(c: &mut Criterion) {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let tp = &ncs.trigger;
    let theta = 0.3;
    let opts = SolveOptions::default();
    let cmp = compare(
        &Target::Plant(&ncs),
        theta,
        &[PolicyId::Optimal, PolicyId::Voip],
        &opts,
    )
    .unwrap();
    let sol = cmp.solution.clone().unwrap();
    let exact = sol.policy();
    let voip = Voip::new(tp, theta).unwrap();
    // The quality the two buy, from the exact evaluation.
    let (mo, mv) = (
        cmp.metrics(PolicyId::Optimal).unwrap(),
        cmp.metrics(PolicyId::Voip).unwrap(),
    );
    eprintln!(
        "paper preset, θ = {theta}: total cost optimal {:.6} (rate {:.4}), proxy {:.6} (rate {:.4}); the proxy's gap {:.2} %",
        mo.total_cost,
        mo.rate,
        mv.total_cost,
        mv.rate,
        100.0 * (mv.total_cost - mo.total_cost) / mo.total_cost
    );
    // Sensor errors as the loop sees them: a spread of η around the
    // switching surface (scaled to the proxy's threshold).
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
    let scale = [0.15, 0.05];
    let etas: Vec<[f64; 2]> = (0..4096)
        .map(|_| {
            let z: [f64; 2] = [
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            ];
            [z[0] * scale[0], z[1] * scale[1]]
        })
        .collect();
    let decide_all = |p: &dyn Policy| {
        let mut sends = 0usize;
        for (i, e) in etas.iter().enumerate() {
            let v = SensorView {
                k: i % tp.stages(),
                eta: e,
                since_send: None,
            };
            sends += p.decide(black_box(&v)) as usize;
        }
        sends
    };
    let agree = etas
        .iter()
        .enumerate()
        .filter(|(i, e)| {
            let v = SensorView {
                k: i % tp.stages(),
                eta: &e[..],
                since_send: None,
            };
            exact.decide(&v) == voip.decide(&v)
        })
        .count();
    eprintln!(
        "on {} sampled (k, η): the proxy sends at {}, the optimum at {}, they agree on {:.1} %",
        etas.len(),
        decide_all(&voip),
        decide_all(&exact),
        100.0 * agree as f64 / etas.len() as f64
    );
    let mut g = c.benchmark_group("proxy_vs_exact/paper_theta0.3");
    g.throughput(Throughput::Elements(etas.len() as u64));
    g.bench_function("voip_decision_x4096", |b| b.iter(|| decide_all(&voip)));
    g.bench_function("exact_voi_lookup_x4096", |b| b.iter(|| decide_all(&exact)));
    g.finish();
    let mut g = c.benchmark_group("proxy_vs_exact/paper_theta0.3");
    g.sample_size(10);
    g.bench_function("exact_solve_once_grid65", |b| {
        b.iter(|| dp::solve(tp, theta, &opts).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
