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
    /// Multilinear interpolation of nodal values at y; `None` outside the box.
    pub fn interp(&self, values: &[f64], y: &[f64]) -> Option<f64> {
        let (base, w) = self.locate(y)?;
        let mut s = 0.0;
        for (c, wc) in w.iter().enumerate().take(1 << self.dim) {
            s += wc * values[base + self.corner_offset(c)];
        }
        Some(s)
    }
    fn corner_offset(&self, c: usize) -> usize {
        let mut off = 0;
        for i in 0..self.dim {
            if c >> (self.dim - 1 - i) & 1 == 1 {
                off += self.stride[i];
            }
        }
        off
    }
    /// Base node and the 2^n corner weights of the cell holding y.
    pub fn locate(&self, y: &[f64]) -> Option<(usize, [f64; 8])> {
        let mut base = 0;
        let mut t = [0.0; 3];
        let top = (self.nodes - 1) as f64;
        for i in 0..self.dim {
            let f = (y[i] + self.half[i]) / self.h[i];
            // A hair of slack so that nodes mapped onto the boundary stay in.
            if !(f >= -1e-9 && f <= top + 1e-9) {
                return None;
            }
            let f = f.clamp(0.0, top);
            let b = (f.floor() as usize).min(self.nodes - 2);
            t[i] = f - b as f64;
            base += b * self.stride[i];
        }
        let mut w = [0.0; 8];
        for (c, wc) in w.iter_mut().enumerate().take(1 << self.dim) {
            let mut p = 1.0;
            for (i, ti) in t.iter().enumerate().take(self.dim) {
                p *= if c >> (self.dim - 1 - i) & 1 == 1 {
                    *ti
                } else {
                    1.0 - ti
                };
            }
            *wc = p;
        }
        Some((base, w))
    }
}

/// The interpolation stencil of y = Ã ξ at every node: fixed for a
/// time-invariant Ã, so it is computed once per problem and grid.
#[derive(Debug, Clone)]
pub struct Stencil {
    /// Base node of the cell, or `u32::MAX` when Ãξ leaves the box.
    pub base: Vec<u32>,
    /// 2^n weights per node.
    pub weights: Vec<f64>,
    /// Flat offsets of the 2^n corners.
    pub corners: Vec<usize>,
}

impl Stencil {
    pub fn new(grid: &Grid, a_tilde: &[f64]) -> Stencil {
        let n = grid.dim;
        let nc = 1 << n;
        let mut base = vec![u32::MAX; grid.total];
        let mut weights = vec![0.0; grid.total * nc];
        let mut xi = vec![0.0; n];
        let mut y = vec![0.0; n];
        for idx in 0..grid.total {
            grid.point(idx, &mut xi);
            voi::linalg::mat_vec(a_tilde, &xi, &mut y);
            if let Some((b, w)) = grid.locate(&y) {
                base[idx] = b as u32;
                weights[idx * nc..(idx + 1) * nc].copy_from_slice(&w[..nc]);
            }
        }
        let corners = (0..nc).map(|c| grid.corner_offset(c)).collect();
        Stencil {
            base,
            weights,
            corners,
        }
    }
    /// Interpolated G at Ãξ_idx, or `far` when Ãξ leaves the box.
    #[inline]
    pub fn apply(&self, idx: usize, g: &[f64], far: f64) -> f64 {
        let b = self.base[idx];
        if b == u32::MAX {
            return far;
        }
        let b = b as usize;
        let nc = self.corners.len();
        let w = &self.weights[idx * nc..(idx + 1) * nc];
        let mut s = 0.0;
        for c in 0..nc {
            s += w[c] * g[b + self.corners[c]];
        }
        s
    }
}

fn std_normal_pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// ∫_a^b φ, computed from the tail that keeps precision.
fn normal_mass(a: f64, b: f64) -> f64 {
    use statrs::function::erf::erfc;
    let s = std::f64::consts::SQRT_2;
    if a >= 0.0 {
        0.5 * (erfc(a / s) - erfc(b / s))
    } else if b <= 0.0 {
        0.5 * (erfc(-b / s) - erfc(-a / s))
    } else {
        1.0 - 0.5 * erfc(b / s) - 0.5 * erfc(-a / s)
    }
}

/// Blur kernel of spacing h (whitened units): taps d = −R..=R with
/// w_d = ∫ max(0, 1 − |z − d h|/h) φ(z) dz, normalised to sum 1.
pub fn kernel(h: f64) -> Vec<f64> {
    let reach = ((8.5 + h) / h).ceil() as i64;
    let mut w: Vec<f64> = (-reach..=reach)
        .map(|d| {
            let c = d as f64 * h;
            let (l, r) = (c - h, c + h);
            let left = ((std_normal_pdf(l) - std_normal_pdf(c)) - l * normal_mass(l, c)) / h;
            let right = (r * normal_mass(c, r) - (std_normal_pdf(c) - std_normal_pdf(r))) / h;
            (left + right).max(0.0)
        })
        .collect();
    // Make it exactly symmetric, then normalise.
    let len = w.len();
    for i in 0..len / 2 {
        let m = 0.5 * (w[i] + w[len - 1 - i]);
        w[i] = m;
        w[len - 1 - i] = m;
    }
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
                        Some(kernel(grid.h[i]))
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
        for o in 0..outer {
            let src = &input[o * line..(o + 1) * line];
            let dst = &mut out[o * line..(o + 1) * line];
            for (j, d) in dst.iter_mut().enumerate() {
                let lo = (j as isize - reach).max(0) as usize;
                let hi = ((j as isize + reach) as usize).min(nodes - 1);
                let mut s = 0.0;
                let k0 = (lo as isize - j as isize + reach) as usize;
                for (t, &v) in src[lo..=hi].iter().enumerate() {
                    s += k[k0 + t] * v;
                }
                *d = s;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_is_exact_on_linear_functions_and_has_unit_variance_plus_hat() {
        // For a piecewise-linear interpolant, E f(x+z) of f(x) = x² sampled
        // at nodes equals the blur; the variance of the kernel is 1 + h²/6
        // (normal plus the hat's variance).
        for h in [0.05, 0.3, 1.0] {
            let k = kernel(h);
            let r = (k.len() / 2) as f64;
            let sum: f64 = k.iter().sum();
            let var: f64 = k
                .iter()
                .enumerate()
                .map(|(i, w)| w * ((i as f64 - r) * h).powi(2))
                .sum();
            assert!((sum - 1.0).abs() < 1e-14);
            assert!((var - (1.0 + h * h / 6.0)).abs() < 1e-7, "h {h}: var {var}");
        }
    }
}
