//! The direct-sum blur of a table that is zero outside a box, on dense
//! arrays over the box as it grows pass by pass.

use super::*;

/// The blur of a table that is zero outside a box, computed on dense
/// arrays over the box as it grows pass by pass (each pass widens its axis
/// to the whole grid), so that only the last pass touches every node. The
/// sums are those of [`blur_axis`] without its zero terms, and an even
/// table is folded by the same rule (the value at flat index i is the one
/// computed at min(i, total − 1 − i), which a centred box preserves), so
/// the result has the same bits.
pub(in crate::grid) struct Boxed<'a> {
    pub(in crate::grid) grid: &'a Grid,
    pub(in crate::grid) kernels: Vec<(usize, &'a [f64])>,
    pub(in crate::grid) even: bool,
    /// How its passes' loops run.
    pub(in crate::grid) par: Par,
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
    pub(in crate::grid) fn centred(grid: &Grid, b: &[(usize, usize)]) -> bool {
        b.iter().all(|&(lo, hi)| lo + hi == grid.nodes - 1)
    }
    /// Blurs `u` (zero outside `b`) in place; `scratch` as long as `u`.
    pub(in crate::grid) fn apply(&self, u: &mut [f64], scratch: &mut [f64], b: &[(usize, usize)]) {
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

    /// [`Boxed::pass_body`], vectorised.
    fn pass(
        &self,
        src: &[f64],
        dst: &mut [f64],
        shape: &[usize],
        axis: usize,
        lo: usize,
        k: &[f64],
    ) {
        struct K<'a, 'g>(
            &'a Boxed<'g>,
            &'a [f64],
            &'a mut [f64],
            &'a [usize],
            usize,
            usize,
            &'a [f64],
        );
        impl Kernel for K<'_, '_> {
            type Output = ();
            #[inline(always)]
            fn run(self) {
                self.0
                    .pass_body(self.1, self.2, self.3, self.4, self.5, self.6)
            }
        }
        vectorized(K(self, src, dst, shape, axis, lo, k))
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
