//! The Gaussian blur E V(y + w) as separable 1-D passes: the kernel exact
//! for the piecewise-linear interpolant ([`kernel`]) and the operator
//! ([`Blur`]), which applies one engine per noisy axis, each in its file:
//!
//! - `taps`: direct sums of a short kernel on a uniform axis, in blocks of
//!   accumulators held in registers;
//! - `fft`: the convolution of a long kernel by a real FFT;
//! - `dense`: a graded axis's dense matrices;
//! - `boxed`: the direct sums of every axis on arrays over the support box
//!   as it grows (3-D and 4-D, a table zero outside a box);
//! - `lines`: which lines a pass transforms (the support of a table, the
//!   mirror of an even one).
//!
//! The vectorised loops run through one portable SIMD layer, `simd`.

use super::lattice::*;
use super::par::*;
use super::whitening::*;
use rayon::prelude::*;
use std::sync::Arc;

mod boxed;
mod dense;
mod fft;
mod lines;
mod simd;
mod taps;

pub(in crate::grid) use boxed::*;
pub(in crate::grid) use dense::*;
pub(in crate::grid) use fft::*;
pub use lines::*;
use simd::{vectorized, Kernel};
pub(in crate::grid) use taps::*;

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
pub(in crate::grid) fn unit_variance(var: f64, hl: f64, hr: f64) -> Option<[f64; 3]> {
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
pub(in crate::grid) enum AxisBlur {
    Direct(Vec<f64>),
    Fft(Arc<FftConv>),
    /// A graded axis: dense nodes × nodes matrices (row-major), `value`
    /// for the expectation of a value table, `mass` for the spread of a
    /// mass table (the transpose of the nodal one).
    Dense(Arc<DenseAxis>),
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
    pub(in crate::grid) fn try_boxed(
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
    pub(in crate::grid) fn apply_lines(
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
