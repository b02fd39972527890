//! The blur of a long kernel (at least [`FFT_MIN_TAPS`] taps) by a real
//! FFT convolution, zero-padded to a linear one.

use super::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

/// Linear convolution of a line of `nodes` values with a symmetric kernel
/// by a real FFT of length `len` ≥ nodes + reach (so no wrap-around
/// reaches the kept outputs). The kernel's spectrum is real (the kernel is
/// even) and carries the 1/len of the inverse transform.
pub(in crate::grid) struct FftConv {
    nodes: usize,
    len: usize,
    spectrum: Vec<f64>,
    fwd: Arc<dyn RealToComplex<f64>>,
    inv: Arc<dyn ComplexToReal<f64>>,
}

/// Smallest 2^a 3^b ≥ n, even (the sizes the FFT is fastest at).
pub(in crate::grid) fn fft_len(n: usize) -> usize {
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
    pub(in crate::grid) fn new(nodes: usize, k: &[f64]) -> FftConv {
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
    pub(in crate::grid) fn apply(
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

/// Per-thread FFT work buffers, grown on first use and reused.
#[derive(Default)]
pub(in crate::grid) struct FftBuffers {
    real: Vec<f64>,
    spec: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl FftBuffers {
    pub(in crate::grid) fn fit(&mut self, c: &FftConv) -> &mut FftBuffers {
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

/// The FFT convolution along one axis, line by line: `u` in, `out` out;
/// only the `lines` are transformed, the others set to zero.
#[allow(clippy::too_many_arguments)]
pub(in crate::grid) fn fft_axis(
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
