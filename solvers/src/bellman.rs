//! The Bellman recursion on the grid (MODEL.md §5, §7): the one operator T
//! that backward induction ([`crate::dp::solve`]) and relative value
//! iteration ([`crate::stationary`]) apply, and the operator T_σ of a
//! fixed policy σ that the exact evaluation ([`crate::dp::evaluate_prepared`])
//! applies. Both are written as two halves, and the second is shared.
//!
//! A stage's value at the nodes is V = σ + (1 − δ)·D, σ the value of
//! sending and D = (value if not sent) − σ, with δ the decision.
//!
//! - **The decision half** computes D at the nodes from the next stage's
//!   expected value G_{k+1}: [`differences`] for T (whose decision is the
//!   greedy δ = [D > 0]), [`policy_differences`] for T_σ (three functionals
//!   at once — cost, sends, mse — with σ's decisions given).
//! - **The expectation half** ([`expectation`]) is the expectation one step
//!   earlier,
//!
//!   ```text
//!   G(y) = E V(y + w) = σ + blur[ lumped (1 − δ)·D ](y)
//!   ```
//!
//!   where the lumped projection integrates (1 − δ)·D over each cell along
//!   the last axis with the switching surface at the crossings t (so the
//!   jump of V there is integrated to second order), and the blur is the
//!   separable Gaussian of the whitened noise. Under acknowledged loss p a
//!   failed send keeps the error, which adds a smooth part projected over
//!   whole cells ([`Lossy`]; docs/channel.md). The caller adds σ (it knows
//!   the far value and, for the optimum, a lower bound on G).
//!
//! [`bellman`] is T whole (both halves, the boundary check and the
//! crossings of the greedy decision).

use crate::error::{Result, SolverError};
use crate::grid::{
    fill_nodes, fill_nodes_many, for_chunks, lumped_last_axis, mirror_part, mirrored_from,
    no_send_support, Grid, Par, StageGrid, Stencil, Support,
};
use crate::pool::{Buffer, Workspace};
use voi::linalg::quad_form;

/// What one step from stage k + 1 back to stage k reads: the grid of stage
/// k, the grid of stage k + 1 and the stencil of ξ ↦ Ãξ between them.
pub(crate) struct Step<'a> {
    pub sg: &'a StageGrid,
    pub to: &'a Grid,
    pub st: &'a Stencil,
    /// The stage weight is singular: the no-send set is an unbounded strip
    /// and the boundary of the box need not send (the grid's value is that
    /// of sending outside the box; docs/singular.md).
    pub singular: bool,
    /// How the step's loops over nodes run.
    pub par: Par,
}

/// The next stage's expected value: G_{k+1} at the nodes of its grid, and
/// its value outside the box.
#[derive(Clone, Copy)]
pub(crate) struct Next<'a> {
    pub g: &'a [f64],
    pub far: f64,
}

/// The loss part of one expectation step (acknowledged loss p > 0): with
/// q = Q_k, V − σ − ξ'P_kξ − pφ = (1 − p)(1 − δ)·D + e, where
/// e = p (G_{k+1}(Ãξ) − far) = p (D − ξ'Q_kξ + vmax − far) at the nodes.
pub(crate) struct Lossy<'a> {
    pub p: f64,
    pub q: &'a [f64],
    pub vmax: f64,
    pub far: f64,
}

/// The work arrays of the expectation step, allocated once per pass.
pub(crate) struct Scratch {
    /// The crossings of the decision along the last axis (the caller
    /// fills them, e.g. by `grid::find_crossings`).
    pub t: Buffer,
    blur: Buffer,
    /// Under loss: e, its projection, and an all-false send table (e is
    /// projected over whole cells).
    e: Buffer,
    e_lumped: Buffer,
    none: Vec<bool>,
}

impl Scratch {
    pub(crate) fn new(ws: &Workspace, total: usize, lossy: bool) -> Scratch {
        let extra = if lossy { total } else { 0 };
        Scratch {
            t: ws.zeros(total),
            blur: ws.zeros(total),
            e: ws.zeros(extra),
            e_lumped: ws.zeros(extra),
            none: vec![false; extra],
        }
    }
}

/// The working arrays of one pass of T or T_σ: D at the nodes, the
/// decisions, and the expectation step's arrays.
pub(crate) struct Work {
    pub d: Buffer,
    pub send: Vec<bool>,
    /// The crossings (`s.t`) and the arrays of the expectation step.
    pub s: Scratch,
}

impl Work {
    pub(crate) fn new(ws: &Workspace, total: usize, lossy: bool) -> Work {
        Work {
            d: ws.zeros(total),
            send: vec![false; total],
            s: Scratch::new(ws, total, lossy),
        }
    }
}

/// T: one step of the Bellman operator, from G_{k+1} (`next`) back to
/// E V_k(· + w) − σ in `out` (the caller adds σ, see [`add_and_floor`]).
///
/// D_k = ξ'mξ + G_{k+1}(Ãξ) − V_max at the nodes (m = M̃_k, or Q_k under
/// loss) and the greedy decisions δ = [D_k > 0] are left in `w.d` and
/// `w.send`. `floor` is a lower bound on the interpolated G_{k+1} (−∞ if
/// none is known, as under loss). Without loss V_k is even: half its lines
/// are projected and blurred, the others mirrored, and only the lines
/// where some node does not send are transformed.
#[allow(clippy::too_many_arguments)]
pub(crate) fn bellman(
    step: &Step,
    k: usize,
    m: &[f64],
    next: Next,
    vmax: f64,
    floor: f64,
    lossy: Option<Lossy>,
    w: &mut Work,
    out: &mut [f64],
) -> Result<()> {
    differences(step, m, next, vmax, floor, w);
    let sg = step.sg;
    if !step.singular {
        check_boundary(sg, &w.send, k)?;
    }
    // V = V_max + min(D, 0): the switch is where the interpolated D is 0.
    // V_k is even (D_k is mirrored exactly): half the lines are projected
    // and blurred, the others mirrored (and need no crossings).
    let even = lossy.is_none();
    let (total, nn) = (sg.grid.total, sg.grid.nodes);
    let scan = if even {
        mirrored_from(total / nn) * nn
    } else {
        total
    };
    let d = &w.d;
    let locate = |i: usize| d[i] / (d[i] - d[i + 1]);
    if step.par.light(scan) {
        crate::grid::find_crossings_par(step.par, &sg.grid, &w.send[..scan], &mut w.s.t, locate);
    } else {
        crate::grid::find_crossings(&sg.grid, &w.send[..scan], &mut w.s.t, locate);
    }
    let support = if even {
        no_send_support(step.par, &sg.grid, &w.send)
    } else {
        Support::All
    };
    expectation(
        step.par,
        sg,
        &w.d,
        &w.send,
        even,
        lossy,
        &support,
        &mut w.s,
        out,
        |_| {},
    );
    Ok(())
}

/// The decision half of T: D_k = ξ'mξ + G_{k+1}(Ãξ) − V_max at every node
/// of stage k, and the send flags D_k > 0, into `w.d` and `w.send`.
///
/// D_k is even (MODEL.md §8) and the grid is symmetric about its centre
/// node (flat index total/2), so the node −ξ is the node total−1−idx: the
/// first half is computed, the second mirrored. This also makes the
/// computed V_k exactly even.
pub(crate) fn differences(step: &Step, m: &[f64], next: Next, vmax: f64, floor: f64, w: &mut Work) {
    let (sg, to, st) = (step.sg, step.to, step.st);
    let total = w.d.len();
    let nn = sg.grid.nodes;
    // The lines along the last axis up to and including the middle one;
    // the others are their mirror images.
    let lines = total / nn;
    let done = lines.div_ceil(2) * nn;
    // D ≥ ξ'mξ + floor − V_max, so wherever that bound is positive the
    // node sends whatever G_{k+1}(Ãξ) is. The value of D matters only
    // within two nodes (along the last axis) of a node that may not send
    // (the lumped projection reads D there and its second differences);
    // elsewhere the bound stands in for it and the interpolation is
    // skipped: the same decisions and the same tables, bit for bit.
    let cut = vmax - floor;
    let (g_next, far_next) = (next.g, next.far);
    // The coordinates along the last axis (the same on every line).
    let last = sg.grid.axis(sg.grid.dim - 1);
    for_chunks(step.par, &mut w.d[..done], nn, |l, row| {
        let base = l * nn;
        if !cut.is_finite() {
            for (j, x) in row.iter_mut().enumerate() {
                let idx = base + j;
                *x = quad_form(m, sg.point(idx)) + st.apply(to, idx, g_next, far_next) - vmax;
            }
            return;
        }
        line_quad_forms(m, sg.point(base), &last, row);
        // Interpolated: from two nodes before the first node of the line
        // that may not send to two after the last (all of them between,
        // too); the others surely send.
        let (first, last) = match row.iter().position(|&q| q <= cut) {
            None => (nn, 0),
            Some(f) => (
                f.saturating_sub(2),
                (row.iter().rposition(|&q| q <= cut).unwrap_or(f) + 2).min(nn - 1),
            ),
        };
        for (j, x) in row.iter_mut().enumerate() {
            if (first..=last).contains(&j) {
                *x = *x + st.apply(to, base + j, g_next, far_next) - vmax;
            } else {
                *x -= cut;
            }
        }
    });
    // Mirror from the centre node on (overwriting the computed right half
    // of the middle line), so that D is exactly even.
    mirror_and_flag(step.par, &mut w.d, &mut w.send);
}

/// ξ'mξ at the nodes of one line along the last axis: `first` is the
/// line's first node (its other coordinates are the line's), `last` the
/// coordinates along the last axis. The arithmetic of
/// [`quad_form`] in its order (r_i = Σ_j m_ij ξ_j, then Σ_i ξ_i r_i), with
/// the part of each r_i that is constant along the line summed once: the
/// same bits, without reading every node's coordinates.
fn line_quad_forms(m: &[f64], first: &[f64], last: &[f64], out: &mut [f64]) {
    voi::fixed_dim!(
        first.len(), N => line_quad_forms_n::<N>(m, first, last, out),
        _ => {
            let mut x = first.to_vec();
            for (o, &xl) in out.iter_mut().zip(last) {
                *x.last_mut().expect("dimension ≥ 1") = xl;
                *o = quad_form(m, &x);
            }
        },
    )
}

#[inline(always)]
fn line_quad_forms_n<const N: usize>(m: &[f64], first: &[f64], last: &[f64], out: &mut [f64]) {
    let m = &m[..N * N];
    let mut x = [0.0; N];
    x.copy_from_slice(&first[..N]);
    // p_i = Σ_{j < N−1} m_ij ξ_j, summed from 0.0 as quad_form does.
    let mut p = [0.0; N];
    let mut c = [0.0; N];
    for i in 0..N {
        let mut r = 0.0;
        for j in 0..N - 1 {
            r += m[i * N + j] * x[j];
        }
        p[i] = r;
        c[i] = m[i * N + N - 1];
    }
    for (o, &xl) in out.iter_mut().zip(last) {
        x[N - 1] = xl;
        let mut s = 0.0;
        for i in 0..N {
            s += x[i] * (p[i] + c[i] * xl);
        }
        *o = s;
    }
}

/// The second half of the even table `d` mirrored from its first (from
/// the centre node on) and the send flags `d > 0` of every node: one
/// parallel pass on large grids.
fn mirror_and_flag(par: Par, d: &mut [f64], send: &mut [bool]) {
    let total = d.len();
    let half = total / 2 + 1;
    let (lo, hi) = d.split_at_mut(half);
    let (send_lo, send_hi) = send.split_at_mut(half);
    let lo = &*lo;
    let flag = |s: &mut [bool], v: &[f64]| {
        for (sd, &dv) in s.iter_mut().zip(v) {
            *sd = dv > 0.0;
        }
    };
    let mirror = |from: usize, h: &mut [f64], s: &mut [bool]| {
        mirror_part(lo, total, half, from, h);
        flag(s, h);
    };
    if par.light(total) {
        use rayon::prelude::*;
        const CHUNK: usize = 8192;
        rayon::join(
            || {
                send_lo
                    .par_chunks_mut(CHUNK)
                    .zip(lo.par_chunks(CHUNK))
                    .for_each(|(s, v)| flag(s, v))
            },
            || {
                hi.par_chunks_mut(CHUNK)
                    .zip(send_hi.par_chunks_mut(CHUNK))
                    .enumerate()
                    .for_each(|(c, (h, s))| mirror(c * CHUNK, h, s))
            },
        );
    } else {
        flag(send_lo, lo);
        mirror(0, hi, send_hi);
    }
}

/// The decision half of T_σ for its three functionals (cost, sends, mse):
/// D_f = (stage part of f) + G_{f,k+1}(Ãξ) − σ_f at every node, with the
/// stage parts ξ'q_cξ, 0 and ξ'q_eξ. The decisions are the policy's.
///
/// With `need`, only the nodes it marks are computed (the others are set
/// to 0): the lumped projection reads D at the nodes that do not send and
/// within two nodes of one along the last axis ([`needed_nodes`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn policy_differences(
    step: &Step,
    [qc, qe]: [&[f64]; 2],
    next: [&[f64]; 3],
    far: [f64; 3],
    sv: [f64; 3],
    need: Option<&[bool]>,
    [d0, d1, d2]: [&mut [f64]; 3],
) {
    let (sg, to, st) = (step.sg, step.to, step.st);
    fill_nodes_many(step.par, [d0, d1, d2], |idx| {
        if need.is_some_and(|n| !n[idx]) {
            return [0.0; 3];
        }
        let xi = sg.point(idx);
        let [a0, a1, a2] = st.apply_many(to, idx, next, far);
        [
            quad_form(qc, xi) + a0 - sv[0],
            a1 - sv[1],
            quad_form(qe, xi) + a2 - sv[2],
        ]
    });
}

/// The expectation half of T and T_σ: blur[lumped (1 − δ)·D (+ the loss
/// part)] into `out`, the expectation of the stage's value less σ. `d`,
/// `send` and the crossings `s.t` describe the decision; `fix` is applied
/// to the lumped projection before the loss part and the blur (the
/// evaluation's sub-lines; T passes nothing); `support` bounds where the
/// lumped values can be non-zero (lines outside are not transformed);
/// `even` projects and blurs half the lines of an even table and mirrors
/// the rest.
#[allow(clippy::too_many_arguments)]
pub(crate) fn expectation(
    par: Par,
    sg: &StageGrid,
    d: &[f64],
    send: &[bool],
    even: bool,
    lossy: Option<Lossy>,
    support: &Support,
    s: &mut Scratch,
    out: &mut [f64],
    fix: impl FnOnce(&mut [f64]),
) {
    lumped_last_axis(par, &sg.grid, d, send, &s.t, out, even);
    fix(out);
    if let Some(l) = lossy {
        fill_nodes(par, &mut s.e, |idx| {
            l.p * (d[idx] - quad_form(l.q, sg.point(idx)) + l.vmax - l.far)
        });
        lumped_last_axis(par, &sg.grid, &s.e, &s.none, &s.t, &mut s.e_lumped, false);
        let keep = 1.0 - l.p;
        for (x, &e) in out.iter_mut().zip(s.e_lumped.iter()) {
            *x = keep * *x + e;
        }
    }
    sg.blur
        .apply_on(par, &sg.grid, out, &mut s.blur, support, even);
}

/// Adds σ (`offset`) to an expectation and returns a lower bound on the
/// curvature-corrected interpolation of the result (with `far` outside the
/// box): lin − ½ t(1 − t) Σ_i Δ²_i, where each second difference lies
/// within ±2 (max − min), so at most a quarter of the range per axis below
/// the smallest value. The bound is the `floor` of the next [`bellman`].
///
/// `rho` is [`Grid::curvature_ratio`] of the table's grid (1 on a uniform
/// grid): a graded grid's curvature term is at most `rho` times the
/// uniform bound.
pub(crate) fn add_and_floor(
    par: Par,
    g: &mut [f64],
    offset: f64,
    far: f64,
    dim: usize,
    rho: f64,
) -> f64 {
    add_and_floor_by(par, g, offset, far, dim, rho)
}

/// The floor [`add_and_floor`] returned for a table `g` it made, with the
/// same far value: min and max do not depend on their order, so the bits
/// are the same.
pub(crate) fn floor_of(par: Par, g: &[f64], far: f64, dim: usize, rho: f64) -> f64 {
    let run = |c: &[f64]| min_max(c, far);
    let (lo, hi) = if par.nodes(g.len()) {
        use rayon::prelude::*;
        g.par_chunks(4096)
            .map(run)
            .reduce(|| (far, far), |(a, b), (c, d)| (a.min(c), b.max(d)))
    } else {
        run(g)
    };
    lo - 0.25 * dim as f64 * (hi - lo) * rho
}

/// The minimum and maximum of `far` and the values of `c`, in eight
/// independent lanes (minima and maxima do not depend on the order, and
/// the lanes let the compiler vectorise the loop).
fn min_max(c: &[f64], far: f64) -> (f64, f64) {
    const L: usize = 8;
    let (mut lo, mut hi) = ([far; L], [far; L]);
    let mut blocks = c.chunks_exact(L);
    for b in &mut blocks {
        // Compare-and-select (a NaN is skipped, as by f64::min and max):
        // the form the compiler turns into vector min and max.
        for i in 0..L {
            lo[i] = if b[i] < lo[i] { b[i] } else { lo[i] };
            hi[i] = if b[i] > hi[i] { b[i] } else { hi[i] };
        }
    }
    let rest = blocks.remainder().iter();
    let (lo, hi) = (lo.iter().chain(rest.clone()), hi.iter().chain(rest));
    (
        lo.fold(far, |a, &x| a.min(x)),
        hi.fold(far, |a, &x| a.max(x)),
    )
}

fn add_and_floor_by(par: Par, g: &mut [f64], offset: f64, far: f64, dim: usize, rho: f64) -> f64 {
    let run = |c: &mut [f64]| {
        c.iter_mut().for_each(|x| *x += offset);
        min_max(c, far)
    };
    let (lo, hi) = if par.nodes(g.len()) {
        use rayon::prelude::*;
        g.par_chunks_mut(4096)
            .map(run)
            .reduce(|| (far, far), |(a, b), (c, d)| (a.min(c), b.max(d)))
    } else {
        run(g)
    };
    lo - 0.25 * dim as f64 * (hi - lo) * rho
}

/// The boundary check: every boundary node of the stage's box must send.
pub(crate) fn check_boundary(sg: &StageGrid, send: &[bool], k: usize) -> Result<()> {
    for &b in &sg.boundary {
        if !send[b] {
            return Err(SolverError::BoxTooSmall {
                stage: k,
                point: sg.point(b).to_vec(),
            });
        }
    }
    Ok(())
}

/// The nodes where the expectation step reads D (no loss): those within
/// two nodes, along the last axis, of a node that does not send (the
/// lumped projection reads D at both nodes of a cell with a no-send node
/// and the second differences around them), and the centre node.
pub(crate) fn needed_nodes(grid: &Grid, send: &[bool], need: &mut [bool]) {
    let nn = grid.nodes;
    for (line, out) in send.chunks(nn).zip(need.chunks_mut(nn)) {
        out.iter_mut().for_each(|x| *x = false);
        for (j, &s) in line.iter().enumerate() {
            if !s {
                let (lo, hi) = (j.saturating_sub(2), (j + 2).min(nn - 1));
                out[lo..=hi].iter_mut().for_each(|x| *x = true);
            }
        }
    }
    need[grid.centre()] = true;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The line form gives quad_form's bits at every node of a line, in
    /// 1-D to 5-D (5: the generic path), for a full matrix with entries
    /// of both signs and magnitudes apart.
    #[test]
    fn line_quad_forms_have_the_bits_of_quad_form() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut draw = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for n in 1..=5 {
            let m: Vec<f64> = (0..n * n)
                .map(|i| draw() * 10f64.powi(i as i32 % 3))
                .collect();
            let first: Vec<f64> = (0..n).map(|_| 5.0 * draw()).collect();
            let last: Vec<f64> = (0..17).map(|_| 3.0 * draw()).collect();
            let mut out = vec![0.0; last.len()];
            line_quad_forms(&m, &first, &last, &mut out);
            for (j, &o) in out.iter().enumerate() {
                let mut x = first.clone();
                x[n - 1] = last[j];
                assert_eq!(
                    o.to_bits(),
                    quad_form(&m, &x).to_bits(),
                    "n = {n}, node {j}"
                );
            }
        }
    }
}
