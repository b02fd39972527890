//! The parallel paths of the grid solver give the bits of the sequential
//! ones (`Par`, `SolveParams::par`): every loop over nodes split over the
//! rayon pool however short (`Par::always`) against every loop on one
//! thread (`Par::Seq`), on small grids in one to four dimensions, uniform
//! and graded, with and without loss. Production splits only the long loops
//! (`Par::rayon`), a subset of these splits; the tables must not depend on
//! which (each node's arithmetic is the same), so this is tested to the bit.

use voi::problem::{TriggerProblem, TriggerSpec};
use voi::NcsProblem;
use voi_solvers::compare::{compare, Comparison, Target};
use voi_solvers::{Par, PolicyId};

fn abstract_problem(a: Vec<Vec<f64>>, w: Vec<Vec<f64>>, m: Vec<Vec<f64>>) -> TriggerProblem {
    TriggerSpec {
        a,
        w,
        m,
        stages: 10,
        eta0_cov: None,
    }
    .check()
    .unwrap()
}

/// Every valuation and table of `a` equal to `b`'s, to the bit.
fn assert_same_bits(what: &str, a: &Comparison, b: &Comparison) {
    for (x, y) in a.results.iter().zip(&b.results) {
        let (ex, ey) = (x.evaluation, y.evaluation);
        for (field, u, v) in [
            ("cost", ex.cost, ey.cost),
            ("sends", ex.sends, ey.sends),
            ("mse", ex.mse_part, ey.mse_part),
        ] {
            assert_eq!(
                u.to_bits(),
                v.to_bits(),
                "{what} {}: {field} {u} against {v}",
                x.policy.label()
            );
        }
    }
    let (sa, sb) = (a.solution.as_ref().unwrap(), b.solution.as_ref().unwrap());
    assert_eq!(
        sa.expected_cost.to_bits(),
        sb.expected_cost.to_bits(),
        "{what}"
    );
    for k in 0..=sa.stages() {
        let same = sa.g[k]
            .iter()
            .zip(sb.g[k].iter())
            .all(|(u, v)| u.to_bits() == v.to_bits());
        assert!(same, "{what}: G_{k} differs");
    }
    let (ma, mb) = (sa.box_mass().unwrap(), sb.box_mass().unwrap());
    assert_eq!(ma.total.to_bits(), mb.total.to_bits(), "{what}: box mass");
}

#[test]
fn every_parallel_path_has_the_bits_of_the_sequential_one() {
    let paper = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let lossy = paper.with_loss(0.2).unwrap();
    let di = NcsProblem::new(&voi::preset("double_integrator").unwrap()).unwrap();
    let dc = NcsProblem::new(&voi::preset("dc_motor").unwrap()).unwrap();
    let one = abstract_problem(vec![vec![1.0]], vec![vec![1.0]], vec![vec![1.0]]);
    let four = abstract_problem(
        (0..4)
            .map(|i| {
                (0..4)
                    .map(|j| [0.9, 0.1, 0.0][(j + 4 - i) % 4 % 3])
                    .collect()
            })
            .collect(),
        (0..4)
            .map(|i| (0..4).map(|j| if i == j { 1.0 } else { 0.2 }).collect())
            .collect(),
        (0..4)
            .map(|i| {
                (0..4)
                    .map(|j| if i == j { 1.0 - 0.1 * i as f64 } else { 0.0 })
                    .collect()
            })
            .collect(),
    );
    let ids = [
        PolicyId::Optimal,
        PolicyId::Voip,
        PolicyId::Aoi,
        PolicyId::periodic(3),
    ];
    // (what, target, θ, grid, grade): uniform and graded, 1- to 4-D.
    let cases: [(&str, Target, f64, usize, f64); 7] = [
        ("1-D abstract", Target::Abstract(&one), 1.0, 41, 0.0),
        ("paper", Target::Plant(&paper), 0.3, 33, 0.0),
        ("paper, loss 0.2", Target::Plant(&lossy), 0.3, 33, 0.0),
        ("paper, graded", Target::Plant(&paper), 0.3, 33, 3.0),
        ("double integrator", Target::Plant(&di), 0.1, 33, 0.0),
        ("dc_motor", Target::Plant(&dc), 0.1, 13, 3.0),
        ("4-D abstract", Target::Abstract(&four), 2.0, 9, 0.0),
    ];
    for (what, target, theta, grid, grade) in cases {
        let opts = voi_solvers::SolveParams {
            grid,
            grade,
            ..Default::default()
        }
        .check()
        .unwrap();
        let seq = compare(&target, theta, &ids, &opts.with_par(Par::Seq)).unwrap();
        let split = compare(&target, theta, &ids, &opts.with_par(Par::always())).unwrap();
        assert_eq!(seq.solution.as_ref().unwrap().par, Par::Seq);
        assert_eq!(split.solution.as_ref().unwrap().par, Par::always());
        assert_same_bits(what, &seq, &split);
    }
}

/// A solve's arrays come from the caller's workspace and return to it
/// (`SolveParams::workspace`): none is process-global. After a solve the
/// workspace holds at least its tables; a second solve with the same
/// options takes them back (the same bits), and other options' workspace
/// is untouched.
#[test]
fn a_solve_draws_on_the_callers_workspace() {
    let paper = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let opts = voi_solvers::SolveOptions::on_grid(33).unwrap();
    let other = voi_solvers::SolveOptions::on_grid(33).unwrap();
    assert_eq!(opts.workspace().pooled_bytes(), 0);
    let first = voi_solvers::solve(&paper.trigger, 0.3, &opts).unwrap();
    let tables = (first.stages() + 1) * first.g[0].len() * 8;
    let bits = |s: &voi_solvers::Solution| -> Vec<u64> {
        (0..=s.stages())
            .flat_map(|k| s.g[k].iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .collect()
    };
    let want = bits(&first);
    drop(first);
    let held = opts.workspace().pooled_bytes();
    assert!(held >= tables, "{held} bytes pooled, tables {tables}");
    assert_eq!(other.workspace().pooled_bytes(), 0);
    let again = voi_solvers::solve(&paper.trigger, 0.3, &opts).unwrap();
    assert!(opts.workspace().pooled_bytes() <= held - tables);
    assert_eq!(bits(&again), want);
    opts.workspace().release();
    assert_eq!(opts.workspace().pooled_bytes(), 0);
}
