//! Monte Carlo throughput on the paper preset (plant-steps per second).
//!
//! `cargo bench --bench monte_carlo`; one plant-step is one step of one
//! trial under one policy.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use voi::montecarlo::{plant_steps, run, Entry, McConfig};
use voi::policy::{Periodic, Voip};
use voi::NcsProblem;

fn bench(c: &mut Criterion) {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let voip = Voip::new(&ncs.trigger, 0.3).unwrap();
    let per = Periodic::new(3, 0).unwrap();
    let trials = 1000;
    let mut g = c.benchmark_group("monte_carlo/paper");
    g.sample_size(20);
    for (name, entries) in [
        (
            "voip_theta0.3",
            vec![Entry {
                policy: &voip as &dyn voi::policy::Policy,
                theta: 0.3,
            }],
        ),
        (
            "periodic_p3",
            vec![Entry {
                policy: &per as &dyn voi::policy::Policy,
                theta: 0.3,
            }],
        ),
    ] {
        let steps = plant_steps(&ncs, trials, entries.len());
        g.throughput(Throughput::Elements(steps));
        g.bench_function(format!("{name}/trials{trials}"), |b| {
            b.iter(|| {
                run(
                    &ncs,
                    &entries,
                    &McConfig {
                        trials,
                        seed: 7,
                        trace_trial: None,
                    },
                )
                .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
