//! The interpolation stencil of a stage transition: where Ãξ falls in the
//! next stage's grid, for every node, computed once (Ã is time-invariant).

use super::lattice::*;
use super::par::*;
use rayon::prelude::*;

/// The interpolation stencil of y = Ã ξ at every node: fixed for a
/// time-invariant Ã, so it is computed once per pair of grids.
///
/// Stored compactly (4 + 8n bytes a node) because every stage streams it
/// once: the cell's base node, with the `EDGE` bit set when a corner lies on the
/// box edge (the slow path with the edge rule) and `OUTSIDE` when Ãξ
/// leaves the box; and the local coordinates t, n per node.
#[derive(Debug, Clone)]
pub struct Stencil {
    dim: usize,
    pub(super) base: Vec<u32>,
    t: Vec<f64>,
}

/// Flag of a cell with a corner on the box edge.
pub(super) const EDGE: u32 = 1 << 31;

/// Marker of a point outside the box.
pub(super) const OUTSIDE: u32 = u32::MAX;

impl Stencil {
    /// Largest grid a stencil can index.
    pub const MAX_NODES: usize = (EDGE - 1) as usize;

    /// For every node ξ of `from`, the cell of `to` holding Ãξ.
    pub fn new(par: Par, from: &Grid, to: &Grid, a_tilde: &[f64]) -> Stencil {
        assert!(
            to.total <= Stencil::MAX_NODES,
            "grid too large for a stencil"
        );
        let n = from.dim;
        let mut base = vec![0u32; from.total];
        let mut t = vec![0.0; from.total * n];
        let fill = |start: usize, base: &mut [u32], t: &mut [f64]| {
            let (mut xi, mut y) = ([0.0; MAX_DIM], [0.0; MAX_DIM]);
            for (i, b) in base.iter_mut().enumerate() {
                from.point(start + i, &mut xi[..n]);
                voi::linalg::mat_vec(a_tilde, &xi[..n], &mut y[..n]);
                *b = match to.locate(&y[..n]) {
                    None => OUTSIDE,
                    Some(c) => {
                        let edge = (0..n).any(|i| c.b[i] == 0 || c.b[i] as usize + 2 >= to.nodes);
                        t[i * n..(i + 1) * n].copy_from_slice(&c.t[..n]);
                        c.base as u32 | if edge { EDGE } else { 0 }
                    }
                };
            }
        };
        if par.nodes(from.total) {
            base.par_chunks_mut(PAR_CHUNK)
                .zip(t.par_chunks_mut(PAR_CHUNK * n))
                .enumerate()
                .for_each(|(c, (b, t))| fill(c * PAR_CHUNK, b, t));
        } else {
            fill(0, &mut base, &mut t);
        }
        Stencil { dim: n, base, t }
    }
    #[inline(never)]
    pub(super) fn apply_edge<const F: usize>(
        &self,
        to: &Grid,
        idx: usize,
        g: [&[f64]; F],
        far: [f64; F],
    ) -> [f64; F] {
        match self.cell(to, idx) {
            Some(c) if to.is_graded() => voi::fixed_dim!(
                self.dim, D => to.interp_graded_fixed::<D, F>(g, &c),
                _ => g.map(|g| to.interp_graded(g, &c)),
            ),
            Some(c) => voi::fixed_dim!(
                self.dim, D => to.interp_cell_fixed::<D, F>(g, &c),
                _ => g.map(|g| to.interp_cell(g, &c)),
            ),
            None => far,
        }
    }
    /// The located cell of node `idx` (`None` outside the box).
    pub fn cell(&self, to: &Grid, idx: usize) -> Option<Cell> {
        let b = self.base[idx];
        if b == OUTSIDE {
            return None;
        }
        let base = (b & !EDGE) as usize;
        let mut cell = Cell {
            base,
            b: [0; MAX_DIM],
            t: [0.0; MAX_DIM],
        };
        // In u32 (the base fits, `MAX_NODES`): the divisions are cheaper.
        let b32 = base as u32;
        for i in 0..self.dim {
            cell.b[i] = (b32 / to.stride[i] as u32) % to.nodes as u32;
            cell.t[i] = self.t[idx * self.dim + i];
        }
        Some(cell)
    }
    /// Interpolated G at Ãξ_idx, or `far` when Ãξ leaves the box.
    #[inline(always)]
    pub fn apply(&self, to: &Grid, idx: usize, g: &[f64], far: f64) -> f64 {
        self.apply_many(to, idx, [g], [far])[0]
    }
    /// [`Stencil::apply`] on several tables at once (one cell lookup).
    #[inline(always)]
    pub fn apply_many<const F: usize>(
        &self,
        to: &Grid,
        idx: usize,
        g: [&[f64]; F],
        far: [f64; F],
    ) -> [f64; F] {
        let b = self.base[idx];
        if b & EDGE != 0 || to.is_graded() {
            return self.apply_edge(to, idx, g, far);
        }
        let t = &self.t[idx * self.dim..(idx + 1) * self.dim];
        voi::fixed_dim!(
            self.dim, D => to.interp_interior::<D, F>(g, b as usize, t),
            _ => self.apply_edge(to, idx, g, far),
        )
    }
}
