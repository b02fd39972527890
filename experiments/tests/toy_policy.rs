//! A policy defined outside the toolkit (issue 30, item 2): a
//! [`PolicyDef`] on a `static`, named [`PolicyId::Custom`], with no change
//! to the library. It is seen in `compare`'s records, in `dp_solve`'s
//! summary ([`ThetaReport::summary`]) and in the benchmark study's CSV,
//! each time with the exact valuation an independent route gives: the toy
//! rule, "send iff η'M_kη > θ/2", is the tuned proxy's rule at θ′ = θ/2,
//! which `voi_solvers::compare::evaluate` values on its own grid.

use crate::common::scratch;
use std::sync::Arc;
use voi::linalg::{quad_form, to_row_major};
use voi::policy::{Policy, PolicyKind, SensorView, Voip};
use voi::problem::TriggerProblem;
use voi::NcsProblem;
use voi_experiments::shard::Cells;
use voi_solvers::{
    Built, Context, CustomRule, Model, PolicyDef, PolicyId, ReportOptions, Rule, SolveOptions,
    SolveParams, Target,
};

/// Send iff η'M_kη > θ/2.
struct ToyRule {
    m: Vec<Vec<f64>>,
    threshold: f64,
}

impl Policy for ToyRule {
    fn name(&self) -> String {
        "toy".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::StateFeedback
    }
    fn value(&self, v: &SensorView) -> f64 {
        quad_form(&self.m[v.k], v.eta) - self.threshold
    }
}

struct Toy;

impl PolicyDef for Toy {
    fn name(&self) -> &'static str {
        "toy"
    }
    fn needs_grid(&self) -> bool {
        true
    }
    fn build(&self, cx: &Context) -> voi_solvers::error::Result<Built> {
        let p = cx.problem;
        let m = (0..p.stages()).map(|k| to_row_major(p.m(k))).collect();
        Ok(Built::rule(Rule::Custom(CustomRule(Arc::new(ToyRule {
            m,
            threshold: 0.5 * cx.theta,
        })))))
    }
}

static TOY: Toy = Toy;
const THETA: f64 = 0.3;
const GRID: usize = 33;

fn opts() -> SolveOptions {
    SolveParams {
        grid: GRID,
        ..SolveParams::default()
    }
    .check()
    .unwrap()
}

fn paper() -> NcsProblem {
    NcsProblem::new(&voi::model::preset("paper").unwrap()).unwrap()
}

/// The toy's cost per step by the independent route: the same rule as the
/// library's own tuned proxy at θ′ = θ/2, valued alone.
fn expected(ncs: &NcsProblem) -> f64 {
    let tp: &TriggerProblem = &ncs.trigger;
    let rule = Voip::tuned(tp, 0.5 * THETA).unwrap();
    let ev = voi_solvers::evaluate(tp, THETA, &rule, &opts()).unwrap();
    Target::Plant(ncs).metrics(THETA, &ev).total_cost
}

/// Same recursion on the same grid: equal but for the order of the
/// floating-point sums, far below any grid error.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

#[test]
fn a_toy_policy_is_valued_in_compare_records_and_the_dp_solve_summary() {
    let ncs = paper();
    let want = expected(&ncs);
    let toy = PolicyId::Custom(&TOY);
    let cmp = voi_solvers::compare(
        &Target::Plant(&ncs),
        THETA,
        &[PolicyId::Optimal, PolicyId::Voip, toy],
        &opts(),
    )
    .unwrap();
    let records = cmp.records();
    let r = records
        .iter()
        .find(|r| r.policy == "toy")
        .expect("a toy record");
    assert!(same(r.total_cost, want), "{} vs {want}", r.total_cost);
    // A different rule from VoIP's (the test is not vacuous), and not below
    // the optimum by more than the grid's discretisation estimate (the
    // optimum's change on a grid of half the resolution).
    let voip = records.iter().find(|r| r.policy == "voip").unwrap();
    assert!((voip.total_cost - r.total_cost).abs() > 1e-6 * want);
    let target = Target::Plant(&ncs);
    let d = voi_solvers::discretisation_error(
        &target,
        THETA,
        &opts(),
        cmp.backward_cost(&target).unwrap(),
    )
    .unwrap()
    .error;
    let optimal = cmp.optimal_cost().unwrap();
    assert!(
        r.total_cost >= optimal - d,
        "{} below {optimal} − {d}",
        r.total_cost
    );
    assert_eq!(cmp.get(toy).unwrap().policy.label(), "toy");

    // dp_solve's summary, with the toy among the report's policies.
    let model = Model::Plant(paper());
    let ropts = ReportOptions {
        max_period: 4,
        extra: vec![toy],
        ..Default::default()
    };
    let rep = voi_solvers::report(&model, THETA, &ropts, &opts(), None).unwrap();
    let s = rep.summary(GRID);
    let f = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {s}"));
    assert!(same(f("toy_cost"), want), "{} vs {want}", f("toy_cost"));
    assert!(same(
        f("gap_toy"),
        (want - f("optimal_cost")) / f("optimal_cost")
    ));
    // A lower threshold than VoIP's: more sends, less error.
    assert!(f("toy_rate") > f("voip_rate") && f("toy_rate") <= 1.0);
    assert!(f("toy_mse") < f("voip_mse"));
}

#[test]
fn a_toy_policy_has_rows_in_the_benchmark_study_csv() {
    let spec = format!(
        r#"[benchmarks]
name = "toy"
description = "a custom policy in the benchmark study"
seed = 1
trials = 100
max_period = 3
[[benchmarks.plant]]
preset = "paper"
grid = {GRID}
thetas = [{THETA}]
"#
    );
    let mut study = voi_experiments::benchmarks::parse(&spec).unwrap();
    study.policies.push(PolicyId::Custom(&TOY));
    let rows: Vec<_> = (0..study.count())
        .flat_map(|j| study.run(j).unwrap())
        .collect();
    let dir = scratch("toy_policy", "benchmarks");
    voi_experiments::benchmarks::render(&study, &spec, rows, &dir).unwrap();
    let text = std::fs::read_to_string(dir.join("benchmarks.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let toy: Vec<Vec<&str>> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[col("policy")] == "toy")
        .collect();
    assert_eq!(toy.len(), 1, "one toy row at the one θ: {text}");
    let cost: f64 = toy[0][col("dp_total_cost")].parse().unwrap();
    let want = expected(&paper());
    assert!(same(cost, want), "{cost} vs {want}");
    assert_eq!(toy[0][col("kind")], "theta");
}
