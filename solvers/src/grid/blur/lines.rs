//! Which lines a pass transforms: the support of a table (the no-send
//! box), the lines of a pass inside it, and the mirror image of an even
//! table's second half.

use super::*;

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
pub(in crate::grid) struct Lines {
    outer: (usize, usize),
    pub(super) inner: (usize, usize),
    /// The support box (inclusive node ranges per axis).
    bounds: [(usize, usize); MAX_DIM],
    dim: usize,
    axis: usize,
    nodes: usize,
}

impl Lines {
    pub(in crate::grid) fn of(grid: &Grid, axis: usize, b: &[(usize, usize)]) -> Lines {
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
    pub(in crate::grid) fn full(total: usize, nodes: usize, inner: usize) -> Lines {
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
    pub(in crate::grid) fn has_outer(&self, o: usize) -> bool {
        (self.outer.0..=self.outer.1).contains(&o)
    }
    /// Whether outer index `o` (the axes before the pass axis) lies in the
    /// box.
    pub(in crate::grid) fn outer_in_box(&self, mut o: usize) -> bool {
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
    pub(in crate::grid) fn inner_runs(&self, mut f: impl FnMut(usize, usize)) {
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
pub(in crate::grid) fn mirror_tail(par: Par, u: &mut [f64], start: usize) {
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
