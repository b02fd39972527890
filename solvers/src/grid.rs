//! The grid machinery of MODEL.md §7: whitening, the box, the Gaussian
//! blur kernel and the interpolation stencil.
//!
//! In whitened coordinates ξ = S^{−1}η (S S' = W on the axes W excites) the
//! noise is N(0, I), so E V(y + w) is a separable blur: one 1-D pass per
//! noisy axis. The kernel is exact for the piecewise-linear interpolant of
//! the nodal values: tap d is ∫ hat(z/h − d) φ(z) dz, so blur and
//! multilinear interpolation describe one and the same function.

use crate::error::Result;
use faer::Mat;
use voi::linalg::{inverse, sym_eig, Matrix};

/// Relative eigenvalue below which an axis of W counts as noise-free.
pub const NOISE_TOL: f64 = 1e-12;

/// η = S ξ with S S' = W on the noisy axes; noise-free axes keep unit scale
/// and get no blur.
#[derive(Debug, Clone)]
pub struct Whitening {
    pub s: Matrix,
    pub s_inv: Matrix,
    pub noisy: Vec<bool>,
}

impl Whitening {
    pub fn new(w: &Matrix) -> Result<Whitening> {
        let (vals, u) = sym_eig("W", w)?;
        let n = w.nrows();
        let vmax = vals.iter().cloned().fold(0.0, f64::max);
        let noisy: Vec<bool> = vals
            .iter()
            .map(|&v| v > NOISE_TOL * vmax.max(f64::MIN_POSITIVE))
            .collect();
        let scale: Vec<f64> = vals
            .iter()
            .zip(&noisy)
            .map(|(&v, &z)| if z { v.sqrt() } else { 1.0 })
            .collect();
        let s = Mat::from_fn(n, n, |i, j| u[(i, j)] * scale[j]);
        let s_inv = inverse(&s);
        Ok(Whitening { s, s_inv, noisy })
    }
}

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
        Some(self.interp_cell(values, &cell))
    }
    /// The cell holding y: its base node, per-axis base index and local
    /// coordinates t ∈ [0, 1].
    pub fn locate(&self, y: &[f64]) -> Option<Cell> {
        let mut cell = Cell {
            base: 0,
            b: [0; 3],
            t: [0.0; 3],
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
    fn second_diff(&self, v: &[f64], idx: usize, j: usize, axis: usize) -> f64 {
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
        let mut curv = [0.0; 3];
        for c in 0..(1usize << n) {
            let mut w = 1.0;
            let mut idx = cell.base;
            let mut js = [0usize; 3];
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
}

/// A located grid cell.
#[derive(Debug, Clone, Copy)]
pub struct Cell {
    pub base: usize,
    pub b: [u32; 3],
    pub t: [f64; 3],
}

/// The interpolation stencil of y = Ã ξ at every node: fixed for a
/// time-invariant Ã, so it is computed once per pair of grids.
#[derive(Debug, Clone)]
pub struct Stencil {
    /// The cell of Ãξ, or `None` when Ãξ leaves the box.
    pub cells: Vec<Option<Cell>>,
}

impl Stencil {
    /// For every node ξ of `from`, the cell of `to` holding Ãξ.
    pub fn new(from: &Grid, to: &Grid, a_tilde: &[f64]) -> Stencil {
        let n = from.dim;
        let mut xi = vec![0.0; n];
        let mut y = vec![0.0; n];
        let cells = (0..from.total)
            .map(|idx| {
                from.point(idx, &mut xi);
                voi::linalg::mat_vec(a_tilde, &xi, &mut y);
                to.locate(&y)
            })
            .collect();
        Stencil { cells }
    }
    /// Interpolated G at Ãξ_idx, or `far` when Ãξ leaves the box.
    #[inline]
    pub fn apply(&self, to: &Grid, idx: usize, g: &[f64], far: f64) -> f64 {
        match &self.cells[idx] {
            Some(c) => to.interp_cell(g, c),
            None => far,
        }
    }
}

/// Blur kernel of spacing h (whitened units), for nodal values that are
/// lumped projections u_l = (1/h)∫ f hat_l (see [`lumped_last_axis`]).
///
/// Then G_i = Σ_l u_l k_{l−i} = ∫ f(x) Σ_l hat_l(x) k_{l−i}/h dx, so the
/// effective kernel is the piecewise-linear interpolant of k/h, whose
/// variance is var(k) + h²/6. Sampling a Gaussian of variance 1 − h²/6
/// makes the effective variance exactly 1 (up to exponentially small
/// terms), leaving an O(h⁴) error in the higher moments. Taps reach 7 σ
/// (the neglected tail mass is 3·10⁻¹²).
///
/// Along the other axes the nodal values are point samples of a
/// continuous function, and the plain sampled unit Gaussian is the right
/// (Riemann-sum) kernel: `lumped = false`.
pub fn kernel(h: f64, lumped: bool) -> Vec<f64> {
    let var = if lumped {
        (1.0 - h * h / 6.0).max(0.25)
    } else {
        1.0
    };
    let reach = ((7.0 + h) / h).ceil() as i64;
    let mut w: Vec<f64> = (-reach..=reach)
        .map(|d| {
            let x = d as f64 * h;
            (-0.5 * x * x / var).exp()
        })
        .collect();
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= s);
    w
}

/// Separable blur operator: one kernel per noisy axis.
#[derive(Debug, Clone)]
pub struct Blur {
    kernels: Vec<Option<Vec<f64>>>,
}

impl Blur {
    pub fn new(grid: &Grid, wh: &Whitening) -> Blur {
        Blur {
            kernels: (0..grid.dim)
                .map(|i| {
                    if wh.noisy[i] {
                        Some(kernel(grid.h[i], i + 1 == grid.dim))
                    } else {
                        None
                    }
                })
                .collect(),
        }
    }
    /// Total taps over axes (work per node).
    pub fn taps(&self) -> usize {
        self.kernels.iter().flatten().map(|k| k.len()).sum()
    }
    /// Blurs `u` in place with zero padding (`scratch` has the same length).
    pub fn apply(&self, grid: &Grid, u: &mut [f64], scratch: &mut [f64]) {
        for (axis, k) in self.kernels.iter().enumerate() {
            let Some(k) = k else { continue };
            blur_axis(u, scratch, grid.nodes, grid.stride[axis], k);
            u.copy_from_slice(scratch);
        }
    }
}

/// out = in convolved with k along one axis (zero padding). The array is
/// [outer][nodes][inner] with inner = stride of the axis.
fn blur_axis(input: &[f64], out: &mut [f64], nodes: usize, inner: usize, k: &[f64]) {
    let reach = (k.len() / 2) as isize;
    let line = nodes * inner;
    let outer = input.len() / line;
    if inner == 1 {
        // Tap-major: each tap is one contiguous axpy, which vectorises.
        for o in 0..outer {
            let src = &input[o * line..(o + 1) * line];
            let dst = &mut out[o * line..(o + 1) * line];
            dst.iter_mut().for_each(|x| *x = 0.0);
            for (t, &w) in k.iter().enumerate() {
                let off = t as isize - reach;
                let (j0, j1) = if off < 0 {
                    ((-off) as usize, nodes)
                } else {
                    (0, nodes.saturating_sub(off as usize))
                };
                if j0 >= j1 {
                    continue;
                }
                let s0 = (j0 as isize + off) as usize;
                let sseg = &src[s0..s0 + (j1 - j0)];
                for (x, &v) in dst[j0..j1].iter_mut().zip(sseg) {
                    *x += w * v;
                }
            }
        }
    } else {
        for o in 0..outer {
            let src = &input[o * line..(o + 1) * line];
            let dst = &mut out[o * line..(o + 1) * line];
            for j in 0..nodes {
                let row = &mut dst[j * inner..(j + 1) * inner];
                row.iter_mut().for_each(|x| *x = 0.0);
                let lo = (j as isize - reach).max(0) as usize;
                let hi = ((j as isize + reach) as usize).min(nodes - 1);
                for l in lo..=hi {
                    let w = k[(l as isize - j as isize + reach) as usize];
                    let s = &src[l * inner..(l + 1) * inner];
                    for (x, &v) in row.iter_mut().zip(s) {
                        *x += w * v;
                    }
                }
            }
        }
    }
}

/// Marks, for every cell [idx, idx+1] along the last axis whose two nodes
/// decide differently, where in the cell the decision switches
/// (t ∈ [0, 1], from `locate`); other cells are left untouched.
pub fn find_crossings(
    grid: &Grid,
    send: &[bool],
    t: &mut [f64],
    mut locate: impl FnMut(usize) -> f64,
) {
    let nn = grid.nodes;
    for idx in 0..grid.total {
        if idx % nn != nn - 1 && send[idx] != send[idx + 1] {
            t[idx] = locate(idx).clamp(0.0, 1.0);
        }
    }
}

/// Lumped projection along the last axis of f = (1 − δ)·D, where D is the
/// piecewise-linear interpolant of the nodal values `d` and δ the send
/// indicator, switching inside a cell at the crossing `t`:
/// u_j = (1/h) ∫ f hat_j. With these values the hat-exact blur integrates
/// a discontinuous f to second order (the sampled value would be first
/// order), which is what evaluating a policy with a jump at its switching
/// surface (the proxy's ρ-jump, a send count) needs.
pub fn lumped_last_axis(grid: &Grid, d: &[f64], send: &[bool], t: &[f64], u: &mut [f64]) {
    let nn = grid.nodes;
    u.iter_mut().for_each(|x| *x = 0.0);
    // ∫_a^b of (1−s)², s(1−s), s² over the no-send part of a cell.
    let moments = |a: f64, b: f64| {
        let f00 = |s: f64| -(1.0 - s).powi(3) / 3.0;
        let f01 = |s: f64| s * s / 2.0 - s * s * s / 3.0;
        let f11 = |s: f64| s * s * s / 3.0;
        (f00(b) - f00(a), f01(b) - f01(a), f11(b) - f11(a))
    };
    // ∫_a^b of s(1−s)·(1−s) and s(1−s)·s.
    let bump = |a: f64, b: f64| {
        let f0 = |s: f64| s * s / 2.0 - 2.0 * s * s * s / 3.0 + s.powi(4) / 4.0;
        let f1 = |s: f64| s * s * s / 3.0 - s.powi(4) / 4.0;
        (f0(b) - f0(a), f1(b) - f1(a))
    };
    let full = (1.0 / 3.0, 1.0 / 6.0, 1.0 / 3.0);
    let full_bump = (1.0 / 12.0, 1.0 / 12.0);
    let second = |line: &[f64], j: usize| -> f64 {
        let j = j.clamp(1, nn - 2);
        line[j - 1] - 2.0 * line[j] + line[j + 1]
    };
    for l in 0..grid.total / nn {
        let base = l * nn;
        let line = &d[base..base + nn];
        for j in 0..nn - 1 {
            let (i0, i1) = (base + j, base + j + 1);
            let ((i00, i01, i11), (b0, b1)) = match (send[i0], send[i1]) {
                (true, true) => continue,
                (false, false) => (full, full_bump),
                (false, true) => (moments(0.0, t[i0]), bump(0.0, t[i0])),
                (true, false) => (moments(t[i0], 1.0), bump(t[i0], 1.0)),
            };
            // D(s) = lin(s) − c s(1−s) with c = h² D''/2 ≈ mean Δ²/2.
            let c = 0.25 * (second(line, j) + second(line, j + 1));
            u[i0] += d[i0] * i00 + d[i1] * i01 - c * b0;
            u[i1] += d[i0] * i01 + d[i1] * i11 - c * b1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_variance_plus_hat_variance_is_one() {
        // The effective kernel (the kernel plus the hat of the lumped
        // projection) must have the noise's unit variance.
        for h in [0.05, 0.3, 0.6] {
            let k = kernel(h, true);
            let r = (k.len() / 2) as f64;
            let sum: f64 = k.iter().sum();
            let var: f64 = k
                .iter()
                .enumerate()
                .map(|(i, w)| w * ((i as f64 - r) * h).powi(2))
                .sum();
            assert!((sum - 1.0).abs() < 1e-14);
            assert!((var + h * h / 6.0 - 1.0).abs() < 1e-7, "h {h}: var {var}");
        }
    }
}
