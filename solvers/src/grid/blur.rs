//! The Gaussian blur E V(y + w) as separable 1-D passes: the kernel exact
//! for the piecewise-linear interpolant, direct (blocked, AVX) and FFT
//! convolutions, and the pruning of lines outside the no-send support.

use super::lattice::*;
use super::par::*;
use super::whitening::*;
use rayon::prelude::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use std::sync::Arc;

/// Blur kernel of spacing h (whitened units), for nodal values that are
/// lumped projections u_l = (1/h)∫ f hat_l (see [`crate::grid::lumped_last_axis`]).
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

/// Variance deficits below this are the sampled Gaussian's own rounding
/// (a spacing below about 0.8 σ): [`match_variance`] leaves the kernel.
pub const VARIANCE_TOL: f64 = 1e-12;

/// The three taps at a node (cells `hl` and `hr` wide on its two sides)
/// that raise a point-sample blur row's second moment from `var` to 1
/// without changing its sum or its first moment: α_l = D/(h_l(h_l + h_r)),
/// α_r = D/(h_r(h_l + h_r)) and −α_l − α_r at the node, D = 1 − var;
/// `None` when |D| ≤ [`VARIANCE_TOL`].
pub(super) fn unit_variance(var: f64, hl: f64, hr: f64) -> Option<[f64; 3]> {
    let d = 1.0 - var;
    if d.abs() <= VARIANCE_TOL {
        return None;
    }
    let (l, r) = (d / (hl * (hl + hr)), d / (hr * (hl + hr)));
    Some([l, -(l + r), r])
}

/// A point-sample kernel of spacing h ([`kernel`] with `lumped = false`)
/// with its variance restored to 1 by a second difference at the centre.
///
/// The sampled unit Gaussian's variance is 1 up to exponentially small
/// terms while h is below about σ; on a coarser axis it falls towards 0
/// (at h = 2.5 it is 0.5; at 6σ the kernel is the identity), and the blur
/// drops the noise the axis receives each step. On a singular weight's
/// strip (cells of many σ, along which the proxy's decision does not
/// change) that is the error's variance the mse weight sees and no stage
/// weight does; the matched kernel makes the blur exact for quadratics
/// there (docs/graded.md). The DP applies it on graded grids only. Not applied on other axes: where a decision
/// switches along a coarse axis the three taps would carry values across
/// the switch that the Gaussian does not reach.
pub fn match_variance(k: &mut [f64], h: f64) {
    let c = k.len() / 2;
    let var: f64 = k
        .iter()
        .enumerate()
        .map(|(i, &w)| w * ((i as f64 - c as f64) * h).powi(2))
        .sum();
    if let Some([l, m, r]) = unit_variance(var, h, h) {
        k[c - 1] += l;
        k[c] += m;
        k[c + 1] += r;
    }
}

/// Kernels of at least this many taps are applied by FFT (measured on this
/// machine: below it the blocked direct sum is faster; see the README).
pub const FFT_MIN_TAPS: usize = 64;

/// One axis of the blur: a direct sum for short kernels, an FFT
/// convolution (zero-padded to a linear one) for long ones.
#[derive(Clone)]
pub(super) enum AxisBlur {
    Direct(Vec<f64>),
    Fft(Arc<FftConv>),
    /// A graded axis: dense nodes × nodes matrices (row-major), `value`
    /// for the expectation of a value table, `mass` for the spread of a
    /// mass table (the transpose of the nodal one).
    Dense(Arc<DenseAxis>),
}

/// The blur of one graded axis as dense matrices.
pub(super) struct DenseAxis {
    pub(super) nodes: usize,
    pub(super) value: Vec<f64>,
    pub(super) mass: Vec<f64>,
    /// Per row, the inclusive range of its nonzero entries.
    pub(super) value_range: Vec<(usize, usize)>,
    pub(super) mass_range: Vec<(usize, usize)>,
}

/// Φ(hi) − Φ(lo) for the standard normal, without cancellation in the
/// tails.
fn normal_mass(lo: f64, hi: f64) -> f64 {
    use statrs::function::erf::erfc;
    let q = |x: f64| 0.5 * erfc(x / std::f64::consts::SQRT_2);
    if lo > 0.0 {
        q(lo) - q(hi)
    } else if hi < 0.0 {
        q(-hi) - q(-lo)
    } else {
        1.0 - q(hi) - q(-lo)
    }
}

fn normal_pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// ∫ hat_j(x) φ(x − c) dx for the hat of node j on the nodes `x` (the
/// edge hats halves: f is zero outside the box).
fn hat_gauss(x: &[f64], j: usize, c: f64) -> f64 {
    let mut sum = 0.0;
    // Rising piece [a, b] (0 at a, 1 at b = x_j).
    if j > 0 {
        let (a, b) = (x[j - 1], x[j]);
        let (lo, hi) = (a - c, b - c);
        sum += ((c - a) * normal_mass(lo, hi) - (normal_pdf(hi) - normal_pdf(lo))) / (b - a);
    }
    // Falling piece [a = x_j, b].
    if j + 1 < x.len() {
        let (a, b) = (x[j], x[j + 1]);
        let (lo, hi) = (a - c, b - c);
        sum += ((b - c) * normal_mass(lo, hi) + (normal_pdf(hi) - normal_pdf(lo))) / (b - a);
    }
    sum
}

impl DenseAxis {
    /// The blur matrices of an axis with nodes `x` (grade `alpha`): for
    /// point samples the trapezoid rule in u, each row normalised; for
    /// lumped values m_l = ∫ f hat_l (`lumped`) K M⁻¹, with K_il =
    /// ∫ hat_l φ(· − x_i) and M the mass matrix of the box's hats, exact
    /// for every piecewise-linear f on the box. The mass matrix is the
    /// transpose of the point-sample one.
    pub(super) fn new(x: &[f64], alpha: f64, lumped: bool, matched: bool) -> DenseAxis {
        let n = x.len();
        // Nodal values are point samples of a continuous function: the
        // trapezoid rule in the uniform coordinate u (x = L sinh(αu)/sinh α),
        // weights x'(u_j)Δu, spectrally accurate for smooth integrands as
        // the uniform grid's sampled kernel is.
        let (l, du) = (x[n - 1], 2.0 / (n - 1) as f64);
        let c = (n - 1) / 2;
        // Node j of the axis extended beyond the box, and its weight.
        // Each row normalised over the axis extended beyond the box (as
        // the uniform grid's kernel is normalised before it is cut at the
        // edges), so that a spacing far above the noise's gives the
        // identity.
        let at = |j: i64| -> (f64, f64) {
            let u = (j as f64 - c as f64) / c as f64;
            if alpha == 0.0 {
                let h = x[1] - x[0];
                (u * c as f64 * h, h)
            } else {
                (
                    l * (alpha * u).sinh() / alpha.sinh(),
                    l * alpha * (alpha * u).cosh() / alpha.sinh() * du,
                )
            }
        };
        let norm: Vec<f64> = (0..n)
            .map(|i| {
                (-(n as i64)..2 * n as i64)
                    .map(|j| {
                        let (xj, wj) = at(j);
                        wj * normal_pdf(xj - x[i])
                    })
                    .sum()
            })
            .collect();
        let omega: Vec<f64> = (0..n as i64).map(|j| at(j).1).collect();
        let mut k_full: Vec<f64> = (0..n * n)
            .map(|e| {
                let (i, j) = (e / n, e % n);
                omega[j] * normal_pdf(x[j] - x[i]) / norm[i]
            })
            .collect();
        // A strip axis (`matched`): each interior row's second moment over
        // the extended axis (the box's cut is the zero padding, not a lack
        // of variance) restored to 1 where the cells are coarse (see
        // `match_variance`; a point-sample axis only, as on uniform grids).
        if matched && !lumped {
            for i in 1..n - 1 {
                let var: f64 = (-(n as i64)..2 * n as i64)
                    .map(|j| {
                        let (xj, wj) = at(j);
                        wj * normal_pdf(xj - x[i]) * (xj - x[i]).powi(2)
                    })
                    .sum::<f64>()
                    / norm[i];
                if let Some(t) = unit_variance(var, x[i] - x[i - 1], x[i + 1] - x[i]) {
                    for (d, tap) in t.into_iter().enumerate() {
                        k_full[i * n + i + d - 1] += tap;
                    }
                }
            }
        }
        let mut mass = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                mass[j * n + i] = k_full[i * n + j];
            }
        }
        let value = if !lumped {
            k_full
        } else {
            let k_half: Vec<f64> = (0..n * n).map(|e| hat_gauss(x, e % n, x[e / n])).collect();
            // B = K M⁻¹, row i of B solves M bᵢ = kᵢ (M symmetric
            // tridiagonal): the Thomas algorithm per row.
            let w: Vec<f64> = (0..n - 1).map(|j| x[j + 1] - x[j]).collect();
            let diag: Vec<f64> = (0..n)
                .map(|j| {
                    let l = if j > 0 { w[j - 1] } else { 0.0 };
                    let r = if j + 1 < n { w[j] } else { 0.0 };
                    (l + r) / 3.0
                })
                .collect();
            let off: Vec<f64> = w.iter().map(|&w| w / 6.0).collect();
            let mut out = vec![0.0; n * n];
            let mut cp = vec![0.0; n];
            let mut dp = vec![0.0; n];
            for i in 0..n {
                let r = &k_half[i * n..(i + 1) * n];
                cp[0] = off[0] / diag[0];
                dp[0] = r[0] / diag[0];
                for j in 1..n {
                    let m = diag[j] - off[j - 1] * cp[j - 1];
                    cp[j] = if j + 1 < n { off[j] / m } else { 0.0 };
                    dp[j] = (r[j] - off[j - 1] * dp[j - 1]) / m;
                }
                let o = &mut out[i * n..(i + 1) * n];
                o[n - 1] = dp[n - 1];
                for j in (0..n - 1).rev() {
                    o[j] = dp[j] - cp[j] * o[j + 1];
                }
            }
            out
        };
        // Entries below 1e-16 of their row's largest are dropped (the
        // uniform kernels' reach of 7σ drops 3e-12 of the mass).
        let prune = |m: &mut Vec<f64>, rows: bool| {
            for i in 0..n {
                let at = |j: usize| if rows { i * n + j } else { j * n + i };
                let big = (0..n).map(|j| m[at(j)].abs()).fold(0.0, f64::max);
                for j in 0..n {
                    if m[at(j)].abs() < 1e-16 * big {
                        m[at(j)] = 0.0;
                    }
                }
            }
        };
        let (mut value, mut mass) = (value, mass);
        prune(&mut value, true);
        prune(&mut mass, false);
        let ranges = |m: &[f64]| -> Vec<(usize, usize)> {
            (0..n)
                .map(|i| {
                    let r = &m[i * n..(i + 1) * n];
                    let lo = r.iter().position(|&x| x != 0.0).unwrap_or(0);
                    let hi = r.iter().rposition(|&x| x != 0.0).unwrap_or(0);
                    (lo, hi.max(lo))
                })
                .collect()
        };
        DenseAxis {
            nodes: n,
            value_range: ranges(&value),
            mass_range: ranges(&mass),
            value,
            mass,
        }
    }
}

/// out = the matrix applied along one axis of `input` ([outer][nodes][inner]),
/// each row over its nonzero range only.
pub(super) fn dense_axis(
    par: Par,
    input: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    d: &DenseAxis,
    masses: bool,
) {
    let (m, range) = if masses {
        (&d.mass, &d.mass_range)
    } else {
        (&d.value, &d.value_range)
    };
    let block = nodes * inner;
    let split = par.nodes(out.len());
    if inner == 1 {
        // Contiguous lines, LINES at a time (`dense_lines`).
        let lines = |first: usize, ch: &mut [f64]| {
            let count = ch.len() / nodes;
            dense_lines(
                &input[first * nodes..(first + count) * nodes],
                ch,
                m,
                range,
                nodes,
            );
        };
        if split {
            out.par_chunks_mut(nodes * LINES)
                .enumerate()
                .for_each(|(c, ch)| lines(c * LINES, ch));
        } else {
            for (c, ch) in out.chunks_mut(nodes * LINES).enumerate() {
                lines(c * LINES, ch);
            }
        }
        return;
    }
    // One output row (outer o, node i) is `inner` contiguous values: a sum
    // of axpys of the input rows j of the same outer block (`dense_row`).
    let row = |q: usize, dst: &mut [f64]| {
        let (o, i) = (q / nodes, q % nodes);
        let (lo, hi) = range[i];
        let w = &m[i * nodes + lo..=i * nodes + hi];
        dense_row(dst, input, w, o * block + lo * inner, inner);
    };
    if split {
        out.par_chunks_mut(inner)
            .enumerate()
            .for_each(|(q, dst)| row(q, dst));
    } else {
        for (q, dst) in out.chunks_mut(inner).enumerate() {
            row(q, dst);
        }
    }
}

/// Lines of a dense pass at a time (contiguous lines).
const LINES: usize = 8;

/// Columns of a strided dense pass summed at a time (they stay in the
/// first-level cache across the input rows).
const COLS: usize = 512;

/// The dense pass on up to [`LINES`] contiguous lines `src` into `ch`:
/// the lines transposed (node-major, LINES lanes), so that each output's
/// sum over j, in the order of a single line's, runs in LINES independent
/// lanes instead of one latency-bound chain. With AVX when the CPU has it;
/// separate multiplies and adds in the same order on every path, so the
/// same bits.
fn dense_lines(src: &[f64], ch: &mut [f64], m: &[f64], range: &[(usize, usize)], nodes: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            unsafe { dense_lines_avx(src, ch, m, range, nodes) };
            return;
        }
    }
    dense_lines_body(src, ch, m, range, nodes)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn dense_lines_avx(
    src: &[f64],
    ch: &mut [f64],
    m: &[f64],
    range: &[(usize, usize)],
    nodes: usize,
) {
    dense_lines_body(src, ch, m, range, nodes)
}

#[inline(always)]
fn dense_lines_body(
    src: &[f64],
    ch: &mut [f64],
    m: &[f64],
    range: &[(usize, usize)],
    nodes: usize,
) {
    let count = ch.len() / nodes;
    let mut tr = [0.0; 64 * LINES];
    let mut heap = Vec::new();
    let tr: &mut [f64] = if nodes <= 64 {
        &mut tr[..nodes * LINES]
    } else {
        heap.resize(nodes * LINES, 0.0);
        &mut heap
    };
    for (k, line) in src.chunks(nodes).enumerate() {
        for (j, &v) in line.iter().enumerate() {
            tr[j * LINES + k] = v;
        }
    }
    for i in 0..nodes {
        let (lo, hi) = range[i];
        let row = &m[i * nodes..(i + 1) * nodes];
        let mut acc = [0.0; LINES];
        for j in lo..=hi {
            let (w, t) = (row[j], &tr[j * LINES..(j + 1) * LINES]);
            for k in 0..LINES {
                acc[k] += w * t[k];
            }
        }
        for (k, &a) in acc.iter().enumerate().take(count) {
            ch[k * nodes + i] = a;
        }
    }
}

/// One output row of a strided dense pass: dst = Σ_j w_j · (the input row
/// j, `inner` values from `first + j·inner`), each value summed in the
/// order of j, in blocks of [`COLS`] columns (so the bits do not depend on
/// the blocking). With AVX when the CPU has it (the same bits).
fn dense_row(dst: &mut [f64], input: &[f64], w: &[f64], first: usize, inner: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            unsafe { dense_row_avx(dst, input, w, first, inner) };
            return;
        }
    }
    dense_row_body(dst, input, w, first, inner)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn dense_row_avx(dst: &mut [f64], input: &[f64], w: &[f64], first: usize, inner: usize) {
    dense_row_body(dst, input, w, first, inner)
}

#[inline(always)]
fn dense_row_body(dst: &mut [f64], input: &[f64], w: &[f64], first: usize, inner: usize) {
    for c0 in (0..dst.len()).step_by(COLS) {
        let c1 = (c0 + COLS).min(dst.len());
        let d = &mut dst[c0..c1];
        d.iter_mut().for_each(|x| *x = 0.0);
        for (j, &wj) in w.iter().enumerate() {
            let at = first + j * inner;
            for (x, &v) in d.iter_mut().zip(&input[at + c0..at + c1]) {
                *x += wj * v;
            }
        }
    }
}

/// Linear convolution of a line of `nodes` values with a symmetric kernel
/// by a real FFT of length `len` ≥ nodes + reach (so no wrap-around
/// reaches the kept outputs). The kernel's spectrum is real (the kernel is
/// even) and carries the 1/len of the inverse transform.
pub(super) struct FftConv {
    nodes: usize,
    len: usize,
    spectrum: Vec<f64>,
    fwd: Arc<dyn RealToComplex<f64>>,
    inv: Arc<dyn ComplexToReal<f64>>,
}

/// Smallest 2^a 3^b ≥ n, even (the sizes the FFT is fastest at).
pub(super) fn fft_len(n: usize) -> usize {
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
    pub(super) fn new(nodes: usize, k: &[f64]) -> FftConv {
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
    pub(super) fn apply(
        &self,
        bufs: &mut FftBuffers,
        line: impl Iterator<Item = f64>,
        out: &mut [f64],
    ) {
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
            AxisBlur::Dense(d) => write!(f, "Dense({} nodes)", d.nodes),
        }
    }
}

/// Per-thread FFT work buffers, grown on first use and reused.
#[derive(Default)]
pub(super) struct FftBuffers {
    real: Vec<f64>,
    spec: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl FftBuffers {
    pub(super) fn fit(&mut self, c: &FftConv) -> &mut FftBuffers {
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
                    if grid.is_graded() {
                        return Some(AxisBlur::Dense(Arc::new(DenseAxis::new(
                            &grid.x[i],
                            grid.grade[i],
                            i + 1 == grid.dim,
                            wh.strip[i],
                        ))));
                    }
                    let lumped = i + 1 == grid.dim;
                    let mut k = kernel(grid.h[i], lumped);
                    if wh.strip[i] && !lumped {
                        match_variance(&mut k, grid.h[i]);
                    }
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
                AxisBlur::Dense(d) => d.nodes,
            })
            .sum()
    }
    /// Blurs `u` in place with zero padding (`scratch` has the same length).
    pub fn apply(&self, par: Par, grid: &Grid, u: &mut [f64], scratch: &mut [f64]) {
        self.apply_on(par, grid, u, scratch, &Support::All, false)
    }
    /// [`Blur::apply`] for a `u` that is zero outside `support`: lines of a
    /// pass that lie wholly outside the current support are zero on output
    /// too and are not transformed (the same bits as transforming them).
    /// The passes run in order of decreasing support extent, which leaves
    /// the fewest lines for the first one.
    ///
    /// With `even` (u(−ξ) = u(ξ), so `u[idx] = u[total−1−idx]`) each pass
    /// transforms the lines of one half and mirrors the other, which also
    /// keeps the result exactly even.
    pub fn apply_on(
        &self,
        par: Par,
        grid: &Grid,
        u: &mut [f64],
        scratch: &mut [f64],
        support: &Support,
        even: bool,
    ) {
        if let Support::Box(b) = support {
            // In 1-D and 2-D the line passes follow the box exactly already
            // and the boxed arrays' extra copy does not pay.
            if grid.dim >= 3 && self.try_boxed(par, grid, u, scratch, b, even) {
                return;
            }
        }
        self.apply_lines(par, grid, u, scratch, support, even)
    }
    /// [`Blur::apply_on`] on the boxed arrays when every pass is a direct
    /// sum and the box suits the fold; false (nothing done) otherwise. In
    /// any dimension (production takes it from 3-D on, [`Blur::apply_on`]).
    pub(super) fn try_boxed(
        &self,
        par: Par,
        grid: &Grid,
        u: &mut [f64],
        scratch: &mut [f64],
        b: &[(usize, usize)],
        even: bool,
    ) -> bool {
        let mut order: Vec<usize> = (0..grid.dim).filter(|&a| self.axes[a].is_some()).collect();
        // Stable: equal extents keep the axis order (as in `apply_lines`).
        order.sort_by_key(|&a| std::cmp::Reverse(b[a].1 - b[a].0));
        let kernels: Option<Vec<(usize, &[f64])>> = order
            .iter()
            .map(|&a| match &self.axes[a] {
                Some(AxisBlur::Direct(k)) => Some((a, k.as_slice())),
                _ => None,
            })
            .collect();
        match kernels {
            Some(kernels) if !kernels.is_empty() && (!even || Boxed::centred(grid, b)) => {
                Boxed {
                    grid,
                    kernels,
                    even,
                    par,
                }
                .apply(u, scratch, b);
                true
            }
            _ => false,
        }
    }
    /// [`Blur::apply_on`] pass by pass over the whole grid, transforming the
    /// lines that meet the support (the FFT passes, and the reference the
    /// boxed arrays are tested against).
    pub(super) fn apply_lines(
        &self,
        par: Par,
        grid: &Grid,
        u: &mut [f64],
        scratch: &mut [f64],
        support: &Support,
        even: bool,
    ) {
        self.apply_lines_of(par, grid, u, scratch, support, even, false)
    }
    /// The spread of a mass table (nodal masses, hat shares): on a
    /// uniform grid the blur itself (the kernels are even); on a graded
    /// one the transposes of the nodal matrices.
    pub fn apply_masses(&self, par: Par, grid: &Grid, u: &mut [f64], scratch: &mut [f64]) {
        if grid.is_graded() {
            self.apply_lines_of(par, grid, u, scratch, &Support::All, false, true)
        } else {
            self.apply_on(par, grid, u, scratch, &Support::All, false)
        }
    }
    #[allow(clippy::too_many_arguments)]
    fn apply_lines_of(
        &self,
        par: Par,
        grid: &Grid,
        u: &mut [f64],
        scratch: &mut [f64],
        support: &Support,
        even: bool,
        masses: bool,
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
                AxisBlur::Direct(k) => blur_axis(par, src, dst, grid.nodes, inner, k, &lines, even),
                AxisBlur::Fft(c) => fft_axis(par, src, dst, grid.nodes, inner, c, &lines, even),
                AxisBlur::Dense(d) => dense_axis(par, src, dst, grid.nodes, inner, d, masses),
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
pub fn no_send_support(par: Par, grid: &Grid, send: &[bool]) -> Support {
    let nn = grid.nodes;
    let n = grid.dim;
    type Bounds = [(usize, usize); MAX_DIM];
    const NONE: Bounds = [(usize::MAX, 0); MAX_DIM];
    // The bounds over the lines `lines` (line index `l0` on).
    let over = |l0: usize, lines: &[bool]| -> Bounds {
        let mut b = NONE;
        for (l, line) in lines.chunks(nn).enumerate() {
            let Some(first) = line.iter().position(|&s| !s) else {
                continue;
            };
            let last = line.iter().rposition(|&s| !s).unwrap_or(first);
            let mut r = l0 + l;
            for a in (0..n - 1).rev() {
                let c = r % nn;
                r /= nn;
                b[a] = (b[a].0.min(c), b[a].1.max(c));
            }
            let (lo, hi) = (first.saturating_sub(1), (last + 1).min(nn - 1));
            b[n - 1] = (b[n - 1].0.min(lo), b[n - 1].1.max(hi));
        }
        b
    };
    let join = |mut a: Bounds, b: Bounds| {
        for (x, y) in a.iter_mut().zip(b) {
            *x = (x.0.min(y.0), x.1.max(y.1));
        }
        a
    };
    // Minima and maxima: the same box however the lines are split.
    let b = if par.light(send.len()) {
        const LINES: usize = 64;
        send.par_chunks(nn * LINES)
            .enumerate()
            .map(|(c, lines)| over(c * LINES, lines))
            .reduce(|| NONE, join)
    } else {
        over(0, send)
    };
    if b[0].0 == usize::MAX {
        Support::Empty
    } else {
        Support::Box(b[..n].to_vec())
    }
}

/// The lines of one blur pass to transform: with the array seen as
/// [outer][nodes][inner], those with outer index in `outer` and inner
/// index in `inner` (flat ranges covering the support; the others are
/// zero, as used by the FFT path), and the support box itself, which the
/// direct sums follow exactly (in 3-D and 4-D the flat ranges cover far
/// more than the box).
pub(super) struct Lines {
    outer: (usize, usize),
    inner: (usize, usize),
    /// The support box (inclusive node ranges per axis).
    bounds: [(usize, usize); MAX_DIM],
    dim: usize,
    axis: usize,
    nodes: usize,
}

impl Lines {
    pub(super) fn of(grid: &Grid, axis: usize, b: &[(usize, usize)]) -> Lines {
        let line = grid.nodes * grid.stride[axis];
        let (mut o, mut i) = ((0, 0), (0, 0));
        let mut bounds = [(0, 0); MAX_DIM];
        for (a, &(lo, hi)) in b.iter().enumerate() {
            bounds[a] = (lo, hi);
            if a < axis {
                let s = grid.stride[a] / line;
                o = (o.0 + lo * s, o.1 + hi * s);
            } else if a > axis {
                let s = grid.stride[a];
                i = (i.0 + lo * s, i.1 + hi * s);
            }
        }
        Lines {
            outer: o,
            inner: i,
            bounds,
            dim: grid.dim,
            axis,
            nodes: grid.nodes,
        }
    }

    /// Every line of a pass along the axis of stride `inner`, in a grid of
    /// `total` nodes.
    #[cfg(test)]
    pub(super) fn full(total: usize, nodes: usize, inner: usize) -> Lines {
        let (mut dim, mut t) = (0, 1);
        while t < total {
            t *= nodes;
            dim += 1;
        }
        let (mut axis, mut s) = (dim - 1, 1);
        while s < inner {
            s *= nodes;
            axis -= 1;
        }
        Lines {
            outer: (0, total / (nodes * inner) - 1),
            inner: (0, inner - 1),
            bounds: [(0, nodes - 1); MAX_DIM],
            dim,
            axis,
            nodes,
        }
    }
    pub(super) fn has_outer(&self, o: usize) -> bool {
        (self.outer.0..=self.outer.1).contains(&o)
    }
    /// Whether outer index `o` (the axes before the pass axis) lies in the
    /// box.
    pub(super) fn outer_in_box(&self, mut o: usize) -> bool {
        for a in (0..self.axis).rev() {
            let j = o % self.nodes;
            o /= self.nodes;
            if !(self.bounds[a].0..=self.bounds[a].1).contains(&j) {
                return false;
            }
        }
        true
    }
    /// The runs [start, end) of inner indices (the axes after the pass
    /// axis) inside the box, in increasing order: one per index tuple of
    /// the axes strictly between the pass axis and the last, each a range
    /// along the last axis. Only for a pass along another axis than the
    /// last.
    pub(super) fn inner_runs(&self, mut f: impl FnMut(usize, usize)) {
        let n = self.dim;
        debug_assert!(self.axis + 1 < n);
        let (lo, hi) = self.bounds[n - 1];
        let mid = self.axis + 1..n - 1;
        let mut j = [0usize; MAX_DIM];
        for a in mid.clone() {
            j[a] = self.bounds[a].0;
        }
        loop {
            let mut off = 0;
            for a in mid.clone() {
                off = off * self.nodes + j[a];
            }
            let start = off * self.nodes;
            f(start + lo, start + hi + 1);
            // The odometer over the middle axes, the last of them fastest.
            let mut a = n - 1;
            loop {
                if a == self.axis + 1 {
                    return;
                }
                a -= 1;
                if j[a] < self.bounds[a].1 {
                    j[a] += 1;
                    break;
                }
                j[a] = self.bounds[a].0;
            }
        }
    }
}

/// u[idx] = u[total−1−idx] for idx ≥ start (start ≥ total/2): the second
/// half of an even table from its first.
pub(super) fn mirror_tail(par: Par, u: &mut [f64], start: usize) {
    let total = u.len();
    // A single line (1-D): fold at the centre node.
    let start = start.min(total / 2 + 1);
    let (lo, hi) = u.split_at_mut(start);
    let lo = &*lo;
    let copy = |from: usize, h: &mut [f64]| mirror_part(lo, total, start, from, h);
    if par.light(total) {
        const CHUNK: usize = 8192;
        hi.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, h)| copy(c * CHUNK, h));
    } else {
        copy(0, hi);
    }
}

/// A part `h` of the second half of an even table of `total` values, the
/// part that begins `from` values after `start`, from the first half `lo`
/// (= u[..start]): h[i] = u[total − 1 − (start + from + i)], a reversed
/// copy.
pub(crate) fn mirror_part(lo: &[f64], total: usize, start: usize, from: usize, h: &mut [f64]) {
    let (end, len) = (total - start - from, h.len());
    for (x, &y) in h.iter_mut().zip(lo[end - len..end].iter().rev()) {
        *x = y;
    }
}

/// The first of `count` chunks of an even table that is the mirror image
/// of an earlier one.
pub(crate) fn mirrored_from(count: usize) -> usize {
    (count - 1) / 2 + 1
}

/// The FFT convolution along one axis, line by line: `u` in, `out` out;
/// only the `lines` are transformed, the others set to zero.
#[allow(clippy::too_many_arguments)]
pub(super) fn fft_axis(
    par: Par,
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
        for_chunks(par, &mut out[..stop * line], line, |o, dst| {
            if lines.has_outer(o) {
                with_bufs(&mut |b| c.apply(b, u[o * line..(o + 1) * line].iter().copied(), dst));
            } else {
                dst.iter_mut().for_each(|x| *x = 0.0);
            }
        });
        if even {
            mirror_tail(par, out, stop * line);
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
    // The thread's column buffer is taken out for the block loop and put
    // back after it: the loop runs on rayon, and a worker that waits for
    // its chunks may meanwhile run another blur (a job stolen from a
    // concurrent solve) that needs a buffer of its own. Holding the
    // RefCell's borrow across the loop made that a "RefCell already
    // borrowed" panic.
    let mut cols = COLUMNS.with(|cell| std::mem::take(&mut *cell.borrow_mut()));
    {
        cols.resize(width * nodes, 0.0);
        for o in 0..outer {
            let src = &u[o * line..(o + 1) * line];
            let dst = &mut out[o * line..(o + 1) * line];
            if !lines.has_outer(o) {
                dst.iter_mut().for_each(|x| *x = 0.0);
                continue;
            }
            // One column is a whole transform: split over the pool
            // whenever the grid is (not by the columns' node count).
            let col = |ci: usize, col: &mut [f64]| {
                let i = i0 + ci;
                with_bufs(&mut |b| c.apply(b, (0..nodes).map(|l| src[l * inner + i]), col));
            };
            if par.nodes(u.len()) {
                cols.par_chunks_mut(nodes)
                    .enumerate()
                    .for_each(|(ci, c)| col(ci, c));
            } else {
                cols.chunks_mut(nodes)
                    .enumerate()
                    .for_each(|(ci, c)| col(ci, c));
            }
            let cols = &*cols;
            // Column i of row l from the transforms (0 outside them).
            let at = |l: usize, i: usize| {
                if (i0..=i1).contains(&i) {
                    cols[(i - i0) * nodes + l]
                } else {
                    0.0
                }
            };
            let half = mirrored_from(inner);
            for_chunks(par, dst, inner, |l, row| {
                row[..i0.min(i1 + 1)].iter_mut().for_each(|x| *x = 0.0);
                row[i1 + 1..].iter_mut().for_each(|x| *x = 0.0);
                for (ci, x) in row[i0.min(i1 + 1)..=i1].iter_mut().enumerate() {
                    *x = cols[ci * nodes + l];
                }
                if fold {
                    // Column i ≥ half of row l is column inner−1−i of row
                    // nodes−1−l.
                    for i in half..inner {
                        row[i] = at(nodes - 1 - l, inner - 1 - i);
                    }
                    // The middle column is its own mirror image.
                    if inner % 2 == 1 && l > nodes / 2 {
                        let mid = inner / 2;
                        row[mid] = at(nodes - 1 - l, mid);
                    }
                }
            });
        }
    }
    COLUMNS.with(|cell| *cell.borrow_mut() = cols);
    if even && !fold {
        // Several blocks (a middle axis in 3-D): all computed, the second
        // half overwritten by the mirror of the first, to stay exactly even.
        let total = out.len();
        mirror_tail(par, out, total / 2 + 1);
    }
}

/// Lanes of one accumulator block of the blur: 16 doubles are four AVX
/// registers (eight SSE2 ones), enough independent sums to hide the add
/// latency, few enough to stay in registers.
pub(super) const LANES: usize = 16;

/// out = in convolved with k along one axis (zero padding). The array is
/// [outer][nodes][inner] with inner = stride of the axis.
///
/// Output-major with a block of [`LANES`] accumulators held in registers
/// across the taps: one load and one multiply-add per tap and output, no
/// stores in the tap loop. The arithmetic (each output summed over its
/// taps in tap order, separate multiply and add) is the same on every
/// path, so the AVX path chosen at run time gives the same bits as the
/// portable one.
#[allow(clippy::too_many_arguments)]
pub(super) fn blur_axis(
    par: Par,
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
            unsafe { blur_axis_avx(par, input, part, nodes, inner, k, lines) };
            if even {
                mirror_tail(par, out, stop);
            }
            return;
        }
    }
    blur_axis_body(par, input, part, nodes, inner, k, lines);
    if even {
        mirror_tail(par, out, stop);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub(super) unsafe fn blur_axis_avx(
    par: Par,
    input: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    k: &[f64],
    lines: &Lines,
) {
    blur_axis_body(par, input, out, nodes, inner, k, lines)
}

#[inline(always)]
pub(super) fn blur_axis_body(
    par: Par,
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
            if !lines.outer_in_box(o) {
                dst.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            pad.resize(blocks * LANES + 2 * reach, 0.0);
            pad[reach..reach + nodes].copy_from_slice(&input[o * line..(o + 1) * line]);
            tap_line(pad, k, dst);
        };
        if par.nodes(out.len()) {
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
        // Output row r = (outer o, index j), summed over the source rows,
        // at the runs of the row inside the support box (zero between).
        for_chunks(par, out, inner, |r, row| {
            let (o, j) = (r / nodes, r % nodes);
            if !lines.outer_in_box(o) {
                row.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            let src = &input[o * line..(o + 1) * line];
            // Taps l − j + reach for the source rows l in [lo, hi].
            let lo = j.saturating_sub(reach);
            let hi = (j + reach).min(nodes - 1);
            let mut done = 0;
            lines.inner_runs(|first, end| {
                row[done..first].iter_mut().for_each(|x| *x = 0.0);
                done = end;
                tap_rows(src, inner, 0, lo..=hi, (k, reach, j), row, first..end);
            });
            row[done..].iter_mut().for_each(|x| *x = 0.0);
        });
    }
}

/// dst[j] = Σ_t k[t] · pad[j + t] over the taps in order, for a line
/// copied into a zero-padded buffer (its value at pad[reach + j], at least
/// a block of [`LANES`] beyond the line's end): the contiguous passes' tap
/// loop, in blocks of accumulators held in registers.
#[inline(always)]
fn tap_line(pad: &[f64], k: &[f64], dst: &mut [f64]) {
    let nodes = dst.len();
    for j0 in (0..nodes).step_by(LANES) {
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
}

/// row[i] = Σ_l k[l + reach − j] · src[(l − base)·inner + i] for i in
/// `cols`, over the source rows l of `rows` in increasing order: the
/// strided passes' tap loop, in blocks of [`LANES`] accumulators held in
/// registers (the same sums on every path, so the same bits).
#[inline(always)]
fn tap_rows(
    src: &[f64],
    inner: usize,
    base: usize,
    rows: std::ops::RangeInclusive<usize>,
    (k, reach, j): (&[f64], usize, usize),
    row: &mut [f64],
    cols: std::ops::Range<usize>,
) {
    let end = cols.end;
    let mut i0 = cols.start;
    while i0 < end {
        let width = LANES.min(end - i0);
        let mut acc = [0.0; LANES];
        for l in rows.clone() {
            let w = k[l + reach - j];
            let s = (l - base) * inner + i0;
            let seg = &src[s..s + width];
            if width == LANES {
                for q in 0..LANES {
                    acc[q] += w * seg[q];
                }
            } else {
                for q in 0..width {
                    acc[q] += w * seg[q];
                }
            }
        }
        row[i0..i0 + width].copy_from_slice(&acc[..width]);
        i0 += width;
    }
}

/// The blur of a table that is zero outside a box, computed on dense
/// arrays over the box as it grows pass by pass (each pass widens its axis
/// to the whole grid), so that only the last pass touches every node. The
/// sums are those of [`blur_axis`] without its zero terms, and an even
/// table is folded by the same rule (the value at flat index i is the one
/// computed at min(i, total − 1 − i), which a centred box preserves), so
/// the result has the same bits.
pub(super) struct Boxed<'a> {
    pub(super) grid: &'a Grid,
    pub(super) kernels: Vec<(usize, &'a [f64])>,
    pub(super) even: bool,
    /// How its passes' loops run.
    pub(super) par: Par,
}

/// Extents of a box.
fn extents(b: &[(usize, usize)]) -> [usize; MAX_DIM] {
    let mut e = [1; MAX_DIM];
    for (a, &(lo, hi)) in b.iter().enumerate() {
        e[a] = hi + 1 - lo;
    }
    e
}

/// Calls `f(grid_start, dense_start, len)` for every run of the box along
/// the last axis, in increasing order.
fn box_runs(grid: &Grid, b: &[(usize, usize)], mut f: impl FnMut(usize, usize, usize)) {
    let n = grid.dim;
    let (lo, hi) = b[n - 1];
    let len = hi + 1 - lo;
    let mut j = [0usize; MAX_DIM];
    for a in 0..n - 1 {
        j[a] = b[a].0;
    }
    let mut dense = 0;
    loop {
        let start: usize = (0..n - 1).map(|a| j[a] * grid.stride[a]).sum::<usize>() + lo;
        f(start, dense, len);
        dense += len;
        let mut a = n - 1;
        loop {
            if a == 0 {
                return;
            }
            a -= 1;
            if j[a] < b[a].1 {
                j[a] += 1;
                break;
            }
            j[a] = b[a].0;
        }
    }
}

impl Boxed<'_> {
    /// Whether the box is centred (needed to fold an even table on it).
    pub(super) fn centred(grid: &Grid, b: &[(usize, usize)]) -> bool {
        b.iter().all(|&(lo, hi)| lo + hi == grid.nodes - 1)
    }
    /// Blurs `u` (zero outside `b`) in place; `scratch` as long as `u`.
    pub(super) fn apply(&self, u: &mut [f64], scratch: &mut [f64], b: &[(usize, usize)]) {
        let grid = self.grid;
        let n = grid.dim;
        let mut bounds = b.to_vec();
        let mut last = bounds.clone();
        for &(axis, _) in &self.kernels {
            last[axis] = (0, grid.nodes - 1);
        }
        let full = last.iter().all(|&(lo, hi)| lo == 0 && hi == grid.nodes - 1);
        // The last pass writes into `u` when its box is the whole grid,
        // else into `scratch` (scattered into `u` after). Passes alternate
        // between the two, so the first reads from `u` compacted in place
        // or from a copy in `scratch`.
        let passes = self.kernels.len();
        let last_into_u = full;
        // Pass p writes into u iff (passes − p) is odd ⇔ starting buffer.
        let start_in_u = passes.is_multiple_of(2) == last_into_u;
        {
            let sz: usize = extents(&bounds)[..n].iter().product();
            if start_in_u {
                box_runs(grid, &bounds, |g, d, len| u.copy_within(g..g + len, d));
            } else {
                box_runs(grid, &bounds, |g, d, len| {
                    scratch[d..d + len].copy_from_slice(&u[g..g + len])
                });
            }
            debug_assert!(sz <= u.len());
        }
        let mut in_u = start_in_u;
        for &(axis, k) in &self.kernels {
            let shape = extents(&bounds);
            let lo = bounds[axis].0;
            let (src, dst): (&[f64], &mut [f64]) = if in_u {
                (&*u, &mut *scratch)
            } else {
                (&*scratch, &mut *u)
            };
            self.pass(src, dst, &shape[..n], axis, lo, k);
            bounds[axis] = (0, grid.nodes - 1);
            in_u = !in_u;
        }
        if !full {
            // The result is dense over `bounds` in scratch.
            debug_assert!(!in_u);
            u.iter_mut().for_each(|x| *x = 0.0);
            box_runs(grid, &bounds, |g, d, len| {
                u[g..g + len].copy_from_slice(&scratch[d..d + len])
            });
        } else {
            debug_assert!(in_u);
        }
    }

    fn pass(
        &self,
        src: &[f64],
        dst: &mut [f64],
        shape: &[usize],
        axis: usize,
        lo: usize,
        k: &[f64],
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU supports AVX (checked just above).
                unsafe { self.pass_avx(src, dst, shape, axis, lo, k) };
                return;
            }
        }
        self.pass_body(src, dst, shape, axis, lo, k)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn pass_avx(
        &self,
        src: &[f64],
        dst: &mut [f64],
        shape: &[usize],
        axis: usize,
        lo: usize,
        k: &[f64],
    ) {
        self.pass_body(src, dst, shape, axis, lo, k)
    }

    /// One pass along `axis` from the dense box array `src` (extents
    /// `shape`, starting at node `lo` on the axis) into `dst`, dense over
    /// the same box widened to the whole axis.
    #[inline(always)]
    fn pass_body(
        &self,
        src: &[f64],
        dst: &mut [f64],
        shape: &[usize],
        axis: usize,
        lo: usize,
        k: &[f64],
    ) {
        let nodes = self.grid.nodes;
        let reach = k.len() / 2;
        let n_in = shape[axis];
        let outer: usize = shape[..axis].iter().product();
        let inner: usize = shape[axis + 1..].iter().product();
        let total = outer * nodes * inner;
        let out = &mut dst[..total];
        let stop = if self.even { total / 2 + 1 } else { total };
        if inner == 1 {
            let lines = stop.div_ceil(nodes);
            let blocks = nodes.div_ceil(LANES);
            let one_line = |o: usize, line: &mut [f64], pad: &mut Vec<f64>| {
                pad.clear();
                pad.resize(blocks * LANES + 2 * reach, 0.0);
                pad[reach + lo..reach + lo + n_in].copy_from_slice(&src[o * n_in..(o + 1) * n_in]);
                tap_line(pad, k, line);
            };
            let part = &mut out[..lines * nodes];
            if self.par.nodes(part.len()) {
                part.par_chunks_mut(nodes)
                    .enumerate()
                    .for_each_init(Vec::new, |pad, (o, line)| one_line(o, line, pad));
            } else {
                let mut pad = Vec::new();
                for (o, line) in part.chunks_mut(nodes).enumerate() {
                    one_line(o, line, &mut pad);
                }
            }
        } else {
            let rows = stop.div_ceil(inner);
            // Several rows a chunk when the rows are short.
            let per = (PAR_CHUNK / inner).max(1);
            for_chunks(
                self.par,
                &mut out[..rows * inner],
                per * inner,
                |c, chunk| {
                    for (q, row) in chunk.chunks_mut(inner).enumerate() {
                        let r = c * per + q;
                        let (o, j) = (r / nodes, r % nodes);
                        let block = &src[o * n_in * inner..(o + 1) * n_in * inner];
                        // Source rows l (grid index) within the box and the taps.
                        let l0 = j.saturating_sub(reach).max(lo);
                        let l1 = (j + reach).min(nodes - 1).min(lo + n_in - 1);
                        tap_rows(block, inner, lo, l0..=l1, (k, reach, j), row, 0..inner);
                    }
                },
            );
        }
        if self.even {
            mirror_tail(self.par, out, stop);
        }
    }
}
