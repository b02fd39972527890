//! The multiloop experiment on its quick spec: every file is written, the
//! CSV parses with finite numbers where they must be, the figures are
//! valid PNGs of sensible size, the invariants of the model hold, the
//! shipped default spec parses, and bad specs are refused with one line.

use crate::common;
use crate::common::{ok, scratch};
use crate::renewal;
use std::collections::HashMap;
use std::path::PathBuf;
use voi::multiloop::{simulate_after_burn_in, Scheduler};
use voi_experiments::multiloop::{parse_multi_spec, run, SchedulerName, Study, MULTILOOP_SPEC};

const QUICK: &str = include_str!("../specs/multiloop_quick.toml");

#[test]
fn quick_spec_writes_every_output_and_the_invariants_hold() {
    let spec = parse_multi_spec(QUICK).unwrap();
    let dir = scratch("multiloop", "quick");
    let summary = run(&spec, &dir, true).unwrap();
    for f in [
        "multiloop.csv",
        "summary.json",
        "spec.toml",
        "cost_vs_c.png",
        "cost_vs_c.svg",
        "cost_distribution.png",
        "cost_distribution.svg",
    ] {
        let p = dir.join(f);
        assert!(
            p.is_file() && std::fs::metadata(&p).unwrap().len() > 100,
            "{f}"
        );
        assert!(summary.files.iter().any(|x| x == f), "{f} not listed");
    }
    // The CSV: header, one row per (c, scheduler), numbers finite.
    let text = std::fs::read_to_string(dir.join("multiloop.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "c",
        "scheduler",
        "mean_cost",
        "p50",
        "p90",
        "p99",
        "worst",
        "rate",
        "utilisation",
        "drops",
        "theta",
    ] {
        assert!(header.contains(&col), "missing column {col}");
    }
    let rows: Vec<HashMap<&str, &str>> = lines
        .map(|l| header.iter().copied().zip(l.split(',')).collect())
        .collect();
    assert_eq!(rows.len(), spec.capacities.len() * spec.schedulers.len());
    let val = |r: &HashMap<&str, &str>, k: &str| -> f64 { r[k].parse::<f64>().unwrap() };
    let n = spec.n_loops() as f64;
    for r in &rows {
        let c: f64 = val(r, "c");
        for k in [
            "mean_cost",
            "p50",
            "p90",
            "p99",
            "worst",
            "rate",
            "utilisation",
            "drops",
        ] {
            // Only the random scheduler's moments can be unbounded.
            if r[k] == "unbounded" {
                assert_eq!(r["scheduler"], "random", "{k} in {r:?}");
                continue;
            }
            assert!(val(r, k).is_finite(), "{k} in {r:?}");
        }
        // Quantiles are ordered and bounded by the worst loop (unbounded
        // ones last).
        let q = |k: &str| {
            if r[k] == "unbounded" {
                f64::INFINITY
            } else {
                val(r, k)
            }
        };
        assert!(q("p50") <= q("p90") && q("p90") <= q("p99"));
        assert!(q("p99") <= q("worst"));
        let sched = r["scheduler"];
        if sched == "price" {
            // Its rate against c/N: the_price_scheme_meets_its_rate_within_its_sampling_error.
            assert!(val(r, "utilisation") <= 1.0);
            assert!(val(r, "theta") > 0.0);
        } else {
            // Centralised schedulers use the whole channel and drop nothing.
            assert_eq!(val(r, "rate"), c / n, "{r:?}");
            assert_eq!(val(r, "utilisation"), 1.0);
            assert_eq!(val(r, "drops"), 0.0);
        }
        if sched == "exact" {
            assert!(val(r, "theta") > 0.0);
        }
    }
    let cost = |sched: &str, c: usize| -> f64 {
        rows.iter()
            .find(|r| r["scheduler"] == sched && r["c"] == c.to_string())
            .map(|r| {
                if r["mean_cost"] == "unbounded" {
                    f64::INFINITY
                } else {
                    val(r, "mean_cost")
                }
            })
            .unwrap()
    };
    let (lo, hi) = (spec.capacities[0], *spec.capacities.last().unwrap());
    for s in ["voip", "exact", "aoi", "round_robin", "random", "price"] {
        // More capacity never hurts (by a wide margin on these runs).
        assert!(cost(s, hi) < cost(s, lo), "{s}");
    }
    for &c in &spec.capacities {
        // State-aware top-c beats the schedule-only rules at equal capacity.
        assert!(cost("voip", c) < cost("round_robin", c), "c = {c}");
        assert!(cost("voip", c) < cost("random", c), "c = {c}");
    }
    // The figures decode, are of the drawn size and are not blank.
    for (f, w, h) in [
        ("cost_vs_c.png", 900, 1200),
        ("cost_distribution.png", 900, 480),
    ] {
        let img = image::open(dir.join(f)).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (w, h), "{f}");
        let dark = img
            .pixels()
            .filter(|p| p.0.iter().all(|&v| v < 100))
            .count();
        let coloured = img
            .pixels()
            .filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 80)
            .count();
        assert!(
            dark > 1000 && coloured > 1000,
            "{f}: {dark} dark, {coloured} coloured"
        );
    }
    // summary.json round-trips and agrees with the CSV.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), rows.len());
    assert_eq!(json["loops"].as_u64().unwrap() as f64, n);
    // The recorded spec reproduces the run's spec.
    let again = parse_multi_spec(&std::fs::read_to_string(dir.join("spec.toml")).unwrap()).unwrap();
    assert_eq!(again, spec);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shipped_spec_parses() {
    let s = parse_multi_spec(MULTILOOP_SPEC).unwrap();
    assert_eq!(s.n_loops(), 2000);
    assert_eq!(s.schedulers, SchedulerName::ALL.to_vec());
    assert!(s.population().unwrap().types.len() == 8);
}

#[test]
fn systems_list_with_presets_and_tables() {
    let text = r#"
[multiloop]
name = "two"
seed = 1
steps = 50
systems = ["paper", { A = [[0.9, 0.1], [0.0, 0.8]], B = [[1.0, 0.0], [0.0, 1.0]], W = [[1.0, 0.0], [0.0, 1.0]], Q = [[1.0, 0.0], [0.0, 1.0]], R = [[1.0, 0.0], [0.0, 1.0]], delay = 1, horizon = 10 }]
loops_per_system = 20
capacities = [4]
schedulers = ["voip", "round_robin"]
"#;
    let spec = parse_multi_spec(text).unwrap();
    let pop = spec.population().unwrap();
    assert_eq!(pop.assignment.len(), 40);
    assert_eq!(pop.assignment[19], 0);
    assert_eq!(pop.assignment[20], 1);
    let dir = scratch("multiloop", "systems");
    let s = run(&spec, &dir, true).unwrap();
    assert_eq!(s.rows.len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_specs_are_refused_with_one_line() {
    let base = QUICK.to_string();
    let cases: Vec<(String, &str)> = vec![
        (
            base.replace("capacities = [6, 30, 100]", "capacities = [0]"),
            "capacities",
        ),
        (
            base.replace("capacities = [6, 30, 100]", "capacities = [300]"),
            "1 ≤ c < N",
        ),
        (base.replace("loops = 300", "loops = 0"), "loops"),
        (base.replace("steps = 400\n", "steps = 0\n"), "steps"),
        (base.replace("grid = 17", "grid = 16"), "grid"),
        (
            base.replace("seed = 5", "seed = 5\ncolour = 1"),
            "unknown field",
        ),
        (
            base.replace(
                "[multiloop.family]\ntypes = 4",
                "[multiloop.family]\ntypes = 0",
            ),
            "family.types",
        ),
        (
            base.replace("name = \"multiloop_quick\"", "name = \" \""),
            "name",
        ),
        (
            base.replace("grid = 17", "grid = 17\nschedulers = [\"voip\", \"voip\"]"),
            "twice",
        ),
        (
            base.replace("grid = 17", "grid = 17\nschedulers = [\"fifo\"]"),
            "unknown variant",
        ),
    ];
    for (text, needle) in cases {
        let e = parse_multi_spec(&text).unwrap_err();
        assert_eq!(e.status, 2, "{}", e.message);
        assert!(!e.message.contains('\n'), "{}", e.message);
        assert!(e.message.contains(needle), "{needle}: {}", e.message);
    }
}

/// `reproduce --spec multiloop_quick.toml` split into shards by capacity
/// and merged gives the single run's summary.json, CSV and spec, byte for
/// byte.
#[test]
fn reproduce_shards_of_a_multiloop_spec_merge_into_the_single_run() {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/multiloop_quick.toml");
    let d = scratch("multiloop", "shards");
    let run = |args: &[&std::ffi::OsStr]| ok(&common::reproduce(args));
    let single = d.join("single");
    run(&[
        "--spec".as_ref(),
        spec.as_ref(),
        "--out".as_ref(),
        single.as_os_str(),
    ]);
    let parts: Vec<PathBuf> = (1..=2).map(|i| d.join(format!("p{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        let sh = format!("{}/2", i + 1);
        run(&[
            "--spec".as_ref(),
            spec.as_ref(),
            "--shard".as_ref(),
            sh.as_ref(),
            "--out".as_ref(),
            p.as_os_str(),
        ]);
    }
    let merged = d.join("merged");
    run(&[
        "--out".as_ref(),
        merged.as_os_str(),
        "--merge".as_ref(),
        parts[0].as_os_str(),
        parts[1].as_os_str(),
    ]);
    for f in ["summary.json", "multiloop.csv", "spec.toml"] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f} differs"
        );
    }
    assert!(merged.join("cost_vs_c.png").is_file());
}

/// The price scheme's send-attempt rate, calibrated on one seed and run on
/// another, misses c/N by the calibration run's own miss plus the sampling
/// error of two runs (the calibration's and the study's). That error is
/// measured, not assumed: the standard deviation of one run's rate over
/// independent replications (other seeds) at the same price. (The
/// calibration's miss is not always within its tolerance: on a run this
/// small the rate is a step function of the price.)
#[test]
fn the_price_scheme_meets_its_rate_within_its_sampling_error() {
    let spec = parse_multi_spec(QUICK).unwrap();
    assert!(
        spec.calibration_loops.is_none()
            && spec.calibration_steps.unwrap_or(spec.steps) == spec.steps,
        "the calibration run is the size of the study's run"
    );
    let study = Study::new(spec.clone()).unwrap();
    let (types, assignment) = (&study.pop.types, &study.pop.assignment);
    let n = assignment.len() as f64;
    let reps = 16;
    for j in 0..spec.capacities.len() {
        let cell = study.cell(j).unwrap();
        let c = cell.capacity;
        let cal = cell.calibration.expect("price calibrated");
        let target = c as f64 / n;
        let row = cell
            .rows
            .iter()
            .zip(&spec.schedulers)
            .find(|(_, &s)| s == SchedulerName::Price)
            .map(|(r, _)| r)
            .unwrap();
        let burn = spec.burn_in.unwrap_or(spec.steps / 4);
        let rate = |seed: u64| {
            let price = Scheduler::Price { theta: cal.theta };
            simulate_after_burn_in(types, assignment, c, price, burn, spec.steps, seed)
                .unwrap()
                .summary
                .attempt_rate
        };
        // The study's row is its first replication: this very run.
        assert_eq!(row.run.attempt_rate, rate(spec.seed), "c = {c}");
        let rates: Vec<f64> = (1..=reps).map(|r| rate(spec.seed + 1000 * r)).collect();
        let mean = rates.iter().sum::<f64>() / reps as f64;
        let sd = (rates.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (reps - 1) as f64).sqrt();
        assert!(sd > 0.0, "c = {c}: the runs differ");
        // |rate − c/N| ≤ |calibrated rate − c/N| + z·√2·sd (z = 4.5: the sd
        // is estimated from 16 runs, so a heavier tail than the normal's).
        let bound = (cal.rate - target).abs() + 4.5 * 2f64.sqrt() * sd;
        let miss = (row.run.attempt_rate - target).abs();
        assert!(
            miss <= bound,
            "c = {c}: rate {} against {target}: miss {miss:.3e} > bound {bound:.3e} (sd of a run {sd:.3e})",
            row.run.attempt_rate
        );
        eprintln!(
            "c = {c}: miss {:.2} %, bound {:.2} % of c/N (calibration's miss {:.2} %)",
            100.0 * miss / target,
            100.0 * bound / target,
            100.0 * (cal.rate - target).abs() / target
        );
    }
}

/// The random scheduler's unbounded moments: decided from ρ(A) and the
/// capacity, (1 − c/N)·ρ² ≥ 1, reported as such in the CSV and JSON of the
/// quick spec (and a number where every loop is mean-square stable).
#[test]
fn unbounded_random_moments_are_said_not_printed() {
    use voi_experiments::multiloop::random_unbounded;
    // N = 10, c = 1: q = 0.1, unbounded iff ρ ≥ 1/√0.9 ≈ 1.0541.
    let radii = [0.9, 1.0, 1.05, 1.06, 1.2, 0.5, 0.5, 0.5, 0.5, 0.5];
    assert_eq!(
        random_unbounded(&radii, 1),
        ["mean_cost", "cost_se", "worst", "p99", "p90"]
    );
    assert!(
        random_unbounded(&radii[..3], 1).is_empty(),
        "ρ < 1.0541 / √(1 − 1/3)"
    );
    assert!(
        random_unbounded(&radii, 10).is_empty(),
        "c = N: every loop every step"
    );
    let spec = parse_multi_spec(QUICK).unwrap();
    let dir = scratch("multiloop", "unbounded");
    let summary = run(&spec, &dir, true).unwrap();
    let random: Vec<_> = summary
        .rows
        .iter()
        .filter(|r| r.run.scheduler == "random")
        .collect();
    assert_eq!(random.len(), spec.capacities.len());
    let n = spec.n_loops() as f64;
    for r in random {
        let c = r.run.capacity as f64;
        let keep = 1.0 - c / n;
        let any = summary
            .types
            .iter()
            .any(|t| t.loops > 0 && keep * t.spectral_radius.powi(2) >= 1.0);
        assert_eq!(r.unbounded.iter().any(|f| f == "mean_cost"), any, "c = {c}");
        assert_eq!(r.run.mean_cost.is_nan(), any, "c = {c}");
    }
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(text.contains("\"mean_cost\": null"), "JSON says null");
    // The same run in the default suite for the bound (the shipped study's
    // test is --ignored): at every capacity the Lagrangian bound is not
    // above any scheduler's mean cost beyond three standard errors of the
    // replications and the bound's own error.
    let checked = bound_below_every_mean(&summary, false);
    assert!(checked >= spec.capacities.len(), "{checked} rows checked");
}

/// At every capacity of `summary`, the Lagrangian bound is not above any
/// scheduler's mean cost beyond the error of the comparison: three
/// standard errors of the replications' mean and the bound's own error
/// (the last move of its grid; taken as 0 where the refinement left none,
/// unless `converged` is required). The number of rows checked.
fn bound_below_every_mean(
    summary: &voi_experiments::multiloop::MultiSummary,
    converged: bool,
) -> usize {
    let mut checked = 0;
    for r in summary.rows.iter().filter(|r| !r.run.mean_cost.is_nan()) {
        let s = &r.run;
        let b = summary
            .bound_grids
            .iter()
            .find(|b| b.capacity == s.capacity)
            .unwrap();
        assert!(
            b.converged || !converged,
            "c = {}: bound not converged: {:?}",
            s.capacity,
            b.grids
        );
        assert!(r.replications >= 2 && r.replication_se.is_finite());
        let err = if b.error.is_finite() { b.error } else { 0.0 };
        assert!(
            r.bound <= s.mean_cost + 3.0 * r.replication_se + err,
            "c = {}, {}: bound {} above the mean cost {} ± {} (bound error {})",
            s.capacity,
            s.scheduler,
            r.bound,
            s.mean_cost,
            r.replication_se,
            b.error
        );
        checked += 1;
    }
    checked
}

/// MODEL.md §9 on the shipped spec: at every capacity the Lagrangian
/// lower bound is not above any scheduler's simulated mean cost (beyond
/// three standard errors), it is a maximum over the price (the relaxed
/// send rate there is c/N, and the bound falls at ±10 % of λ*), and the
/// exact-VoI index priced at λ* is within 0.5 % of it at c/N ≥ 1/10.
///
/// The whole shipped study, about 3½ minutes on two cores (its bound's
/// stationary solves on grids up to 513 dominate, whatever the number of
/// loops), so it is not in the default run, which keeps CI within its
/// time: `cargo test --release -p voi-experiments --test all multiloop:: --
/// --ignored` runs it, and must pass whenever the spec or its numbers in
/// docs/multiloop.md change. The default run checks the bound against the
/// independent renewal computation (below) and on the quick spec.
#[test]
#[ignore = "the shipped multiloop study, 3-4 minutes: run with --ignored"]
fn the_lagrangian_bound_holds_and_the_lambda_priced_index_reaches_it() {
    let spec = parse_multi_spec(MULTILOOP_SPEC).unwrap();
    let dir = scratch("multiloop", "bound");
    let summary = run(&spec, &dir, true).unwrap();
    assert_eq!(summary.bounds.len(), spec.capacities.len());
    bound_below_every_mean(&summary, true);
    for r in &summary.rows {
        let s = &r.run;
        if s.mean_cost.is_nan() {
            assert!(r.above_bound.is_nan(), "{} c {}", s.scheduler, s.capacity);
            continue;
        }
        if s.scheduler == "exact_lagrange" && r.capacity_fraction >= 0.1 {
            assert!(
                r.above_bound_pct.abs() <= 0.5,
                "c = {}: the λ*-priced index is {} % from the bound",
                s.capacity,
                r.above_bound_pct
            );
        }
    }
    // Issue 15 item 5: the price scheme meets its target within 1 %.
    for r in summary.rows.iter().filter(|r| r.run.scheduler == "price") {
        let q = r.capacity_fraction;
        assert!(
            (r.run.attempt_rate - q).abs() <= 0.01 * q,
            "c = {}: price scheme's rate {} vs c/N = {q}",
            r.run.capacity,
            r.run.attempt_rate
        );
    }
    assert!(summary.warnings.is_empty(), "{:?}", summary.warnings);
    let study = Study::new(spec.clone()).unwrap();
    let pop = &study.pop;
    let nl = pop.assignment.len() as f64;
    let counts = pop.counts();
    // LB(λ) recomputed here from its definition, on each bound's grid:
    // that λ* maximises it.
    let lb = |lambda: f64, q: f64, grid: usize| -> f64 {
        let opts = solve_opts(grid, spec.margin);
        let mut f = 0.0;
        for (t, &k) in pop.types.iter().zip(&counts) {
            let g = voi_solvers::stationary::solve_stationary(
                &t.trigger_problem(),
                lambda,
                &opts,
                1e-7,
                200_000,
            )
            .unwrap()
            .lower;
            f += k as f64 / nl * (t.constant + g);
        }
        f - lambda * q
    };
    for (c, b) in &summary.bounds {
        let q = *c as f64 / nl;
        assert!(
            (b.relaxed_rate - q).abs() <= 0.02 * q,
            "c = {c}: relaxed rate {} at λ* = {}, c/N = {q}",
            b.relaxed_rate,
            b.lambda
        );
        let grid = summary
            .bound_grids
            .iter()
            .find(|r| r.capacity == *c)
            .unwrap()
            .grid;
        for f in [0.9, 1.1] {
            assert!(
                lb(f * b.lambda, q, grid) <= b.value,
                "c = {c}: LB({f}·λ*) above LB(λ*)"
            );
        }
    }
}

/// The options of the study's bound DPs on a grid of `grid` nodes.
fn solve_opts(grid: usize, margin: f64) -> voi_solvers::SolveOptions {
    voi_solvers::SolveParams {
        grid,
        margin,
        ..Default::default()
    }
    .check()
    .unwrap()
}

/// The Lagrangian bound against an independent computation: on a family
/// of scalar loops, each type's optimal average cost g_i(λ) by renewal
/// theory (`renewal::Scalar::optimal_average_cost`, tests/common/renewal.rs), and LB(λ*) from them, agree with the
/// study's bound (relative value iteration on its converged grid) within
/// the error the study reports for it; and the grid's g_i converge to the
/// renewal value.
#[test]
fn the_bound_agrees_with_a_renewal_computation_on_scalar_loops() {
    let spec = parse_multi_spec(
        r#"
[multiloop]
name = "scalar"
seed = 3
steps = 100
loops = 200
capacities = [4, 20]
schedulers = ["voip"]
replications = 1
[multiloop.family]
types = 3
seed = 5
dim = 1
delay = [0, 2]
"#,
    )
    .unwrap();
    let study = Study::new(spec.clone()).unwrap();
    let pop = &study.pop;
    let nl = pop.assignment.len() as f64;
    let counts = pop.counts();
    for &c in &spec.capacities {
        let (b, grid, tried) = study.converged_bound(c).unwrap();
        let q = c as f64 / nl;
        let mut lb = -b.lambda * q;
        for (t, &k) in pop.types.iter().zip(&counts) {
            assert_eq!(t.n, 1);
            let g = renewal::Scalar {
                a: t.a[0],
                w: t.w[0],
                m: t.m[0],
                theta: b.lambda,
            }
            .optimal_average_cost();
            lb += k as f64 / nl * (t.constant + g);
            // The grid's own g at that price, on the converged grid.
            let opts = solve_opts(grid, spec.margin);
            let dp = voi_solvers::stationary::solve_stationary(
                &t.trigger_problem(),
                b.lambda,
                &opts,
                1e-9,
                200_000,
            )
            .unwrap();
            assert!(
                (dp.lower - g).abs() <= 2e-3 * g,
                "c = {c}, a = {}: grid {grid} g = {} against renewal {g}",
                t.a[0],
                dp.lower
            );
        }
        // The study's error of its bound: the last move of its refinement.
        let err = match tried.as_slice() {
            [.., (_, Some(x)), (_, Some(y))] => (x - y).abs(),
            _ => panic!("c = {c}: the bound's last two grids {tried:?} give no error"),
        };
        assert!(
            (b.value - lb).abs() <= err.max(1e-4 * lb.abs()),
            "c = {c}: bound {} against renewal {lb} (reported error {err}, grids {tried:?})",
            b.value
        );
    }
}
