//! Times off-grid queries `Grid::interp` (locate + the curvature-corrected
//! interpolation, the path of `simulate --policy optimal` and of the
//! evaluation's switching points), on uniform and graded grids in 2-D and
//! 4-D, one thread, best of 7 sweeps over up to 200 000 points near the
//! nodes: `cargo run --release -p voi-solvers --example query_interp`.

use std::time::Instant;
use voi_solvers::grid::Grid;
fn main() {
    for (dim, nodes, grade) in [
        (2usize, 257usize, 0.0),
        (4, 33, 0.0),
        (2, 257, 3.0),
        (4, 21, 3.0),
    ] {
        let g = Grid::graded(nodes, vec![3.0; dim], vec![grade; dim]);
        let v: Vec<f64> = (0..g.total)
            .map(|i| ((i * 7919) % 1009) as f64 / 1009.0)
            .collect();
        let count = 200_000.min(g.total - 2);
        let mut pts = vec![0.0; count * dim];
        let start = (g.total - count) / 2;
        for (i, p) in pts.chunks_mut(dim).enumerate() {
            g.point(start + i, p);
            for (a, x) in p.iter_mut().enumerate() {
                *x = *x * 0.93 + 0.01 * (a as f64 + 1.0);
            }
        }
        let mut best = f64::MAX;
        let mut acc = 0.0;
        for _ in 0..7 {
            let t = Instant::now();
            for p in pts.chunks(dim) {
                acc += g.interp(&v, p).unwrap();
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "dim {dim} grade {grade}: {:.1} ns per interp ({acc:.6})",
            best / count as f64 * 1e9
        );
    }
}
