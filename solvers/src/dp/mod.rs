//! Exact VoI by backward induction on a grid (MODEL.md §5), and exact
//! evaluation of any (k, η)-feedback policy by the same recursion.
//!
//! ```text
//! V_K ≡ 0,   G_{k+1}(y) = E V_{k+1}(y + w)
//! V_k(η) = min{ θ + G_{k+1}(0),  η'M_kη + G_{k+1}(Aη) }
//! VoI_k(η) = −θ + η'M_kη + ρ_k(η),   ρ_k(η) = G_{k+1}(Aη) − G_{k+1}(0)
//! ```
//!
//! In whitened coordinates the blur is separable; U = V − V_max is zero
//! outside the no-send set, so blurring U with zero padding is exact when
//! every boundary node sends. G is interpolated multilinearly at Ãξ with a
//! stencil computed once per problem and θ (Ã is time-invariant).
//!
//! The parts: `options` (settings), `prepare` (grids of one problem and
//! θ), `solve` (backward induction, the optimal policy), `evaluate` (the
//! exact value of a fixed policy).

mod adapt;
mod evaluate;
mod forward;
mod options;
mod pilot;
mod prepare;
mod reduce;
mod solve;
mod unseen;

pub use crate::evaluation::Evaluation;
pub use crate::grid::StageGrid;
pub use adapt::{check, grid_and_grade_for, Checked};
pub use adapt::{prepare, solve, REACH_TAIL};
pub use evaluate::{evaluate_prepared, evaluate_sends, policy_box_mass};
pub use forward::BoxMass;
pub use options::{
    available_memory, check_memory, default_grade, default_grid, memory_needed, Observer,
    SolveOptions, SolveParams, StageEvent, DEFAULT_GRADE_4D, DEFAULT_GRADE_SINGULAR, DEFAULT_GRID,
    DEFAULT_GRID_4D, DEFAULT_MAX_MEMORY, MIN_GRID,
};
pub use pilot::PILOT_TRIALS;
pub use prepare::{expect_gaussian, Prepared, Tails, STRIP_CONDITION};
pub use reduce::UNSEEN_TOL;
pub use solve::{
    solve_cost, solve_prepared, ExactVoi, Solution, StackedTables, StageTables, Tables,
};
pub use unseen::Unseen;

#[cfg(test)]
mod tests {
    use super::adapt::prepare;
    use super::options::*;
    use super::solve::*;
    use crate::bellman::{add_and_floor, differences, Next, Work};
    use std::sync::Arc;

    /// The cost-only solve (two stages' tables) gives the bits of the full
    /// solve's E V_0: lossless and under loss, 2-D and a singular 4-D
    /// plant.
    #[test]
    fn cost_only_solve_has_the_bits_of_the_full_solve() {
        let paper = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
        let reactor = voi::NcsProblem::new(&voi::preset("batch_reactor").unwrap()).unwrap();
        let cases = [
            (paper.trigger.clone(), 17, 0.3),
            (paper.trigger.with_loss(0.2).unwrap(), 17, 0.3),
            (reactor.trigger.with_stages(6).unwrap(), 9, 0.5),
        ];
        for (tp, grid, theta) in cases {
            let opts = SolveOptions::on_grid(grid).unwrap();
            let prep = Arc::new(prepare(&tp, theta, &opts).unwrap());
            let full = solve_prepared(prep.clone(), theta, &opts).unwrap();
            let cost = solve_cost(prep, theta, &opts).unwrap();
            assert_eq!(
                cost.to_bits(),
                full.expected_cost.to_bits(),
                "n = {}",
                tp.n()
            );
        }
    }

    /// A solve's tables come from the pool with former values in them
    /// (only G_K is zeroed): every table is written before it is read, so
    /// the tables do not depend on what the storage held. The same solve
    /// on storage filled with NaN and with 7, on a definite 2-D and a
    /// singular 4-D plant (the block freed last, of exactly the tables'
    /// size, is the one the pool hands back).
    #[test]
    fn reused_table_storage_leaves_no_trace() {
        let paper = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
        let reactor = voi::NcsProblem::new(&voi::preset("batch_reactor").unwrap()).unwrap();
        let cases = [
            (paper.trigger.clone(), 33, 0.3),
            (reactor.trigger.with_stages(6).unwrap(), 9, 0.5),
        ];
        for (tp, grid, theta) in cases {
            let opts = SolveOptions::on_grid(grid).unwrap();
            let prep = Arc::new(prepare(&tp, theta, &opts).unwrap());
            let len = (prep.stages + 1) * prep.grid(0).grid.total;
            let tables = |fill: f64| {
                let mut junk = opts.workspace().zeros(len);
                junk.fill(fill);
                drop(junk);
                let sol = solve_prepared(prep.clone(), theta, &opts).unwrap();
                let bits: Vec<u64> = (0..sol.g.len())
                    .flat_map(|k| sol.g[k].iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                    .collect();
                (bits, sol.expected_cost.to_bits())
            };
            let (a, b) = (tables(f64::NAN), tables(7.0));
            assert!(
                a.0.iter().all(|&x| !f64::from_bits(x).is_nan()),
                "n = {}: NaN",
                tp.n()
            );
            assert!(a == b, "n = {}: the tables depend on the storage", tp.n());
        }
    }

    /// A value below zero is refused, not reported: on `cart_pole` a
    /// graded 9-node grid (its pilot boxes are hundreds of σ wide on 9
    /// nodes) amplifies, and E V_0 comes out hugely negative; 13 nodes
    /// give a positive, finite cost.
    #[test]
    fn a_negative_value_is_refused() {
        let cp = voi::NcsProblem::new(&voi::preset("cart_pole").unwrap()).unwrap();
        let run = |grid| {
            let opts = SolveParams {
                grid,
                grade: 3.0,
                ..SolveParams::default()
            }
            .check()
            .unwrap();
            let prep = Arc::new(prepare(&cp.trigger, 0.01, &opts).unwrap());
            solve_prepared(prep, 0.01, &opts)
        };
        match run(9) {
            Err(crate::SolverError::Unstable { cost, grid: 9, .. }) => assert!(cost < 0.0),
            other => panic!(
                "expected Unstable, got {:?}",
                other.map(|s| s.expected_cost)
            ),
        }
        let cost = run(13).unwrap().expected_cost;
        assert!(cost > 0.0 && cost.is_finite(), "{cost}");
    }

    /// Skipping the interpolation at nodes that surely send changes
    /// neither a decision nor anything the projection reads: the lumped
    /// tables with and without the skip are identical to the bit.
    #[test]
    fn skipping_sure_send_nodes_changes_nothing() {
        let ncs = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
        let opts = SolveOptions::default();
        let par = opts.par();
        for theta in [0.05, 0.3] {
            let prep = Arc::new(prepare(&ncs.trigger, theta, &opts).unwrap());
            let sol = solve_prepared(prep.clone(), theta, &opts).unwrap();
            for k in [0, prep.stages / 2, prep.stages - 2] {
                let sg = prep.grid(k);
                let total = sg.grid.total;
                let st = prep.stencil(k, par);
                let (g1, far1) = (&sol.g[k + 1], sol.g_far[k + 1]);
                let vmax = theta + g1[prep.grid(k + 1).grid.centre()];
                let floor = add_and_floor(par, &mut g1.to_vec(), 0.0, far1, sg.grid.dim, 1.0);
                let mut out = Vec::new();
                for f in [floor, f64::NEG_INFINITY] {
                    let mut w = Work::new(opts.workspace(), total, false);
                    let next = Next { g: g1, far: far1 };
                    differences(&prep.step(k, &st, par), prep.m(k), next, vmax, f, &mut w);
                    let d = w.d.clone();
                    crate::grid::find_crossings(&sg.grid, &w.send, &mut w.s.t, |i| {
                        d[i] / (d[i] - d[i + 1])
                    });
                    let mut u = vec![0.0; total];
                    crate::grid::lumped_last_axis(
                        par, &sg.grid, &w.d, &w.send, &w.s.t, &mut u, true,
                    );
                    out.push((w.send.clone(), u));
                }
                assert!(
                    out[0].0 == out[1].0,
                    "θ {theta} stage {k}: decisions differ"
                );
                let same = out[0]
                    .1
                    .iter()
                    .zip(&out[1].1)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "θ {theta} stage {k}: projections differ");
                assert!(out[0].0.iter().any(|&s| !s), "a no-send node exists");
            }
        }
    }
}
