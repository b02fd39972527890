//! One step of N = 10^6 loops of dimension 2 on one channel (c = N/10),
//! for the top-c VoIP scheduler (including the partial selection) and the
//! price scheme; throughput in loop-steps per second.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use voi::multiloop::{FamilySpec, Scheduler, Simulation};

const N: usize = 1_000_000;

fn bench(c: &mut Criterion) {
    let family = FamilySpec::new(8, 1, 2);
    let types = family.loop_types().unwrap();
    let assignment = family.assignment(N);
    let mut g = c.benchmark_group("multiloop_step");
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(20);
    // A price that makes roughly a tenth of the loops attempt once the
    // run is warm (the scale binary calibrates it exactly).
    for (name, sched) in [
        ("top_voip_1e6_dim2", Scheduler::TopVoip),
        ("price_1e6_dim2", Scheduler::Price { theta: 8.0 }),
    ] {
        let mut sim = Simulation::new(&types, &assignment, N / 10, sched, 3).unwrap();
        // Warm up past the start at η = 0.
        sim.run(30);
        g.bench_function(name, |b| b.iter(|| sim.step()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
