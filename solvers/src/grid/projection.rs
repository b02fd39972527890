//! The projection of a stage's value onto the cells along the last axis,
//! with the switching surface at the crossings of the decision.

use super::blur::*;
use super::lattice::*;
use super::par::*;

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
    line_crossings(grid.nodes, send, t, 0, &mut locate);
}

/// The crossings of the whole lines `send` (flat index `start` on), into
/// `t` (indexed from `start`).
fn line_crossings(
    nn: usize,
    send: &[bool],
    t: &mut [f64],
    start: usize,
    locate: &mut impl FnMut(usize) -> f64,
) {
    for (l, line) in send.chunks(nn).enumerate() {
        for j in 0..nn - 1 {
            if line[j] != line[j + 1] {
                t[l * nn + j] = locate(start + l * nn + j).clamp(0.0, 1.0);
            }
        }
    }
}

/// [`find_crossings`] with a thread-safe `locate`, the lines split as
/// `par` says (each crossing is found alone, so the same bits): for a costly `locate`, as a policy's off-grid root search is.
pub fn find_crossings_par(
    par: Par,
    grid: &Grid,
    send: &[bool],
    t: &mut [f64],
    locate: impl Fn(usize) -> f64 + Sync,
) {
    let nn = grid.nodes;
    // Lines per work item.
    const LINES: usize = 16;
    for_chunks(par, &mut t[..send.len()], nn * LINES, |c, tc| {
        let start = c * nn * LINES;
        line_crossings(nn, &send[start..start + tc.len()], tc, start, &mut &locate);
    });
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
    par: Par,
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
    for_chunks(par, &mut u[..stop], nn, |l, ul| {
        let r = l * nn..(l + 1) * nn;
        lumped_line(grid, &d[r.clone()], &send[r.clone()], &t[r], ul);
    });
    if even {
        mirror_tail(par, u, stop);
    }
}

/// The lumped projection of one line along the last axis (its nodal D,
/// send flags and crossings) into `ul`, as [`lumped_last_axis`] projects
/// each line.
fn lumped_line(grid: &Grid, line: &[f64], send: &[bool], t: &[f64], ul: &mut [f64]) {
    let nn = grid.nodes;
    ul.iter_mut().for_each(|x| *x = 0.0);
    for j in 0..nn - 1 {
        if send[j] && send[j + 1] {
            continue;
        }
        let (a, b) = lumped_cell(grid, line, j, send[j], send[j + 1], t[j]);
        ul[j] += a;
        ul[j + 1] += b;
    }
}

/// The contributions of the cell [j, j + 1] of a line to the lumped
/// values of its two nodes, with the decisions `s0`, `s1` at its nodes and
/// the crossing `t` (read when they differ).
#[inline]
pub fn lumped_cell(grid: &Grid, line: &[f64], j: usize, s0: bool, s1: bool, t: f64) -> (f64, f64) {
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
    let ((i00, i01, i11), (b0, b1)) = match (s0, s1) {
        (true, true) => return (0.0, 0.0),
        (false, false) => (full, full_bump),
        (false, true) => (moments(0.0, t), bump(0.0, t)),
        (true, false) => (moments(t, 1.0), bump(t, 1.0)),
    };
    let (d0, d1) = (line[j], line[j + 1]);
    let c = cell_curvature(grid, line, j);
    if grid.is_graded() {
        // m_l = ∫ f hat_l dx: the cell's width times the same moments.
        let w = grid.cell_width(grid.dim - 1, j);
        return (
            w * (d0 * i00 + d1 * i01 - c * b0),
            w * (d0 * i01 + d1 * i11 - c * b1),
        );
    }
    (d0 * i00 + d1 * i01 - c * b0, d0 * i01 + d1 * i11 - c * b1)
}

/// The curvature c of the projection's model of D in the cell [j, j + 1]
/// of a line along the last axis, D(s) = lin(s) − c s(1 − s): c = w² D''/2
/// from the graded second derivative at the two nodes, or the mean second
/// difference over 2 on a uniform grid (one node inwards at the ends).
#[inline]
pub fn cell_curvature(grid: &Grid, line: &[f64], j: usize) -> f64 {
    if grid.is_graded() {
        let axis = grid.dim - 1;
        let w = grid.cell_width(axis, j);
        return 0.25
            * w
            * w
            * (grid.line_second(axis, line, j) + grid.line_second(axis, line, j + 1));
    }
    let nn = grid.nodes;
    let second = |j: usize| -> f64 {
        let j = j.clamp(1, nn - 2);
        line[j - 1] - 2.0 * line[j] + line[j + 1]
    };
    0.25 * (second(j) + second(j + 1))
}
