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
use rayon::prelude::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use std::sync::Arc;
use voi::linalg::{inverse, sym_eig, Matrix};

/// The largest state dimension of the grid solver: the one place that says
/// it. Cells, stencils and off-grid queries hold coordinates in fixed-size
/// arrays of this length (no allocation per query); a larger dimension
/// needs only this constant raised and the memory for nodes^n values per
/// stage.
pub const MAX_DIM: usize = 3;

/// Grids of at least this many nodes split each stage's node loops and
/// blur lines over the rayon pool; smaller ones (the default 65² grid,
/// solved many θ at a time) stay on one thread. Every node's arithmetic
/// is the same either way, so results do not depend on the split.
pub const PAR_MIN_NODES: usize = 1 << 14;
/// Nodes per parallel work item.
const PAR_CHUNK: usize = 2048;

/// out[idx] = f(idx) for every node, in parallel on large grids.
pub fn fill_nodes(out: &mut [f64], f: impl Fn(usize) -> f64 + Sync) {
    if out.len() >= PAR_MIN_NODES {
        out.par_chunks_mut(PAR_CHUNK)
            .enumerate()
            .for_each(|(c, ch)| {
                for (i, o) in ch.iter_mut().enumerate() {
                    *o = f(c * PAR_CHUNK + i);
                }
            });
    } else {
        for (i, o) in out.iter_mut().enumerate() {
            *o = f(i);
        }
    }
}

/// outs[f][idx] = f(idx)[f] for every node and each of F tables.
pub fn fill_nodes_many<const F: usize>(
    outs: [&mut [f64]; F],
    f: impl Fn(usize) -> [f64; F] + Sync,
) {
    let total = outs[0].len();
    let run = |start: usize, chunk: &mut [&mut [f64]; F]| {
        for i in 0..chunk[0].len() {
            let v = f(start + i);
            for (o, x) in chunk.iter_mut().zip(v) {
                o[i] = x;
            }
        }
    };
    let mut chunks: Vec<(usize, [&mut [f64]; F])> = Vec::new();
    let mut rest = outs;
    let mut start = 0;
    let step = if total >= PAR_MIN_NODES {
        PAR_CHUNK
    } else {
        total.max(1)
    };
    while start < total {
        let len = step.min(total - start);
        let mut head: [&mut [f64]; F] = std::array::from_fn(|_| &mut [][..]);
        let mut tail: [&mut [f64]; F] = std::array::from_fn(|_| &mut [][..]);
        for (j, r) in rest.into_iter().enumerate() {
            let (h, t) = r.split_at_mut(len);
            head[j] = h;
            tail[j] = t;
        }
        chunks.push((start, head));
        rest = tail;
        start += len;
    }
    if chunks.len() > 1 {
        chunks.par_iter_mut().for_each(|(s, c)| run(*s, c));
    } else {
        chunks.iter_mut().for_each(|(s, c)| run(*s, c));
    }
}

/// Runs `f(index, chunk)` over consecutive chunks of `len` elements, in
/// parallel when the array is large.
pub(crate) fn for_chunks<T: Send>(data: &mut [T], len: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    if data.len() >= PAR_MIN_NODES && data.len() > len {
        data.par_chunks_mut(len)
            .enumerate()
            .for_each(|(i, c)| f(i, c));
    } else {
        data.chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
    }
}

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
        let n = self.dim;
        if (0..n).any(|i| cell.b[i] == 0 || cell.b[i] as usize + 2 >= self.nodes) {
            return Some(self.interp_cell(values, &cell));
        }
        // Interior cell: the unrolled path (same bits).
        let t = &cell.t[..n];
        Some(match n {
            1 => self.interp_interior::<1, 1>([values], cell.base, t)[0],
            2 => self.interp_interior::<2, 1>([values], cell.base, t)[0],
            _ => self.interp_interior::<3, 1>([values], cell.base, t)[0],
        })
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
    /// [`Grid::interp_cell`] for a cell whose corners all have both
    /// neighbours on every axis (no edge rule needed), unrolled for the
    /// dimension: the same arithmetic in the same order, so the same bits.
    #[inline(always)]
    fn interp_interior<const N: usize, const F: usize>(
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

/// A located grid cell.
#[derive(Debug, Clone, Copy)]
pub struct Cell {
    pub base: usize,
    pub b: [u32; MAX_DIM],
    pub t: [f64; MAX_DIM],
}

/// The interpolation stencil of y = Ã ξ at every node: fixed for a
/// time-invariant Ã, so it is computed once per pair of grids.
///
/// Stored compactly (4 + 8n bytes a node) because every stage streams it
/// once: the cell's base node, with [`EDGE`] set when a corner lies on the
/// box edge (the slow path with the edge rule) and [`OUTSIDE`] when Ãξ
/// leaves the box; and the local coordinates t, n per node.
#[derive(Debug, Clone)]
pub struct Stencil {
    dim: usize,
    base: Vec<u32>,
    t: Vec<f64>,
}

/// Flag of a cell with a corner on the box edge.
const EDGE: u32 = 1 << 31;
/// Marker of a point outside the box.
const OUTSIDE: u32 = u32::MAX;

impl Stencil {
    /// Largest grid a stencil can index.
    pub const MAX_NODES: usize = (EDGE - 1) as usize;

    /// For every node ξ of `from`, the cell of `to` holding Ãξ.
    pub fn new(from: &Grid, to: &Grid, a_tilde: &[f64]) -> Stencil {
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
        if from.total >= PAR_MIN_NODES {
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
    fn apply_edge<const F: usize>(
        &self,
        to: &Grid,
        idx: usize,
        g: [&[f64]; F],
        far: [f64; F],
    ) -> [f64; F] {
        match self.cell(to, idx) {
            Some(c) => g.map(|g| to.interp_cell(g, &c)),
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
        for i in 0..self.dim {
            cell.b[i] = ((base / to.stride[i]) % to.nodes) as u32;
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
        if b & EDGE != 0 {
            return self.apply_edge(to, idx, g, far);
        }
        let t = &self.t[idx * self.dim..(idx + 1) * self.dim];
        match self.dim {
            1 => to.interp_interior::<1, F>(g, b as usize, t),
            2 => to.interp_interior::<2, F>(g, b as usize, t),
            _ => to.interp_interior::<3, F>(g, b as usize, t),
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

/// Kernels of at least this many taps are applied by FFT (measured on this
/// machine: below it the blocked direct sum is faster; see the README).
pub const FFT_MIN_TAPS: usize = 64;

/// One axis of the blur: a direct sum for short kernels, an FFT
/// convolution (zero-padded to a linear one) for long ones.
#[derive(Clone)]
enum AxisBlur {
    Direct(Vec<f64>),
    Fft(Arc<FftConv>),
}

/// Linear convolution of a line of `nodes` values with a symmetric kernel
/// by a real FFT of length `len` ≥ nodes + reach (so no wrap-around
/// reaches the kept outputs). The kernel's spectrum is real (the kernel is
/// even) and carries the 1/len of the inverse transform.
struct FftConv {
    nodes: usize,
    len: usize,
    spectrum: Vec<f64>,
    fwd: Arc<dyn RealToComplex<f64>>,
    inv: Arc<dyn ComplexToReal<f64>>,
}

/// Smallest 2^a 3^b ≥ n, even (the sizes the FFT is fastest at).
fn fft_len(n: usize) -> usize {
    let mut best = usize::MAX;
    let mut p3 = 1;
    while p3 < 2 * n {
        let mut v = p3;
        while v < n || v % 2 == 1 {
            v *= 2;
        }
        best = best.min(v);
        p3 *= 3;
    }
    best
}

impl FftConv {
    fn new(nodes: usize, k: &[f64]) -> FftConv {
        let reach = k.len() / 2;
        let len = fft_len(nodes + reach);
        let mut planner = RealFftPlanner::<f64>::new();
        let fwd = planner.plan_fft_forward(len);
        let inv = planner.plan_fft_inverse(len);
        let mut circ = vec![0.0; len];
        for (t, &w) in k.iter().enumerate() {
            let d = t as isize - reach as isize;
            circ[d.rem_euclid(len as isize) as usize] += w;
        }
        let mut spec = fwd.make_output_vec();
        fwd.process(&mut circ, &mut spec)
            .expect("buffer lengths come from the plan");
        let spectrum = spec.iter().map(|c| c.re / len as f64).collect();
        FftConv {
            nodes,
            len,
            spectrum,
            fwd,
            inv,
        }
    }
    /// Convolves `line` (length `nodes`) into `out` using the buffers.
    fn apply(&self, bufs: &mut FftBuffers, line: impl Iterator<Item = f64>, out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.nodes);
        let b = bufs.fit(self);
        for (x, v) in b.real.iter_mut().zip(line) {
            *x = v;
        }
        b.real[self.nodes..].iter_mut().for_each(|x| *x = 0.0);
        self.fwd
            .process_with_scratch(&mut b.real, &mut b.spec, &mut b.scratch)
            .expect("buffer lengths come from the plan");
        for (c, &w) in b.spec.iter_mut().zip(&self.spectrum) {
            *c *= w;
        }
        // Exactly real ends, as the inverse real transform requires.
        b.spec[0].im = 0.0;
        if let Some(last) = b.spec.last_mut() {
            last.im = 0.0;
        }
        self.inv
            .process_with_scratch(&mut b.spec, &mut b.real, &mut b.scratch)
            .expect("buffer lengths come from the plan");
        out.copy_from_slice(&b.real[..self.nodes]);
    }
}

impl std::fmt::Debug for FftConv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FftConv({} nodes, length {})", self.nodes, self.len)
    }
}

impl std::fmt::Debug for AxisBlur {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AxisBlur::Direct(k) => write!(f, "Direct({} taps)", k.len()),
            AxisBlur::Fft(c) => c.fmt(f),
        }
    }
}

/// Per-thread FFT work buffers, grown on first use and reused.
#[derive(Default)]
struct FftBuffers {
    real: Vec<f64>,
    spec: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl FftBuffers {
    fn fit(&mut self, c: &FftConv) -> &mut FftBuffers {
        let ns = c.fwd.get_scratch_len().max(c.inv.get_scratch_len());
        self.real.resize(c.len, 0.0);
        self.spec.resize(c.len / 2 + 1, Complex::default());
        if self.scratch.len() < ns {
            self.scratch.resize(ns, Complex::default());
        }
        self
    }
}

thread_local! {
    /// The transposed block of a strided FFT pass.
    static COLUMNS: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
    static FFT_BUFFERS: std::cell::RefCell<FftBuffers> = std::cell::RefCell::new(FftBuffers::default());
}

/// Separable blur operator: one kernel per noisy axis.
#[derive(Debug, Clone)]
pub struct Blur {
    axes: Vec<Option<AxisBlur>>,
}

impl Blur {
    pub fn new(grid: &Grid, wh: &Whitening) -> Blur {
        Blur::with_fft_threshold(grid, wh, FFT_MIN_TAPS)
    }
    /// [`Blur::new`] with FFT for kernels of at least `fft_min_taps` taps
    /// (`usize::MAX`: always direct; 0: always FFT).
    pub fn with_fft_threshold(grid: &Grid, wh: &Whitening, fft_min_taps: usize) -> Blur {
        Blur {
            axes: (0..grid.dim)
                .map(|i| {
                    if !wh.noisy[i] {
                        return None;
                    }
                    let k = kernel(grid.h[i], i + 1 == grid.dim);
                    Some(if k.len() >= fft_min_taps {
                        AxisBlur::Fft(Arc::new(FftConv::new(grid.nodes, &k)))
                    } else {
                        AxisBlur::Direct(k)
                    })
                })
                .collect(),
        }
    }
    /// Total taps over axes applied by direct sums (work per node).
    pub fn taps(&self) -> usize {
        self.axes
            .iter()
            .flatten()
            .map(|a| match a {
                AxisBlur::Direct(k) => k.len(),
                AxisBlur::Fft(_) => 0,
            })
            .sum()
    }
    /// Blurs `u` in place with zero padding (`scratch` has the same length).
    pub fn apply(&self, grid: &Grid, u: &mut [f64], scratch: &mut [f64]) {
        self.apply_on(grid, u, scratch, &Support::All, false)
    }
    /// [`Blur::apply`] for a `u` that is zero outside `support`: lines of a
    /// pass that lie wholly outside the current support are zero on output
    /// too and are not transformed (the same bits as transforming them).
    /// The passes run in order of decreasing support extent, which leaves
    /// the fewest lines for the first one.
    ///
    /// With `even` (u(−ξ) = u(ξ), so u[idx] = u[total−1−idx]) each pass
    /// transforms the lines of one half and mirrors the other, which also
    /// keeps the result exactly even.
    pub fn apply_on(
        &self,
        grid: &Grid,
        u: &mut [f64],
        scratch: &mut [f64],
        support: &Support,
        even: bool,
    ) {
        let mut bounds: Vec<(usize, usize)> = match support {
            Support::Empty => {
                u.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            Support::All => vec![(0, grid.nodes - 1); grid.dim],
            Support::Box(b) => b.clone(),
        };
        let mut order: Vec<usize> = (0..grid.dim).filter(|&a| self.axes[a].is_some()).collect();
        if matches!(support, Support::Box(_)) {
            // Stable: equal extents keep the axis order.
            order.sort_by_key(|&a| std::cmp::Reverse(bounds[a].1 - bounds[a].0));
        }
        // Ping-pong between the two buffers: one copy at most, at the end.
        let mut in_u = true;
        for axis in order {
            let Some(a) = &self.axes[axis] else { continue };
            let lines = Lines::of(grid, axis, &bounds);
            let (src, dst): (&[f64], &mut [f64]) = if in_u { (u, scratch) } else { (scratch, u) };
            let inner = grid.stride[axis];
            match a {
                AxisBlur::Direct(k) => blur_axis(src, dst, grid.nodes, inner, k, &lines, even),
                AxisBlur::Fft(c) => fft_axis(src, dst, grid.nodes, inner, c, &lines, even),
            }
            // The blur spreads along the axis.
            bounds[axis] = (0, grid.nodes - 1);
            in_u = !in_u;
        }
        if !in_u {
            u.copy_from_slice(scratch);
        }
    }
}

/// Where a table may be nonzero.
#[derive(Debug, Clone, PartialEq)]
pub enum Support {
    /// Anywhere.
    All,
    /// Nowhere.
    Empty,
    /// Within an inclusive node-index range per axis.
    Box(Vec<(usize, usize)>),
}

/// The support of the lumped projection of (1 − δ)·D: the nodes that do
/// not send, widened by one node along the last axis (the projection
/// spreads to the neighbours of a no-send node along that axis).
pub fn no_send_support(grid: &Grid, send: &[bool]) -> Support {
    let nn = grid.nodes;
    let n = grid.dim;
    let mut b = vec![(usize::MAX, 0usize); n];
    for (l, line) in send.chunks(nn).enumerate() {
        let Some(first) = line.iter().position(|&s| !s) else {
            continue;
        };
        let last = line.iter().rposition(|&s| !s).unwrap_or(first);
        let mut r = l;
        for a in (0..n - 1).rev() {
            let c = r % nn;
            r /= nn;
            b[a] = (b[a].0.min(c), b[a].1.max(c));
        }
        let (lo, hi) = (first.saturating_sub(1), (last + 1).min(nn - 1));
        b[n - 1] = (b[n - 1].0.min(lo), b[n - 1].1.max(hi));
    }
    if b[0].0 == usize::MAX {
        Support::Empty
    } else {
        Support::Box(b)
    }
}

/// The lines of one blur pass to transform: with the array seen as
/// [outer][nodes][inner], those with outer index in `outer` and inner
/// index in `inner` (flat ranges covering the support; the others are
/// zero).
struct Lines {
    outer: (usize, usize),
    inner: (usize, usize),
}

impl Lines {
    fn of(grid: &Grid, axis: usize, b: &[(usize, usize)]) -> Lines {
        let line = grid.nodes * grid.stride[axis];
        let (mut o, mut i) = ((0, 0), (0, 0));
        for (a, &(lo, hi)) in b.iter().enumerate() {
            if a < axis {
                let s = grid.stride[a] / line;
                o = (o.0 + lo * s, o.1 + hi * s);
            } else if a > axis {
                let s = grid.stride[a];
                i = (i.0 + lo * s, i.1 + hi * s);
            }
        }
        Lines { outer: o, inner: i }
    }

    #[cfg(test)]
    fn full(total: usize, nodes: usize, inner: usize) -> Lines {
        Lines {
            outer: (0, total / (nodes * inner) - 1),
            inner: (0, inner - 1),
        }
    }
    fn has_outer(&self, o: usize) -> bool {
        (self.outer.0..=self.outer.1).contains(&o)
    }
}

/// u[idx] = u[total−1−idx] for idx ≥ start (start ≥ total/2): the second
/// half of an even table from its first.
fn mirror_tail(u: &mut [f64], start: usize) {
    let total = u.len();
    // A single line (1-D): fold at the centre node.
    let start = start.min(total / 2 + 1);
    let (lo, hi) = u.split_at_mut(start);
    for (i, x) in hi.iter_mut().enumerate() {
        *x = lo[total - 1 - (start + i)];
    }
}

/// The first of `count` chunks of an even table that is the mirror image
/// of an earlier one.
pub(crate) fn mirrored_from(count: usize) -> usize {
    (count - 1) / 2 + 1
}

/// The FFT convolution along one axis, line by line: `u` in, `out` out;
/// only the `lines` are transformed, the others set to zero.
fn fft_axis(
    u: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    c: &FftConv,
    lines: &Lines,
    even: bool,
) {
    let line = nodes * inner;
    let outer = u.len() / line;
    let with_bufs = |f: &mut dyn FnMut(&mut FftBuffers)| {
        FFT_BUFFERS.with(|cell| f(&mut cell.borrow_mut()));
    };
    if inner == 1 {
        let stop = if even { mirrored_from(outer) } else { outer };
        for_chunks(&mut out[..stop * line], line, |o, dst| {
            if lines.has_outer(o) {
                with_bufs(&mut |b| c.apply(b, u[o * line..(o + 1) * line].iter().copied(), dst));
            } else {
                dst.iter_mut().for_each(|x| *x = 0.0);
            }
        });
        if even {
            mirror_tail(out, stop * line);
        }
        return;
    }
    // Strided lines: the columns i of each block, gathered from `u` and
    // written as rows of a transposed block, then put back in place. An
    // even table with one block: the columns of the first half only.
    let fold = even && outer == 1;
    let (i0, mut i1) = lines.inner;
    if fold {
        i1 = i1.min(mirrored_from(inner) - 1);
    }
    let width = (i1 + 1).saturating_sub(i0);
    COLUMNS.with(|cell| {
        let mut cols = cell.borrow_mut();
        cols.resize(width * nodes, 0.0);
        for o in 0..outer {
            let src = &u[o * line..(o + 1) * line];
            let dst = &mut out[o * line..(o + 1) * line];
            if !lines.has_outer(o) {
                dst.iter_mut().for_each(|x| *x = 0.0);
                continue;
            }
            for_chunks(&mut cols, nodes, |ci, col| {
                let i = i0 + ci;
                with_bufs(&mut |b| c.apply(b, (0..nodes).map(|l| src[l * inner + i]), col));
            });
            let cols = &*cols;
            for_chunks(dst, inner, |l, row| {
                row[..i0.min(i1 + 1)].iter_mut().for_each(|x| *x = 0.0);
                row[i1 + 1..].iter_mut().for_each(|x| *x = 0.0);
                for (ci, x) in row[i0.min(i1 + 1)..=i1].iter_mut().enumerate() {
                    *x = cols[ci * nodes + l];
                }
            });
            if fold {
                // Column i > half of row l is column inner−1−i of row
                // nodes−1−l.
                let half = mirrored_from(inner);
                for l in 0..nodes {
                    for i in half..inner {
                        dst[l * inner + i] = dst[(nodes - 1 - l) * inner + (inner - 1 - i)];
                    }
                }
                if inner % 2 == 1 {
                    // The middle column is its own mirror image.
                    let mid = inner / 2;
                    for l in nodes / 2 + 1..nodes {
                        dst[l * inner + mid] = dst[(nodes - 1 - l) * inner + mid];
                    }
                }
            }
        }
    });
    if even && !fold {
        // Several blocks (a middle axis in 3-D): all computed, the second
        // half overwritten by the mirror of the first, to stay exactly even.
        let total = out.len();
        mirror_tail(out, total / 2 + 1);
    }
}

/// Lanes of one accumulator block of the blur: 16 doubles are four AVX
/// registers (eight SSE2 ones), enough independent sums to hide the add
/// latency, few enough to stay in registers.
const LANES: usize = 16;

/// out = in convolved with k along one axis (zero padding). The array is
/// [outer][nodes][inner] with inner = stride of the axis.
///
/// Output-major with a block of [`LANES`] accumulators held in registers
/// across the taps: one load and one multiply-add per tap and output, no
/// stores in the tap loop. The arithmetic (each output summed over its
/// taps in tap order, separate multiply and add) is the same on every
/// path, so the AVX path chosen at run time gives the same bits as the
/// portable one.
fn blur_axis(
    input: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    k: &[f64],
    lines: &Lines,
    even: bool,
) {
    // An even table: the rows (along the pass: lines; across it: output
    // rows) of the first half, the rest mirrored.
    let rows = if inner == 1 {
        out.len() / nodes
    } else {
        out.len() / inner
    };
    let row = if inner == 1 { nodes } else { inner };
    let stop = if even {
        mirrored_from(rows) * row
    } else {
        out.len()
    };
    let part = &mut out[..stop];
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            unsafe { blur_axis_avx(input, part, nodes, inner, k, lines) };
            if even {
                mirror_tail(out, stop);
            }
            return;
        }
    }
    blur_axis_body(input, part, nodes, inner, k, lines);
    if even {
        mirror_tail(out, stop);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn blur_axis_avx(
    input: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    k: &[f64],
    lines: &Lines,
) {
    blur_axis_body(input, out, nodes, inner, k, lines)
}

#[inline(always)]
fn blur_axis_body(
    input: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    k: &[f64],
    lines: &Lines,
) {
    let reach = k.len() / 2;
    let line = nodes * inner;
    if inner == 1 {
        // Each line is copied into a zero-padded buffer, so every block
        // reads its full tap window without bounds logic.
        let blocks = nodes.div_ceil(LANES);
        let one_line = |o: usize, dst: &mut [f64], pad: &mut Vec<f64>| {
            if !lines.has_outer(o) {
                dst.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            pad.resize(blocks * LANES + 2 * reach, 0.0);
            pad[reach..reach + nodes].copy_from_slice(&input[o * line..(o + 1) * line]);
            for bl in 0..blocks {
                let j0 = bl * LANES;
                let mut acc = [0.0; LANES];
                for (t, &w) in k.iter().enumerate() {
                    let seg = &pad[j0 + t..j0 + t + LANES];
                    for q in 0..LANES {
                        acc[q] += w * seg[q];
                    }
                }
                let len = LANES.min(nodes - j0);
                dst[j0..j0 + len].copy_from_slice(&acc[..len]);
            }
        };
        if out.len() >= PAR_MIN_NODES {
            out.par_chunks_mut(line)
                .enumerate()
                .for_each_init(Vec::new, |pad, (o, dst)| one_line(o, dst, pad));
        } else {
            let mut pad = Vec::new();
            for (o, dst) in out.chunks_mut(line).enumerate() {
                one_line(o, dst, &mut pad);
            }
        }
    } else {
        // Output row r = (outer o, index j), summed over the source rows.
        let (first, last) = lines.inner;
        for_chunks(out, inner, |r, row| {
            let (o, j) = (r / nodes, r % nodes);
            if !lines.has_outer(o) {
                row.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            row[..first].iter_mut().for_each(|x| *x = 0.0);
            row[last + 1..].iter_mut().for_each(|x| *x = 0.0);
            let src = &input[o * line..(o + 1) * line];
            // Taps l − j + reach for the source rows l in [lo, hi].
            let lo = j.saturating_sub(reach);
            let hi = (j + reach).min(nodes - 1);
            let end = last + 1;
            let mut i0 = first;
            while i0 + LANES <= end {
                let mut acc = [0.0; LANES];
                for l in lo..=hi {
                    let w = k[l + reach - j];
                    let seg = &src[l * inner + i0..l * inner + i0 + LANES];
                    for q in 0..LANES {
                        acc[q] += w * seg[q];
                    }
                }
                row[i0..i0 + LANES].copy_from_slice(&acc);
                i0 += LANES;
            }
            if i0 < end {
                let rest = end - i0;
                let mut acc = [0.0; LANES];
                for l in lo..=hi {
                    let w = k[l + reach - j];
                    let seg = &src[l * inner + i0..l * inner + end];
                    for q in 0..rest {
                        acc[q] += w * seg[q];
                    }
                }
                row[i0..end].copy_from_slice(&acc[..rest]);
            }
        });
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
    // `send` may be a prefix of whole lines (the first half of an even
    // table).
    let nn = grid.nodes;
    for (l, line) in send.chunks(nn).enumerate() {
        for j in 0..nn - 1 {
            if line[j] != line[j + 1] {
                let idx = l * nn + j;
                t[idx] = locate(idx).clamp(0.0, 1.0);
            }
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
///
/// With `even` (d, send and the crossings mirror-symmetric) the lines of
/// the first half are projected and the others mirrored.
pub fn lumped_last_axis(
    grid: &Grid,
    d: &[f64],
    send: &[bool],
    t: &[f64],
    u: &mut [f64],
    even: bool,
) {
    let nn = grid.nodes;
    let lines = u.len() / nn;
    let stop = if even {
        mirrored_from(lines) * nn
    } else {
        u.len()
    };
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
    for_chunks(&mut u[..stop], nn, |l, ul| {
        ul.iter_mut().for_each(|x| *x = 0.0);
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
            ul[j] += d[i0] * i00 + d[i1] * i01 - c * b0;
            ul[j + 1] += d[i0] * i01 + d[i1] * i11 - c * b1;
        }
    });
    if even {
        mirror_tail(u, stop);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked blur equals the textbook convolution, summed in tap
    /// order, to the bit, along every axis of a 3-D array whose sizes are
    /// not multiples of the block.
    #[test]
    fn blocked_blur_matches_direct_convolution() {
        let nodes = 21;
        let total = nodes * nodes * nodes;
        let input: Vec<f64> = (0..total)
            .map(|i| ((i * 7919) % 1009) as f64 / 1009.0 - 0.3)
            .collect();
        for (h, lumped) in [(0.4, true), (1.1, false), (3.0, false)] {
            let k = kernel(h, lumped);
            let reach = (k.len() / 2) as isize;
            for inner in [1, nodes, nodes * nodes] {
                let mut out = vec![0.0; total];
                blur_axis(
                    &input,
                    &mut out,
                    nodes,
                    inner,
                    &k,
                    &Lines::full(total, nodes, inner),
                    false,
                );
                for idx in 0..total {
                    let j = ((idx / inner) % nodes) as isize;
                    let mut want = 0.0;
                    for (t, &w) in k.iter().enumerate() {
                        let l = j + t as isize - reach;
                        if (0..nodes as isize).contains(&l) {
                            let src = (idx as isize + (l - j) * inner as isize) as usize;
                            want += w * input[src];
                        }
                    }
                    assert_eq!(
                        out[idx].to_bits(),
                        want.to_bits(),
                        "inner {inner} idx {idx}"
                    );
                }
            }
        }
    }

    /// The FFT convolution equals the direct sum up to rounding, on every
    /// axis of 1-, 2- and 3-D grids, for short and long kernels.
    #[test]
    fn fft_blur_matches_direct_blur() {
        for (dim, nodes, half) in [(1, 101, 8.0), (2, 33, 3.0), (2, 65, 7.5), (3, 17, 6.0)] {
            let g = Grid::new(nodes, vec![half; dim]);
            let wh = Whitening::new(&Mat::identity(dim, dim)).unwrap();
            let direct = Blur::with_fft_threshold(&g, &wh, usize::MAX);
            let fft = Blur::with_fft_threshold(&g, &wh, 0);
            assert_eq!(fft.taps(), 0);
            let u0: Vec<f64> = (0..g.total)
                .map(|i| ((i * 7919) % 1009) as f64 / 1009.0 + 0.5)
                .collect();
            let (mut a, mut b) = (u0.clone(), u0.clone());
            let mut scratch = vec![0.0; g.total];
            direct.apply(&g, &mut a, &mut scratch);
            fft.apply(&g, &mut b, &mut scratch);
            let max = a.iter().cloned().fold(0.0, f64::max);
            let err = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(
                err <= 1e-13 * max,
                "dim {dim} nodes {nodes}: {err:e} of {max}"
            );
            // Mass is conserved away from the edges; the blur changed u.
            assert!(a.iter().zip(&u0).any(|(x, y)| (x - y).abs() > 1e-3));
        }
    }

    /// The blur of an even table restricted to its support (lines outside
    /// skipped, passes reordered) and folded (half the lines, the others
    /// mirrored) equals the plain blur up to rounding and is exactly even,
    /// for the direct and the FFT kernels, in 1-, 2- and 3-D.
    #[test]
    fn support_and_fold_give_the_plain_blur() {
        for (dim, nodes, half) in [(1, 101, 8.0), (2, 33, 3.0), (2, 65, 7.5), (3, 17, 6.0)] {
            let g = Grid::new(nodes, vec![half; dim]);
            let wh = Whitening::new(&Mat::identity(dim, dim)).unwrap();
            for threshold in [usize::MAX, 0] {
                let blur = Blur::with_fft_threshold(&g, &wh, threshold);
                // Even, and zero outside an off-centre-shaped box: nonzero
                // where |coordinate offset| ≤ r_a on each axis.
                let radius = [nodes / 5, nodes / 3, nodes / 4];
                let c = (nodes / 2) as isize;
                let u0: Vec<f64> = (0..g.total)
                    .map(|i| {
                        let mut r = i;
                        let mut inside = true;
                        let mut key = 0usize;
                        for a in (0..dim).rev() {
                            let j = (r % nodes) as isize;
                            r /= nodes;
                            let off = j - c;
                            inside &= off.unsigned_abs() <= radius[a];
                            key = key * 31 + off.unsigned_abs() * (a + 3) + usize::from(off > 0);
                        }
                        if inside {
                            ((key * 7919) % 1009) as f64 / 1009.0 + 0.1
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let even: Vec<f64> = (0..g.total).map(|i| u0[i] + u0[g.total - 1 - i]).collect();
                let mut scratch = vec![0.0; g.total];
                let mut plain = even.clone();
                blur.apply(&g, &mut plain, &mut scratch);
                let b: Vec<(usize, usize)> = (0..dim)
                    .map(|a| (nodes / 2 - radius[a], nodes / 2 + radius[a]))
                    .collect();
                for fold in [false, true] {
                    let mut fast = even.clone();
                    blur.apply_on(&g, &mut fast, &mut scratch, &Support::Box(b.clone()), fold);
                    let max = plain.iter().cloned().fold(0.0, f64::max);
                    let err = plain
                        .iter()
                        .zip(&fast)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f64::max);
                    assert!(err <= 1e-13 * max, "dim {dim} fold {fold}: {err:e}");
                    if fold {
                        let bad = (0..g.total).find(|&i| fast[i] != fast[g.total - 1 - i]);
                        assert!(
                            bad.is_none(),
                            "dim {dim} threshold {threshold}: not even at {bad:?} of {}",
                            g.total
                        );
                    }
                }
                let mut empty = even.clone();
                blur.apply_on(&g, &mut empty, &mut scratch, &Support::Empty, false);
                assert!(empty.iter().all(|&x| x == 0.0));
            }
        }
    }

    /// The support of a send table covers every node that does not send
    /// and its neighbours along the last axis.
    #[test]
    fn no_send_support_covers_the_no_send_nodes() {
        let g = Grid::new(9, vec![1.0; 2]);
        let mut send = vec![true; g.total];
        assert_eq!(no_send_support(&g, &send), Support::Empty);
        send[3 * 9 + 4] = false;
        send[5 * 9 + 2] = false;
        assert_eq!(
            no_send_support(&g, &send),
            Support::Box(vec![(3, 5), (1, 5)])
        );
    }

    #[test]
    fn fft_lengths_are_smooth_and_large_enough() {
        for n in [2, 7, 96, 97, 200, 385, 1000] {
            let l = fft_len(n);
            assert!(l >= n && l.is_multiple_of(2), "{n} -> {l}");
            let mut r = l;
            for p in [2, 3] {
                while r.is_multiple_of(p) {
                    r /= p;
                }
            }
            assert_eq!(r, 1, "{n} -> {l}");
            assert!(l < 2 * n + 2, "{n} -> {l}");
        }
    }

    /// The stencil's fast interior path and its edge path give the bits
    /// of the general interpolation, in 1, 2 and 3 dimensions, for points
    /// inside, at the edge of and outside the box.
    #[test]
    fn stencil_interpolation_matches_general_interpolation() {
        for dim in 1..=3usize {
            let from = Grid::new(9, vec![2.0; dim]);
            let to = Grid::new(11, vec![2.2; dim]);
            let v: Vec<f64> = (0..to.total).map(|i| ((i * 31) % 17) as f64).collect();
            // A rotation-like map that sends the outer nodes off the box.
            let a: Vec<f64> = (0..dim * dim)
                .map(|k| if k % (dim + 1) == 0 { 1.2 } else { 0.1 })
                .collect();
            let st = Stencil::new(&from, &to, &a);
            let (mut xi, mut y) = (vec![0.0; dim], vec![0.0; dim]);
            let (mut inside, mut edge, mut outside) = (0, 0, 0);
            for idx in 0..from.total {
                from.point(idx, &mut xi);
                voi::linalg::mat_vec(&a, &xi, &mut y);
                let want = to.interp(&v, &y).unwrap_or(-1.0);
                assert_eq!(st.apply(&to, idx, &v, -1.0).to_bits(), want.to_bits());
                match st.base[idx] {
                    OUTSIDE => outside += 1,
                    b if b & EDGE != 0 => edge += 1,
                    _ => inside += 1,
                }
            }
            assert!(
                inside > 0 && edge > 0 && outside > 0,
                "{dim}: {inside} {edge} {outside}"
            );
        }
    }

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
