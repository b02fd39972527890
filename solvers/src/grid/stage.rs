//! The grid of one stage with what is derived from it: node coordinates,
//! boundary nodes and the blur.

use super::blur::*;
use super::lattice::*;
use super::whitening::*;

/// The grid of one stage, with what is derived from it.
#[derive(Debug, Clone)]
pub struct StageGrid {
    pub grid: Grid,
    /// Node coordinates, `dim` per node.
    pub points: Vec<f64>,
    /// Indices of the boundary nodes.
    pub boundary: Vec<usize>,
    pub blur: Blur,
}

impl StageGrid {
    pub fn new(grid: Grid, wh: &Whitening) -> StageGrid {
        let n = grid.dim;
        let mut points = vec![0.0; grid.total * n];
        for idx in 0..grid.total {
            grid.point(idx, &mut points[idx * n..(idx + 1) * n]);
        }
        let boundary = (0..grid.total).filter(|&i| grid.on_boundary(i)).collect();
        let blur = Blur::new(&grid, wh);
        StageGrid {
            grid,
            points,
            boundary,
            blur,
        }
    }
    /// Coordinates of node idx.
    pub fn point(&self, idx: usize) -> &[f64] {
        let d = self.grid.dim;
        &self.points[idx * d..(idx + 1) * d]
    }
}
