//! Monte Carlo throughput (plant-steps per second) on 1-, 2- and 3-D plants.
//!
//! `cargo bench --bench monte_carlo`; one plant-step is one step of one
//! trial under one policy. The 2-D plant is the paper preset; the 1-D and
//! 3-D plants have the same delay and horizon. Each benchmark prints the
//! estimated total cost next to its time, so a speed-up that changes the
//! answer shows.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use voi::config::parse_system;
use voi::montecarlo::{plant_steps, run, Entry, McConfig};
use voi::policy::{Periodic, Policy, Voip};
use voi::{NcsProblem, System};

const SCALAR: &str = r#"
[system]
A = [[1.15]]
B = [[0.1]]
W = [[0.001]]
Q = [[1.0]]
R = [[1.0]]
delay = 2
horizon = 150
"#;

const THREE: &str = include_str!("three_dim.toml");

fn bench(c: &mut Criterion) {
    let systems: Vec<(&str, System)> = vec![
        ("1d", parse_system(SCALAR).unwrap()),
        ("paper_2d", voi::preset("paper").unwrap()),
        ("3d", parse_system(THREE).unwrap()),
    ];
    let trials = 1000;
    let cfg = McConfig {
        trials,
        seed: 7,
        trace_trial: None,
    };
    let mut g = c.benchmark_group("monte_carlo");
    g.sample_size(20);
    for (sys_name, sys) in &systems {
        let ncs = NcsProblem::new(sys).unwrap();
        let voip = Voip::new(&ncs.trigger, 0.3).unwrap();
        let per = Periodic::new(3, 0).unwrap();
        let policies: [(&str, &dyn Policy); 2] = [("voip_theta0.3", &voip), ("periodic_p3", &per)];
        for (name, policy) in policies {
            let entries = [Entry { policy, theta: 0.3 }];
            let result = run(&ncs, &entries, &cfg).unwrap();
            let est = &result.reports[0].total_cost;
            eprintln!(
                "{sys_name}/{name}: total cost {:.6} ± {:.6} (SE), rate {:.4}",
                est.mean, est.se, result.reports[0].rate.mean
            );
            g.throughput(Throughput::Elements(plant_steps(&ncs, trials, 1)));
            g.bench_function(format!("{sys_name}/{name}/trials{trials}"), |b| {
                b.iter(|| run(&ncs, &entries, &cfg).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
