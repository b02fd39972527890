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
    /// Grading per axis (0: uniform): the nodes of a graded axis are
    /// x_j = L sinh(α u_j)/sinh(α), u_j uniform on [−1, 1], finer near 0
    /// (docs/graded.md).
    pub grade: Vec<f64>,
    /// Node coordinates per axis.
    pub x: Vec<Vec<f64>>,
    /// Per axis and node: weights (a, b, c) of the second derivative
    /// a v_{j−1} + b v_j + c v_{j+1} (nodes 1..nodes−2; graded grids).
    d2: Vec<Vec<[f64; 3]>>,
}

impl Grid {
    pub fn new(nodes: usize, half: Vec<f64>) -> Grid {
        let dim = half.len();
        let h = half.iter().map(|&l| 2.0 * l / (nodes - 1) as f64).collect();
        let mut stride = vec![1; dim];
        for i in (0..dim.saturating_sub(1)).rev() {
            stride[i] = stride[i + 1] * nodes;
        }
        let mut g = Grid {
            dim,
            nodes,
            half,
            h,
            stride,
            total: nodes.pow(dim as u32),
            grade: vec![0.0; dim],
            x: Vec::new(),
            d2: Vec::new(),
        };
        g.x = (0..dim).map(|a| g.uniform_axis(a)).collect();
        g
    }
    /// A grid whose axes with `grade[a] > 0` are graded (finer near 0).
    pub fn graded(nodes: usize, half: Vec<f64>, grade: Vec<f64>) -> Grid {
        let mut g = Grid::new(nodes, half);
        if grade.iter().all(|&a| a == 0.0) {
            return g;
        }
        let c = (nodes - 1) / 2;
        for a in 0..g.dim {
            let al = grade[a];
            if al > 0.0 {
                let l = g.half[a];
                let mut x = vec![0.0; nodes];
                for j in c + 1..nodes {
                    let u = (j - c) as f64 / c as f64;
                    x[j] = l * (al * u).sinh() / al.sinh();
                    x[2 * c - j] = -x[j];
                }
                x[nodes - 1] = l;
                x[0] = -l;
                g.x[a] = x;
            }
        }
        g.grade = grade;
        g.d2 = (0..g.dim)
            .map(|a| {
                let x = &g.x[a];
                (0..nodes)
                    .map(|j| {
                        let j = j.clamp(1, nodes - 2);
                        let (hm, hp) = (x[j] - x[j - 1], x[j + 1] - x[j]);
                        let s = 2.0 / (hm + hp);
                        [s / hm, -s * (1.0 / hm + 1.0 / hp), s / hp]
                    })
                    .collect()
            })
            .collect();
        g
    }
    fn uniform_axis(&self, axis: usize) -> Vec<f64> {
        let c = ((self.nodes - 1) / 2) as f64;
        (0..self.nodes)
            .map(|j| (j as f64 - c) * self.h[axis])
            .collect()
    }
    /// Some axis is graded.
    pub fn is_graded(&self) -> bool {
        !self.d2.is_empty()
    }
    /// The largest ratio of a cell's width to the other cell at one of
    /// its nodes (1 on a uniform grid): the curvature term of the
    /// interpolation is at most this times a quarter of the table's range
    /// per axis (the floor of `bellman::add_and_floor`).
    pub fn curvature_ratio(&self) -> f64 {
        if !self.is_graded() {
            return 1.0;
        }
        let mut r: f64 = 1.0;
        for x in &self.x {
            for j in 1..self.nodes - 1 {
                let (hm, hp) = (x[j] - x[j - 1], x[j + 1] - x[j]);
                r = r.max(hm / hp).max(hp / hm);
            }
        }
        r
    }
    /// Width of cell [j, j + 1] along an axis.
    pub fn cell_width(&self, axis: usize, j: usize) -> f64 {
        if self.is_graded() {
            self.x[axis][j + 1] - self.x[axis][j]
        } else {
            self.h[axis]
        }
    }
    /// The second derivative along `axis` at node `idx` (axis index `j`),
    /// taken one node inwards at the box edges (graded grids).
    #[inline]
    fn second_derivative(&self, v: &[f64], idx: usize, j: usize, axis: usize) -> f64 {
        let s = self.stride[axis];
        let c = if j == 0 {
            idx + s
        } else if j == self.nodes - 1 {
            idx - s
        } else {
            idx
        };
        let [a, b, cc] = self.d2[axis][j];
        a * v[c - s] + b * v[c] + cc * v[c + s]
    }
    /// The second derivative f'' at node j of a line along `axis` (edge
    /// rule), for the projection of a graded grid.
    pub(crate) fn line_second(&self, axis: usize, line: &[f64], j: usize) -> f64 {
        let jc = j.clamp(1, self.nodes - 2);
        let [a, b, c] = self.d2[axis][j];
        a * line[jc - 1] + b * line[jc] + c * line[jc + 1]
    }
    /// Node volume of a flat node index: the hat's integral, the edge
    /// nodes' over a ghost cell as wide as the last (full, as the blur's
    /// trapezoid weights are).
    pub fn node_volume(&self, idx: usize) -> f64 {
        if !self.is_graded() {
            return self.h.iter().product();
        }
        let mut r = idx;
        let mut vol = 1.0;
        for i in 0..self.dim {
            let j = r / self.stride[i];
            r %= self.stride[i];
            let x = &self.x[i];
            let n = self.nodes;
            let lo = if j > 0 { x[j - 1] } else { 2.0 * x[0] - x[1] };
            let hi = if j + 1 < n {
                x[j + 1]
            } else {
                2.0 * x[n - 1] - x[n - 2]
            };
            vol *= 0.5 * (hi - lo);
        }
        vol
    }
    /// [`Grid::interp_graded`] on several tables at once, for a fixed
    /// dimension: the same function, evaluated axis by axis ([`Cross`])
    /// on the 2^n corners and, per axis, the two further nodes its second
    /// derivatives read (80 values in 4-D, against 16 corners × 13), so
    /// equal to it up to rounding. Every graded interpolation of the
    /// solver (stencils and off-grid queries alike) takes this path, so
    /// the DP's nodes and its queries agree to the bit.
    #[inline(always)]
    pub(super) fn interp_graded_fixed<const N: usize, const F: usize>(
        &self,
        v: [&[f64]; F],
        cell: &Cell,
    ) -> [f64; F] {
        let mut ax = [CrossAxis::default(); MAX_DIM];
        for (i, a) in ax.iter_mut().enumerate().take(N) {
            *a = self.graded_axis(i, cell.b[i] as usize, cell.t[i]);
        }
        let mut out = [0.0; F];
        for f in 0..F {
            let (lin, curv) = match N {
                1 => <S<Z>>::both(&ax[..1], v[f], cell.base),
                2 => <S<S<Z>>>::both(&ax[..2], v[f], cell.base),
                3 => <S<S<S<Z>>>>::both(&ax[..3], v[f], cell.base),
                _ => <S<S<S<S<Z>>>>>::both(&ax[..4], v[f], cell.base),
            };
            out[f] = lin - curv;
        }
        out
    }
    /// The [`Cross`] data of axis `i` of a graded grid in cell `b` at
    /// local coordinate `t`: the curvature term ½ t(1 − t) w² times
    /// (1 − t) f''_b plus t f''_{b+1} (each f'' by its node's weights, one
    /// node inwards at the box's ends), gathered onto the four nodes of
    /// the window b − 1 … b + 2, shifted to lie in the box (at least 4
    /// nodes).
    #[inline(always)]
    fn graded_axis(&self, i: usize, b: usize, t: f64) -> CrossAxis {
        let top = self.nodes - 1;
        let u = 1.0 - t;
        let wc = self.x[i][b + 1] - self.x[i][b];
        let k = 0.5 * t * u * wc * wc;
        let ws = (b.max(1) - 1).min(top - 3);
        let mut w = [0.0; 4];
        for (bit, l) in [(0, u), (1, t)] {
            let j = b + bit;
            let c = j.clamp(1, top - 1);
            let [p, q, r] = self.d2[i][j];
            w[c - 1 - ws] += k * l * p;
            w[c - ws] += k * l * q;
            w[c + 1 - ws] += k * l * r;
        }
        // The window's two nodes other than the corners b and b + 1.
        let (e, c) = match b - ws {
            0 => ([2, 3], [w[2], w[0], w[1], w[3]]),
            1 => ([-1, 2], [w[0], w[1], w[2], w[3]]),
            _ => ([-2, -1], [w[0], w[2], w[3], w[1]]),
        };
        CrossAxis {
            s: self.stride[i],
            t,
            u,
            e,
            c,
        }
    }
    /// Curvature-corrected multilinear interpolation in a located cell of
    /// a graded grid: lin − Σ_i ½ t(1−t) w_i² f''_i (f''_i interpolated
    /// multilinearly over the corners).
    pub fn interp_graded(&self, v: &[f64], cell: &Cell) -> f64 {
        self.interp_corners(v, cell, true)
    }
    /// Index of the centre node (ξ = 0).
    pub fn centre(&self) -> usize {
        let c = (self.nodes - 1) / 2;
        self.stride.iter().map(|s| s * c).sum()
    }
    /// Coordinate of node j on an axis; exactly antisymmetric about 0.
    pub fn coord(&self, axis: usize, j: usize) -> f64 {
        self.x[axis][j]
    }
    /// The coordinate a fraction `o` of a node spacing in u from node j
    /// (u_j + o/c with c the centre node's index; x = L u on a uniform axis,
    /// L sinh(α u)/sinh α on a graded one). It may lie beyond the box.
    pub fn coord_at(&self, axis: usize, j: usize, o: f64) -> f64 {
        let c = ((self.nodes - 1) / 2) as f64;
        let u = (j as f64 - c + o) / c;
        let (l, al) = (self.half[axis], self.grade[axis]);
        if al > 0.0 {
            l * (al * u).sinh() / al.sinh()
        } else {
            l * u
        }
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
        if self.is_graded() {
            // The stencils' path (same bits).
            return Some(voi::fixed_dim!(
                n, D => self.interp_graded_fixed::<D, 1>([values], &cell)[0],
                _ => self.interp_graded(values, &cell),
            ));
        }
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
            if self.grade[i] > 0.0 {
                let x = &self.x[i];
                let l = self.half[i];
                if y[i].is_nan() || y[i].abs() > l * (1.0 + 1e-12) {
                    return None;
                }
                // The cell by bisection on the nodes (cheaper than
                // inverting the sinh map: asinh is a log1p and a hypot).
                // b counts the interior nodes at or below y, so x_b ≤ y ≤
                // x_{b+1} (up to the slack at the ends). On a node either
                // neighbouring cell would do: the interpolation there is
                // the node's value in both.
                let b = x[1..self.nodes - 1].partition_point(|&xj| xj <= y[i]);
                cell.t[i] = ((y[i] - x[b]) / (x[b + 1] - x[b])).clamp(0.0, 1.0);
                cell.b[i] = b as u32;
                cell.base += b * self.stride[i];
                continue;
            }
            let f = (y[i] + self.half[i]) / self.h[i];
            // A hair of slack so that nodes mapped onto the boundary stay in.
            if !(f >= -1e-9 && f <= top + 1e-9) {
                return None;
            }
            let f = f.clamp(0.0, top);
            let b = (f as usize).min(self.nodes - 2);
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
        self.interp_corners(v, cell, self.is_graded())
    }
    /// The corner sum of [`Grid::interp_cell`] (uniform: second
    /// differences) and [`Grid::interp_graded`] (graded: w² times the
    /// unequal-spacing second derivative).
    #[inline]
    fn interp_corners(&self, v: &[f64], cell: &Cell, graded: bool) -> f64 {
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
                let d2 = if graded {
                    self.second_derivative(v, idx, js[i], i)
                } else {
                    self.second_diff(v, idx, js[i], i)
                };
                curv[i] += w * d2;
            }
        }
        let mut out = lin;
        for i in 0..n {
            let ti = cell.t[i];
            let k = if graded {
                let wc = self.cell_width(i, cell.b[i] as usize);
                0.5 * ti * (1.0 - ti) * wc * wc
            } else {
                0.5 * ti * (1.0 - ti)
            };
            out -= k * curv[i];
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

/// One axis of [`Cross`]: its stride, the local coordinate t and 1 − t,
/// the two nodes besides the corners that its curvature term reads
/// (offsets `e` from the cell's base node b along the axis, in nodes) and
/// the term's weights on [e₀, b, b + 1, e₁].
#[derive(Clone, Copy, Default)]
struct CrossAxis {
    s: usize,
    t: f64,
    u: f64,
    e: [isize; 2],
    c: [f64; 4],
}

/// The curvature-corrected interpolation in a cell, one axis at a time
/// (type-level recursion, so that every level is inlined): `lin` is the
/// multilinear interpolation over the remaining axes, `both` returns it
/// with the sum of the remaining axes' curvature terms. The term of an
/// axis needs the multilinear interpolation of the later axes on four
/// nodes of that axis only (the corners and two more): 2^n + n·2^n reads.
trait Cross {
    fn lin(ax: &[CrossAxis], v: &[f64], o: usize) -> f64;
    fn both(ax: &[CrossAxis], v: &[f64], o: usize) -> (f64, f64);
}

struct Z;
struct S<T>(std::marker::PhantomData<T>);

impl Cross for Z {
    #[inline(always)]
    fn lin(_: &[CrossAxis], v: &[f64], o: usize) -> f64 {
        v[o]
    }
    #[inline(always)]
    fn both(_: &[CrossAxis], v: &[f64], o: usize) -> (f64, f64) {
        (v[o], 0.0)
    }
}

impl<T: Cross> Cross for S<T> {
    #[inline(always)]
    fn lin(ax: &[CrossAxis], v: &[f64], o: usize) -> f64 {
        let (a, rest) = (&ax[0], &ax[1..]);
        a.u * T::lin(rest, v, o) + a.t * T::lin(rest, v, o + a.s)
    }
    #[inline(always)]
    fn both(ax: &[CrossAxis], v: &[f64], o: usize) -> (f64, f64) {
        let (a, rest) = (&ax[0], &ax[1..]);
        let at = |e: isize| (o as isize + e * a.s as isize) as usize;
        let (l0, c0) = T::both(rest, v, o);
        let (l1, c1) = T::both(rest, v, o + a.s);
        let le = T::lin(rest, v, at(a.e[0]));
        let lf = T::lin(rest, v, at(a.e[1]));
        let here = a.c[0] * le + a.c[1] * l0 + a.c[2] * l1 + a.c[3] * lf;
        (a.u * l0 + a.t * l1, a.u * c0 + a.t * c1 + here)
    }
}

/// A located grid cell.
#[derive(Debug, Clone, Copy)]
pub struct Cell {
    pub base: usize,
    pub b: [u32; MAX_DIM],
    pub t: [f64; MAX_DIM],
}
