//! The node lattice of one stage: an odd number of nodes per axis, a node
//! at 0, half-widths per axis; node coordinates, cells and the
//! curvature-corrected multilinear interpolation.

/// The largest state dimension of the grid solver: the one place that says
/// it. Cells, stencils and off-grid queries hold coordinates in fixed-size
/// arrays of this length (no allocation per query); a larger dimension
/// needs only this constant raised and the memory for nodes^n values per
/// stage.
pub const MAX_DIM: usize = 4;

/// A regular box grid with an odd number of nodes per axis and a node at 0.
#[derive(Debug, Clone)]
pub struct Grid {
    /// Dimension n.
    pub dim: usize,
    /// Nodes per axis (odd).
    pub nodes: usize,
    /// Half-width of the box per axis (whitened units).
    pub half: Vec<f64>,
    /// Spacing per axis.
    pub h: Vec<f64>,
    /// Flat-index stride per axis (axis 0 slowest).
    pub stride: Vec<usize>,
    /// nodes^dim.
    pub total: usize,
}

impl Grid {
    pub fn new(nodes: usize, half: Vec<f64>) -> Grid {
        let dim = half.len();
        let h = half.iter().map(|&l| 2.0 * l / (nodes - 1) as f64).collect();
        let mut stride = vec![1; dim];
        for i in (0..dim.saturating_sub(1)).rev() {
            stride[i] = stride[i + 1] * nodes;
        }
        Grid {
            dim,
            nodes,
            half,
            h,
            stride,
            total: nodes.pow(dim as u32),
        }
    }
    /// Index of the centre node (ξ = 0).
    pub fn centre(&self) -> usize {
        let c = (self.nodes - 1) / 2;
        self.stride.iter().map(|s| s * c).sum()
    }
    /// Coordinate of node j on an axis; exactly antisymmetric about 0.
    pub fn coord(&self, axis: usize, j: usize) -> f64 {
        let c = ((self.nodes - 1) / 2) as f64;
        (j as f64 - c) * self.h[axis]
    }
    /// The axis coordinates.
    pub fn axis(&self, axis: usize) -> Vec<f64> {
        (0..self.nodes).map(|j| self.coord(axis, j)).collect()
    }
    /// Whitened coordinates of a flat node index.
    pub fn point(&self, idx: usize, out: &mut [f64]) {
        let mut r = idx;
        for i in 0..self.dim {
            let j = r / self.stride[i];
            r %= self.stride[i];
            out[i] = self.coord(i, j);
        }
    }
    /// True when the node lies on the boundary of the box.
    pub fn on_boundary(&self, idx: usize) -> bool {
        let mut r = idx;
        for i in 0..self.dim {
            let j = r / self.stride[i];
            r %= self.stride[i];
            if j == 0 || j == self.nodes - 1 {
                return true;
            }
        }
        false
    }
    /// Interpolation of nodal values at y; `None` outside the box.
    ///
    /// Multilinear, plus for every axis the curvature term
    /// −t(1−t)/2 · Δ²_i (the second difference along the axis, itself
    /// interpolated multilinearly over the cell's corners). This reproduces
    /// every quadratic exactly, so the quadratic growth of G is carried
    /// without the O(h²) bias of plain multilinear interpolation.
    pub fn interp(&self, values: &[f64], y: &[f64]) -> Option<f64> {
        let cell = self.locate(y)?;
        let n = self.dim;
        if (0..n).any(|i| cell.b[i] == 0 || cell.b[i] as usize + 2 >= self.nodes) {
            return Some(self.interp_cell(values, &cell));
        }
        // Interior cell: the unrolled path (same bits).
        let t = &cell.t[..n];
        Some(voi::fixed_dim!(
            n, D => self.interp_interior::<D, 1>([values], cell.base, t)[0],
            _ => self.interp_cell(values, &cell),
        ))
    }
    /// The cell holding y: its base node, per-axis base index and local
    /// coordinates t ∈ [0, 1].
    pub fn locate(&self, y: &[f64]) -> Option<Cell> {
        let mut cell = Cell {
            base: 0,
            b: [0; MAX_DIM],
            t: [0.0; MAX_DIM],
        };
        let top = (self.nodes - 1) as f64;
        for i in 0..self.dim {
            let f = (y[i] + self.half[i]) / self.h[i];
            // A hair of slack so that nodes mapped onto the boundary stay in.
            if !(f >= -1e-9 && f <= top + 1e-9) {
                return None;
            }
            let f = f.clamp(0.0, top);
            let b = (f.floor() as usize).min(self.nodes - 2);
            cell.t[i] = f - b as f64;
            cell.b[i] = b as u32;
            cell.base += b * self.stride[i];
        }
        Some(cell)
    }
    /// Second difference along `axis` at node `idx` (axis index `j`),
    /// taken one node inwards at the box edges.
    #[inline]
    pub(super) fn second_diff(&self, v: &[f64], idx: usize, j: usize, axis: usize) -> f64 {
        let s = self.stride[axis];
        let c = if j == 0 {
            idx + s
        } else if j == self.nodes - 1 {
            idx - s
        } else {
            idx
        };
        v[c - s] - 2.0 * v[c] + v[c + s]
    }
    /// Curvature-corrected interpolation inside a located cell.
    #[inline]
    pub fn interp_cell(&self, v: &[f64], cell: &Cell) -> f64 {
        let n = self.dim;
        let mut lin = 0.0;
        let mut curv = [0.0; MAX_DIM];
        for c in 0..(1usize << n) {
            let mut w = 1.0;
            let mut idx = cell.base;
            let mut js = [0usize; MAX_DIM];
            for i in 0..n {
                let bit = (c >> (n - 1 - i)) & 1;
                let ti = cell.t[i];
                w *= if bit == 1 { ti } else { 1.0 - ti };
                idx += bit * self.stride[i];
                js[i] = cell.b[i] as usize + bit;
            }
            lin += w * v[idx];
            for i in 0..n {
                curv[i] += w * self.second_diff(v, idx, js[i], i);
            }
        }
        let mut out = lin;
        for i in 0..n {
            let ti = cell.t[i];
            out -= 0.5 * ti * (1.0 - ti) * curv[i];
        }
        out
    }
    /// [`Grid::interp_cell`] on several tables at once, unrolled for the
    /// dimension: the same arithmetic in the same order (the edge rule of
    /// [`Grid::second_diff`] included), so the same bits.
    #[inline(always)]
    pub(super) fn interp_cell_fixed<const N: usize, const F: usize>(
        &self,
        v: [&[f64]; F],
        cell: &Cell,
    ) -> [f64; F] {
        let mut lin = [0.0; F];
        let mut curv = [[0.0; MAX_DIM]; F];
        let mut stride = [0usize; MAX_DIM];
        stride[..N].copy_from_slice(&self.stride[..N]);
        let top = self.nodes - 1;
        for c in 0..(1usize << N) {
            let mut w = 1.0;
            let mut idx = cell.base;
            let mut js = [0usize; MAX_DIM];
            for i in 0..N {
                let bit = (c >> (N - 1 - i)) & 1;
                let ti = cell.t[i];
                w *= if bit == 1 { ti } else { 1.0 - ti };
                idx += bit * stride[i];
                js[i] = cell.b[i] as usize + bit;
            }
            for f in 0..F {
                let v = v[f];
                lin[f] += w * v[idx];
                for i in 0..N {
                    let s = stride[i];
                    let c = if js[i] == 0 {
                        idx + s
                    } else if js[i] == top {
                        idx - s
                    } else {
                        idx
                    };
                    curv[f][i] += w * (v[c - s] - 2.0 * v[c] + v[c + s]);
                }
            }
        }
        let mut out = lin;
        for f in 0..F {
            for i in 0..N {
                let ti = cell.t[i];
                out[f] -= 0.5 * ti * (1.0 - ti) * curv[f][i];
            }
        }
        out
    }
    /// [`Grid::interp_cell`] for a cell whose corners all have both
    /// neighbours on every axis (no edge rule needed), unrolled for the
    /// dimension: the same arithmetic in the same order, so the same bits.
    #[inline(always)]
    pub(super) fn interp_interior<const N: usize, const F: usize>(
        &self,
        v: [&[f64]; F],
        base: usize,
        t: &[f64],
    ) -> [f64; F] {
        let mut lin = [0.0; F];
        let mut curv = [[0.0; MAX_DIM]; F];
        for c in 0..(1usize << N) {
            let mut w = 1.0;
            let mut idx = base;
            for i in 0..N {
                let bit = (c >> (N - 1 - i)) & 1;
                let ti = t[i];
                w *= if bit == 1 { ti } else { 1.0 - ti };
                idx += bit * self.stride[i];
            }
            for f in 0..F {
                let v = v[f];
                lin[f] += w * v[idx];
                for i in 0..N {
                    let s = self.stride[i];
                    curv[f][i] += w * (v[idx - s] - 2.0 * v[idx] + v[idx + s]);
                }
            }
        }
        let mut out = lin;
        for f in 0..F {
            for i in 0..N {
                let ti = t[i];
                out[f] -= 0.5 * ti * (1.0 - ti) * curv[f][i];
            }
        }
        out
    }
}

/// A located grid cell.
#[derive(Debug, Clone, Copy)]
pub struct Cell {
    pub base: usize,
    pub b: [u32; MAX_DIM],
    pub t: [f64; MAX_DIM],
}
