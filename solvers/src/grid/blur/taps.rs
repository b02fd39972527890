//! The direct sums of a short kernel along a uniform axis (zero
//! padding), output-major in blocks of accumulators held in registers.

use super::*;

/// Lanes of one accumulator block of the blur: 16 doubles are four 256-bit
/// registers (eight SSE2 ones), enough independent sums to hide the add
/// latency, few enough to stay in registers.
pub(in crate::grid) const LANES: usize = 16;

/// out = in convolved with k along one axis (zero padding). The array is
/// [outer][nodes][inner] with inner = stride of the axis.
///
/// Output-major with a block of [`LANES`] accumulators held in registers
/// across the taps: one load and one multiply-add per tap and output, no
/// stores in the tap loop. The arithmetic (each output summed over its
/// taps in tap order, separate multiply and add) is the same on every
/// path, so the vectorised build chosen at run time ([`vectorized`]) gives
/// the same bits as the baseline one.
#[allow(clippy::too_many_arguments)]
pub(in crate::grid) fn blur_axis(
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
    struct K<'a>(
        Par,
        &'a [f64],
        &'a mut [f64],
        usize,
        usize,
        &'a [f64],
        &'a Lines,
    );
    impl Kernel for K<'_> {
        type Output = ();
        #[inline(always)]
        fn run(self) {
            blur_axis_body(self.0, self.1, self.2, self.3, self.4, self.5, self.6)
        }
    }
    vectorized(K(par, input, part, nodes, inner, k, lines));
    if even {
        mirror_tail(par, out, stop);
    }
}

/// The passes of [`blur_axis`]: inlined into its vectorised build, as are
/// their loops (`tap_line`, `tap_rows`) on the sequential path; on the
/// parallel one each closure run by the pool is a function of its own, in
/// the baseline build.
#[inline(always)]
fn blur_axis_body(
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
pub(super) fn tap_line(pad: &[f64], k: &[f64], dst: &mut [f64]) {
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
pub(super) fn tap_rows(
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
