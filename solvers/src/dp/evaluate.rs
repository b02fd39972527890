//! The exact value of a fixed (k, η)-feedback policy by the same
//! recursion: the policy operator T_σ of [`crate::bellman`] (its decisions
//! in place of the min, three functionals — cost, sends, mse — on one
//! decision table) applied from stage K − 1 down to 0.

use super::options::*;
use super::prepare::*;
use super::solve::*;
use crate::bellman::{
    check_boundary, differences, expectation, floor_of, needed_nodes, policy_differences, Lossy,
    Next, Work,
};
use crate::error::Result;
use crate::evaluation::Evaluation;
use crate::grid::{cell_curvature, lumped_cell, Grid, Par, StageGrid, MAX_DIM};
use crate::pool::{Buffer, Workspace};
use voi::linalg::{mat_vec, quad_form, to_row_major, Matrix};
use voi::policy::{Policy, SensorView};

/// Where along the last-axis cell [idx, idx+1] the policy's decision
/// switches: a bracket on its off-grid decision, narrowed by the Illinois
/// variant of regula falsi on its score (superlinear where the score is
/// smooth, as VoIP's and the exact VoI's are) with a bisection step
/// whenever the secant would leave the bracket; to 1e-12 of the cell.
pub(super) fn policy_crossing(
    sg: &StageGrid,
    s: &[f64],
    policy: &dyn Policy,
    k: usize,
    idx: usize,
) -> f64 {
    let d = sg.grid.dim;
    let h = sg
        .grid
        .cell_width(d - 1, (idx / sg.grid.stride[d - 1]) % sg.grid.nodes);
    crossing_from(sg.point(idx), h, s, policy, k)
}

/// [`policy_crossing`] on the segment from `x0` a length `h` along the last
/// axis (a cell of a line, or of a sub-line off the nodes).
fn crossing_from(x0: &[f64], h: f64, s: &[f64], policy: &dyn Policy, k: usize) -> f64 {
    let d = x0.len();
    // η's dimension: S is n×d (n > d when some directions no stage sees).
    let n = s.len() / d;
    let mut xi = [0.0; MAX_DIM];
    let mut eta = [0.0; MAX_DIM];
    let mut score = |t: f64| {
        xi[..d].copy_from_slice(x0);
        xi[d - 1] += t * h;
        mat_vec(s, &xi[..d], &mut eta[..n]);
        policy.value(&SensorView {
            k,
            eta: &eta[..n],
            since_send: None,
        })
    };
    let (mut a, mut b) = (0.0, 1.0);
    let (mut fa, mut fb) = (score(a), score(b));
    let left = fa > 0.0;
    if (fb > 0.0) == left {
        // The nodes decide alike after all (a score of exactly 0 at a node).
        return 0.5;
    }
    // Which end was kept last time (for the Illinois halving).
    let mut kept = 0i8;
    for _ in 0..100 {
        if b - a <= 1e-12 {
            break;
        }
        let secant = b - fb * (b - a) / (fb - fa);
        let c = if secant.is_finite() && secant > a && secant < b {
            secant
        } else {
            0.5 * (a + b)
        };
        let fc = score(c);
        if (fc > 0.0) == left {
            a = c;
            fa = fc;
            if kept == 1 {
                fb *= 0.5;
            }
            kept = 1;
        } else {
            b = c;
            fb = fc;
            if kept == -1 {
                fa *= 0.5;
            }
            kept = -1;
        }
        if fc == 0.0 {
            return c;
        }
    }
    0.5 * (a + b)
}

/// Where D switches sign in the cell [i, i + 1] of a line of nodal values
/// `v` along the last axis, on the model the lumped projection integrates:
/// D(s) = (1 − s) v_i + s v_{i+1} − c s(1 − s) ([`cell_curvature`]).
fn table_crossing(grid: &Grid, v: &[f64], i: usize) -> f64 {
    let c = cell_curvature(grid, v, i);
    let (d0, d1) = (v[i], v[i + 1]);
    let lin = d0 / (d0 - d1);
    // c s² + (d1 − d0 − c) s + d0 = 0 has one root in [0, 1] when d0 and
    // d1 differ in sign; take the linear one when c is negligible.
    let (a, b) = (c, d1 - d0 - c);
    if a.abs() <= 1e-12 * (d0.abs() + d1.abs()) {
        return lin.clamp(0.0, 1.0);
    }
    let disc = (b * b - 4.0 * a * d0).max(0.0).sqrt();
    // The numerically stable pair of roots.
    let q = -0.5 * (b + b.signum() * disc);
    let roots = [q / a, if q != 0.0 { d0 / q } else { lin }];
    roots
        .into_iter()
        .filter(|r| (0.0..=1.0).contains(r))
        .min_by(|x, y| (x - lin).abs().total_cmp(&(y - lin).abs()))
        .unwrap_or(lin)
        .clamp(0.0, 1.0)
}

/// Sub-lines per node spacing (odd: the middle one is the node's own line).
const SUB_LINES: usize = 5;

/// A sub-line to decide: its line, axis, node along the axis, offset (in
/// node spacings of u) and the range of nodes along the line to decide.
type Task = (usize, usize, usize, f64, (usize, usize));

/// Where the sub-lines' decisions come from.
enum Scorer<'a> {
    /// The policy's score off the nodes (with S, row-major): its crossings
    /// on the projection's quadratic model of the score ([`table_crossing`],
    /// exact for VoIP's), by root search where a score near them is not
    /// finite.
    Policy(&'a dyn Policy, &'a [f64]),
    /// The solve's own table D at the nodes (the optimum), interpolated
    /// along the sub-line's axis through three nodes, its crossings where
    /// the interpolated D is 0 on the projection's model of D
    /// ([`table_crossing`]). `exact(idx)` is D at a node whose tabled value
    /// may be the solve's lower bound (a node that surely sends, whose
    /// interpolation the solve skipped), None where the table is exact.
    Table(&'a [f64], &'a (dyn Fn(usize) -> Option<f64> + Sync)),
}

/// The policy's decisions on the sub-lines of the lines at the ends of
/// its no-send set along an axis (docs/graded.md, "Sub-lines").
///
/// Along an axis other than the last, the blur reads each line's lumped
/// projection at its node only: the trapezoid rule, spectrally accurate
/// for the smooth chord of a no-send set through its middle, but only of
/// order h^1.5 where the set ends between two lines (the chord vanishes
/// like a square root there), an error in the valued send count that
/// changes sign with the grid. So a line whose neighbour along such an
/// axis decides differently in kind (one line never sends, the next
/// always does, or one line both sends and not while its neighbour does
/// only one) is also projected with the decisions and crossings of
/// `SUB_LINES − 1` parallel lines spread over its share of the axis, at
/// u_j + o Δu with o = ±1/5, ±2/5 (the midpoints of five equal parts),
/// each with D interpolated onto it through three lines along the axis;
/// less the quadratic through those three node lines' own projections,
/// taken at the sub-line (so a chord that is smooth across the lines gets
/// no correction), a fifth of each is added to the line's projection
/// ([`SubLines::correct`]). Only on a graded axis, and when it is the only
/// one (the gate in [`SubLines::build`]).
struct SubLines {
    nn: usize,
    /// How the loops over lines run.
    par: Par,
    /// Per line, its sub-lines `from[l]..from[l + 1]`.
    from: Vec<usize>,
    /// Their decisions and crossings, `nn` per sub-line.
    send: Vec<bool>,
    t: Vec<f64>,
    /// Per sub-line, how a nodal table is interpolated onto it
    /// ([`Lagrange::at`]).
    lagrange: Vec<Lagrange>,
}

/// A nodal table interpolated onto a sub-line: the flat index of the first
/// node of the first of its three lines along the sub-line's axis, their
/// flat stride, and the Lagrange weights.
#[derive(Clone, Copy)]
struct Lagrange {
    first: usize,
    stride: usize,
    w: [f64; 3],
}

impl Lagrange {
    /// The sub-line of line l (node j along axis a) at coordinate x there.
    fn new(grid: &Grid, l: usize, a: usize, j: usize, x: f64) -> Lagrange {
        let nn = grid.nodes;
        let (j0, w) = lagrange_at(grid, a, j, x);
        let stride = grid.stride[a];
        Lagrange {
            first: l * nn - j * stride + j0 * stride,
            stride,
            w,
        }
    }
    /// The interpolated value at node i along the last axis.
    #[inline]
    fn at(&self, table: &[f64], i: usize) -> f64 {
        let (b, s) = (self.first + i, self.stride);
        self.w[0] * table[b] + self.w[1] * table[b + s] + self.w[2] * table[b + 2 * s]
    }
    /// The line index of the p-th line it reads.
    fn line(&self, p: usize, nn: usize) -> usize {
        (self.first + p * self.stride) / nn
    }
}

/// The Lagrange weights at `x` through the nodes jc − 1, jc, jc + 1
/// (jc = j kept one node inside) of an axis, and the first of them.
fn lagrange_at(grid: &Grid, a: usize, j: usize, x: f64) -> (usize, [f64; 3]) {
    let nn = grid.nodes;
    let jc = j.clamp(1, nn - 2);
    let xs = [
        grid.coord(a, jc - 1),
        grid.coord(a, jc),
        grid.coord(a, jc + 1),
    ];
    let w = std::array::from_fn(|p| {
        let mut w = 1.0;
        for q in 0..3 {
            if q != p {
                w *= (x - xs[q]) / (xs[p] - xs[q]);
            }
        }
        w
    });
    (jc - 1, w)
}

impl SubLines {
    fn empty(nn: usize, par: Par) -> SubLines {
        SubLines {
            nn,
            par,
            from: Vec::new(),
            send: Vec::new(),
            t: Vec::new(),
            lagrange: Vec::new(),
        }
    }

    /// The sub-lines of stage k, given the node decisions. `singular`:
    /// outside the box the policy sends (the grid's convention).
    #[allow(clippy::too_many_arguments)]
    fn build(
        par: Par,
        sg: &StageGrid,
        scorer: Scorer,
        scheduled: bool,
        singular: bool,
        k: usize,
        m: &[f64],
        noisy: &[bool],
        send: &[bool],
    ) -> SubLines {
        use rayon::prelude::*;
        let grid = &sg.grid;
        let (d, nn) = (grid.dim, grid.nodes);
        let mut out = SubLines::empty(nn, par);
        if d < 2 || scheduled {
            return out;
        }
        let dmax = (0..d).map(|i| m[i * d + i]).fold(0.0, f64::max);
        let axes: Vec<usize> = (0..d - 1)
            .filter(|&i| noisy[i] && m[i * d + i] > 1e-9 * dmax)
            .collect();
        // Measured (docs/graded.md): with one such axis, graded, the
        // sub-lines remove the error; on uniform grids, whose cells may be
        // as wide as the no-send set, and with several axes (the corners
        // of a definite weight's ellipsoid) they overshoot, so there the
        // node lines stand alone.
        if axes.len() != 1 || grid.grade[axes[0]] == 0.0 {
            return out;
        }
        // Per line: its kind (0 all send, 1 none sends, 2 both) and the
        // range of its no-send nodes.
        let lines = grid.total / nn;
        let info: Vec<(u8, usize, usize)> = send
            .chunks(nn)
            .map(|l| match l.iter().position(|&x| !x) {
                None => (0, nn, 0),
                Some(f) => {
                    let last = l.iter().rposition(|&x| !x).unwrap_or(f);
                    let kind = if l.iter().all(|&x| !x) { 1 } else { 2 };
                    (kind, f, last)
                }
            })
            .collect();
        let offsets: Vec<f64> = (0..SUB_LINES)
            .filter(|&q| 2 * q + 1 != SUB_LINES)
            .map(|q| (q as f64 + 0.5) / SUB_LINES as f64 - 0.5)
            .collect();
        // (line, axis, node along it, offset, range of nodes to decide).
        let mut tasks: Vec<Task> = Vec::new();
        for l in 0..lines {
            for &a in &axes {
                let ls = grid.stride[a] / nn;
                let j = (l / ls) % nn;
                let mut kinds = [false; 3];
                let (mut lo, mut hi) = (nn, 0);
                let mut note = |m: usize| {
                    let (kind, f, last) = info[m];
                    kinds[kind as usize] = true;
                    if kind > 0 {
                        lo = lo.min(f);
                        hi = hi.max(last);
                    }
                };
                note(l);
                if j > 0 {
                    note(l - ls);
                }
                if j + 1 < nn {
                    note(l + ls);
                }
                if kinds.iter().filter(|&&x| x).count() > 1 {
                    let r = (lo.saturating_sub(1), (hi + 1).min(nn - 1));
                    for &o in &offsets {
                        tasks.push((l, a, j, o, r));
                    }
                }
            }
        }
        if tasks.is_empty() {
            return out;
        }
        out.lagrange = tasks
            .iter()
            .map(|&(l, a, j, o, _)| Lagrange::new(grid, l, a, j, grid.coord_at(a, j, o)))
            .collect();
        // The optimum's table with the bound of every node the sub-lines
        // read replaced by D itself (each node once).
        let fixed;
        let scorer = match scorer {
            Scorer::Table(dt, exact) => {
                let mut reach = vec![(nn, 0usize); lines];
                for (&(.., (lo, hi)), lag) in tasks.iter().zip(&out.lagrange) {
                    for p in 0..3 {
                        let r = &mut reach[lag.line(p, nn)];
                        *r = (r.0.min(lo.saturating_sub(1)), r.1.max((hi + 1).min(nn - 1)));
                    }
                }
                let mut table = dt.to_vec();
                crate::grid::for_chunks(par, &mut table, nn, |l, row| {
                    let (lo, hi) = reach[l];
                    for i in lo..=hi.min(nn - 1) {
                        if let Some(v) = exact(l * nn + i) {
                            row[i] = v;
                        }
                    }
                });
                fixed = table;
                Scorer::Table(&fixed, exact)
            }
            other => other,
        };
        let last = d - 1;
        out.send = vec![true; tasks.len() * nn];
        out.t = vec![0.0; tasks.len() * nn];
        let lagrange = &out.lagrange;
        let row =
            |&(l, a, j, o, (lo, hi)): &Task, lag: &Lagrange, sd: &mut [bool], t: &mut [f64]| {
                let x_a = grid.coord_at(a, j, o);
                if singular && x_a.abs() > grid.half[a] {
                    return;
                }
                let base = l * nn;
                match &scorer {
                    Scorer::Policy(policy, s) => {
                        // Scores over the range and one node beyond (for the
                        // crossings' model); decisions as `decide` makes them.
                        let n = s.len() / d;
                        let mut xi = [0.0; MAX_DIM];
                        let mut eta = [0.0; MAX_DIM];
                        let (vlo, vhi) = (lo.saturating_sub(1), (hi + 1).min(nn - 1));
                        let mut v = vec![0.0; nn];
                        for i in vlo..=vhi {
                            xi[..d].copy_from_slice(sg.point(base + i));
                            xi[a] = x_a;
                            mat_vec(s, &xi[..d], &mut eta[..n]);
                            v[i] = policy.value(&SensorView {
                                k,
                                eta: &eta[..n],
                                since_send: None,
                            });
                        }
                        for i in lo..=hi {
                            sd[i] = v[i] > 0.0;
                        }
                        for i in lo..hi {
                            if sd[i] != sd[i + 1] {
                                // The quadratic model of the score along the
                                // line (exact for VoIP's), or a root search
                                // where a score near it is not finite.
                                let near = (i.saturating_sub(1)..=(i + 2).min(nn - 1))
                                    .all(|m| v[m].is_finite());
                                t[i] = if near {
                                    table_crossing(grid, &v, i)
                                } else {
                                    xi[..d].copy_from_slice(sg.point(base + i));
                                    xi[a] = x_a;
                                    let h = grid.cell_width(last, i);
                                    crossing_from(&xi[..d], h, s, *policy, k).clamp(0.0, 1.0)
                                };
                            }
                        }
                    }
                    Scorer::Table(dt, _) => {
                        // The range and one node beyond (the second differences
                        // of the crossings' model).
                        let (vlo, vhi) = (lo.saturating_sub(1), (hi + 1).min(nn - 1));
                        let mut line = vec![0.0; nn];
                        for (i, x) in line.iter_mut().enumerate().take(vhi + 1).skip(vlo) {
                            *x = lag.at(dt, i);
                        }
                        for i in lo..=hi {
                            sd[i] = line[i] > 0.0;
                        }
                        for i in lo..hi {
                            if sd[i] != sd[i + 1] {
                                t[i] = table_crossing(grid, &line, i);
                            }
                        }
                    }
                }
            };
        if par.items(tasks.len(), 64) {
            tasks
                .par_iter()
                .zip(lagrange)
                .zip(out.send.par_chunks_mut(nn).zip(out.t.par_chunks_mut(nn)))
                .for_each(|((task, lag), (sd, t))| row(task, lag, sd, t));
        } else {
            let chunks = out.send.chunks_mut(nn).zip(out.t.chunks_mut(nn));
            for ((task, lag), (sd, t)) in tasks.iter().zip(lagrange).zip(chunks) {
                row(task, lag, sd, t);
            }
        }
        out.from = vec![0; lines + 1];
        for &(l, ..) in &tasks {
            out.from[l + 1] += 1;
        }
        for l in 0..lines {
            out.from[l + 1] += out.from[l];
        }
        out
    }

    /// The sub-lines of line l: (decisions, crossings) each.
    fn of(&self, l: usize) -> impl Iterator<Item = (&[bool], &[f64])> {
        let nn = self.nn;
        let r = if self.from.is_empty() {
            0..0
        } else {
            self.from[l]..self.from[l + 1]
        };
        r.map(move |e| {
            (
                &self.send[e * nn..(e + 1) * nn],
                &self.t[e * nn..(e + 1) * nn],
            )
        })
    }

    /// The nodes of a cell's projection: j − 1 ..= j + 2, kept on the line.
    fn cell_nodes(&self, j: usize) -> std::ops::RangeInclusive<usize> {
        let nn = self.nn;
        (j.max(1) - 1)..=((j + 1).min(nn - 2) + 1)
    }

    /// Marks the nodes whose D the sub-lines' projections read: those of
    /// every cell with a sub-line's no-send node, on the three lines it is
    /// interpolated from.
    fn mark_needed(&self, need: &mut [bool]) {
        let nn = self.nn;
        for (e, lag) in self.lagrange.iter().enumerate() {
            let sd = &self.send[e * nn..(e + 1) * nn];
            for j in 0..nn - 1 {
                if sd[j] && sd[j + 1] {
                    continue;
                }
                for p in 0..3 {
                    let base = lag.line(p, nn) * nn;
                    for i in self.cell_nodes(j) {
                        need[base + i] = true;
                    }
                }
            }
        }
    }

    /// The node decisions with every sub-line's no-send nodes cleared too
    /// (the support of the corrected projection).
    fn combined(&self, send: &[bool]) -> Vec<bool> {
        let nn = self.nn;
        let mut c = send.to_vec();
        for (l, cl) in c.chunks_mut(nn).enumerate() {
            for (sd, _) in self.of(l) {
                for (x, &y) in cl.iter_mut().zip(sd) {
                    *x &= y;
                }
            }
        }
        c
    }

    /// Adds to the lumped projection `u` of `d` (the node lines', as
    /// `lumped_last_axis` made it) a fifth of each sub-line's projection
    /// (its decisions and crossings, D interpolated onto it) less the
    /// quadratic through its three lines' projections at the sub-line.
    fn correct(&self, grid: &Grid, d: &[f64], u: &mut [f64]) {
        if self.from.is_empty() {
            return;
        }
        let nn = self.nn;
        let w = 1.0 / SUB_LINES as f64;
        // The node lines' own projections, which the quadratic through
        // three of them carries onto a sub-line.
        let u0 = u.to_vec();
        crate::grid::for_chunks(self.par, u, nn, |l, ul| {
            if self.from[l] == self.from[l + 1] {
                return;
            }
            let mut dsub = vec![0.0; nn];
            for e in self.from[l]..self.from[l + 1] {
                let (sd, st) = (
                    &self.send[e * nn..(e + 1) * nn],
                    &self.t[e * nn..(e + 1) * nn],
                );
                let lag = &self.lagrange[e];
                for j in 0..nn - 1 {
                    if sd[j] && sd[j + 1] {
                        continue;
                    }
                    for i in self.cell_nodes(j) {
                        dsub[i] = lag.at(d, i);
                    }
                    let (p0, p1) = lumped_cell(grid, &dsub, j, sd[j], sd[j + 1], st[j]);
                    ul[j] += w * p0;
                    ul[j + 1] += w * p1;
                }
                for (i, x) in ul.iter_mut().enumerate() {
                    *x -= w * lag.at(&u0, i);
                }
            }
        });
    }
}

/// Grid evaluation of a (k, η)-feedback policy on prepared grids: T_σ
/// applied from stage K − 1 down to 0.
///
/// Three functionals share one decision table: the cost, the number of
/// sends and the mse part. For each, D = (value if not sent) − (value if
/// sent) is smooth, and the policy's switching surface is located by
/// bisection, so the jump of the value at the surface is integrated to
/// second order. To value the optimum of a solve on these grids, use
/// [`Solution::evaluate`], which reads its decisions from the solve's own
/// step.
#[doc(alias = "evaluate_policy")]
pub fn evaluate_prepared(
    prep: &Prepared,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    policy_evaluation(prep, theta, Decisions::Policy(policy), opts)
}

impl Solution {
    /// The exact value of the optimal policy at the solve's θ (cost, sends
    /// and mse by T_σ), its node decisions read from the solve's own step.
    /// [`crate::dp::evaluate_prepared`] of [`Solution::policy`] gives the
    /// same totals up to rounding (it asks the policy at every node).
    pub fn evaluate(&self, opts: &SolveOptions) -> Result<Evaluation> {
        let rule = self.policy();
        policy_evaluation(&self.prep, self.theta, Decisions::Greedy(self, &rule), opts)
    }
}

/// Where T_σ's node decisions come from.
enum Decisions<'a> {
    /// The policy's `decide` at each node.
    Policy(&'a dyn Policy),
    /// The greedy decisions of T on a solve's own tables (the optimum of a
    /// solve on the same grids): D_k by [`differences`], as the solve
    /// computed it.
    Greedy(&'a Solution, &'a ExactVoi),
}

impl Decisions<'_> {
    fn policy(&self) -> &dyn Policy {
        match self {
            Decisions::Policy(p) => *p,
            Decisions::Greedy(_, p) => *p,
        }
    }
}

/// T_σ from stage K − 1 down to 0, and, when some directions are seen by
/// no stage, the mse they carry by the forward pass of
/// [`super::reduce::unseen_mse`] under the same node decisions.
fn policy_evaluation(
    prep: &Prepared,
    theta: f64,
    decisions: Decisions,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    let mut ev = backward_evaluation(prep, theta, &decisions, opts, false)?;
    if let Some(u) = &prep.unseen {
        let s = to_row_major(&prep.whitening.s);
        let mut eta = vec![0.0; prep.state_dim()];
        let keep = 1.0 - prep.loss;
        let policy = decisions.policy();
        ev.mse_part += super::reduce::unseen_mse(
            opts.par(),
            opts.workspace(),
            prep,
            u,
            |k, w| match &decisions {
                Decisions::Greedy(sol, _) => {
                    let c1 = prep.grid(k + 1).grid.centre();
                    sol.decide(k, sol.theta / keep + sol.g[k + 1][c1], w);
                }
                Decisions::Policy(policy) => {
                    node_decisions(prep, &s, *policy, k, &mut eta, &mut w.send)
                }
            },
            |k, i| policy_crossing(prep.grid(k), &s, policy, k, i),
        )?;
    }
    Ok(ev)
}

/// The decisions of `policy` at the nodes of stage k.
fn node_decisions(
    prep: &Prepared,
    s: &[f64],
    policy: &dyn Policy,
    k: usize,
    eta: &mut [f64],
    send: &mut [bool],
) {
    let sg = prep.grid(k);
    for (idx, sd) in send.iter_mut().enumerate() {
        mat_vec(s, sg.point(idx), eta);
        *sd = policy.decide(&SensorView {
            k,
            eta,
            since_send: None,
        });
    }
}

/// The expected number of sends alone of `policy` on prepared grids (the
/// other two functionals of [`evaluate_prepared`] are not carried: a third
/// of its work): what a search for the θ′ of a given rate needs.
pub fn evaluate_sends(
    prep: &Prepared,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<f64> {
    Ok(backward_evaluation(prep, theta, &Decisions::Policy(policy), opts, true)?.sends)
}

/// T_σ from stage K − 1 down to 0 for the three functionals, or (with
/// `only_sends`) for the send count alone (the others are left NaN).
fn backward_evaluation(
    prep: &Prepared,
    theta: f64,
    decisions: &Decisions,
    opts: &SolveOptions,
    only_sends: bool,
) -> Result<Evaluation> {
    let policy = decisions.policy();
    let (par, ws) = (opts.par(), opts.workspace());
    let total = prep.grids[0].grid.total;
    let d = prep.dim();
    let s = to_row_major(&prep.whitening.s);
    let mut g: [Buffer; 3] = std::array::from_fn(|_| ws.zeros(total));
    let mut far = [0.0f64; 3];
    let mut dv: [Buffer; 3] = std::array::from_fn(|_| ws.zeros(total));
    let loss = prep.loss;
    let keep = 1.0 - loss;
    let mut w = Work::new(ws, total, loss > 0.0);
    // The (zero) quadratic weight of the send count under loss.
    let zero = vec![0.0; d * d];
    let mut eta = vec![0.0; prep.state_dim()];
    let mut at0 = [0.0f64; 3];
    let mut need_buf = vec![false; total];
    for k in (0..prep.stages).rev() {
        opts.check_cancel()?;
        if k == 0 {
            if let Some(cov) = &prep.xi0_cov {
                return initial_gaussian(prep, theta, policy, cov, &g, far);
            }
        }
        let st = prep.stencil(k, par);
        let step = prep.step(k, &st, par);
        let sg = step.sg;
        let (qc, qe) = (prep.quad(0, k), prep.quad(1, k));
        let c1 = step.to.centre();
        // For the optimum: G_{k+1}, V_max and the solve's cut (a node whose
        // ξ'M̃ξ exceeds it surely sends, and its D is tabled as a bound).
        let mut greedy = None;
        match decisions {
            Decisions::Greedy(sol, _) => {
                let next = Next {
                    g: &sol.g[k + 1],
                    far: sol.g_far[k + 1],
                };
                let vmax = sol.theta / keep + next.g[c1];
                // The solve's floor on G_{k+1} (without loss): the same
                // decisions with fewer interpolations.
                let floor = if loss == 0.0 {
                    floor_of(
                        par,
                        next.g,
                        next.far,
                        step.to.dim,
                        step.to.curvature_ratio(),
                    )
                } else {
                    f64::NEG_INFINITY
                };
                differences(&step, qc, next, vmax, floor, &mut w);
                greedy = Some((next, vmax, vmax - floor));
            }
            Decisions::Policy(policy) => {
                node_decisions(prep, &s, *policy, k, &mut eta, &mut w.send)
            }
        }
        if !step.singular {
            check_boundary(sg, &w.send, k)?;
        }
        // Under loss the send values are σ_f − tr P_{f,k+1} (see Tails).
        let sv = [theta / keep + g[0][c1], 1.0 / keep + g[1][c1], g[2][c1]];
        // tr P_{f,k+1} for cost, count, mse.
        let tr1 = [prep.tail_trace(0, k + 1), 0.0, prep.tail_trace(1, k + 1)];
        let exact = |idx: usize| -> Option<f64> {
            let (next, vmax, cut) = greedy?;
            let q = quad_form(qc, sg.point(idx));
            (cut.is_finite() && q > cut)
                .then(|| q + step.st.apply(step.to, idx, next.g, next.far) - vmax)
        };
        let subs = if k > 0 {
            let scorer = match decisions {
                Decisions::Greedy(..) => Scorer::Table(&w.d, &exact),
                Decisions::Policy(p) => Scorer::Policy(*p, &s),
            };
            let scheduled = policy.kind() == voi::policy::PolicyKind::ScheduleOnly;
            SubLines::build(
                par,
                sg,
                scorer,
                scheduled,
                step.singular,
                k,
                prep.m(k),
                &prep.whitening.noisy,
                &w.send,
            )
        } else {
            SubLines::empty(sg.grid.nodes, par)
        };
        {
            let [g0, g1, g2] = &g;
            let [d0, d1, d2] = &mut dv;
            let need = if loss == 0.0 && k > 0 {
                needed_nodes(&sg.grid, &w.send, &mut need_buf);
                subs.mark_needed(&mut need_buf);
                Some(&need_buf[..])
            } else {
                None
            };
            if only_sends {
                // The send count's D alone (the interpolation is most of
                // a stage on graded grids).
                let (to, st) = (step.to, step.st);
                crate::grid::fill_nodes(par, d1, |idx| {
                    if need.is_some_and(|n| !n[idx]) {
                        return 0.0;
                    }
                    st.apply(to, idx, g1, far[1]) - sv[1]
                });
            } else {
                policy_differences(&step, [qc, qe], [g0, g1, g2], far, sv, need, [d0, d1, d2]);
            }
        }
        if k == 0 {
            let c = sg.grid.centre();
            for f in 0..3 {
                at0[f] = tr1[f] + sv[f] + if w.send[c] { loss * dv[f][c] } else { dv[f][c] };
            }
            break;
        }
        crate::grid::find_crossings_par(par, &sg.grid, &w.send, &mut w.s.t, |i| {
            policy_crossing(sg, &s, policy, k, i)
        });
        let support = if loss == 0.0 {
            crate::grid::no_send_support(par, &sg.grid, &subs.combined(&w.send))
        } else {
            crate::grid::Support::All
        };
        for f in 0..3 {
            if only_sends && f != 1 {
                continue;
            }
            let offset = if loss > 0.0 {
                tr1[f] + keep * sv[f] + loss * far[f]
            } else {
                sv[f]
            };
            let lossy = (loss > 0.0).then(|| Lossy {
                p: loss,
                q: [qc, &zero[..], qe][f],
                vmax: sv[f],
                far: far[f],
            });
            let (grid, dvf, send) = (&sg.grid, &dv[f], &w.send[..]);
            expectation(
                par,
                sg,
                dvf,
                send,
                false,
                lossy,
                &support,
                &mut w.s,
                &mut g[f],
                |u| subs.correct(grid, dvf, u),
            );
            g[f].iter_mut().for_each(|x| *x += offset);
            far[f] = offset;
        }
    }
    if only_sends {
        at0[0] = f64::NAN;
        at0[2] = f64::NAN;
    }
    Ok(Evaluation {
        cost: at0[0],
        sends: at0[1],
        mse_part: at0[2],
    })
}

/// E J_0(η_0) for Gaussian η_0: J_0 off-grid from the policy's stage-0
/// decision, the exact stage cost and the interpolated G_1.
pub(super) fn initial_gaussian(
    prep: &Prepared,
    theta: f64,
    policy: &dyn Policy,
    cov: &Matrix,
    g1: &[Buffer; 3],
    far1: [f64; 3],
) -> Result<Evaluation> {
    let s = to_row_major(&prep.whitening.s);
    let c = prep.grid(1).grid.centre();
    let d = prep.state_dim();
    let sv = [theta + g1[0][c], 1.0 + g1[1][c], g1[2][c]];
    let loss = prep.loss;
    let tr1 = [prep.tail_trace(0, 1), 0.0, prep.tail_trace(1, 1)];
    let mut out = [0.0; 3];
    for (f, o) in out.iter_mut().enumerate() {
        *o = expect_gaussian(cov, |xi| {
            let mut eta = [0.0; MAX_DIM];
            mat_vec(&s, xi, &mut eta[..d]);
            let send = policy.decide(&SensorView {
                k: 0,
                eta: &eta[..d],
                since_send: None,
            });
            if send && loss == 0.0 {
                return sv[f];
            }
            // Not sent, or sent and lost (Q_0 carries the tail of G_1).
            let stage = match f {
                0 => quad_form(prep.quad(0, 0), xi),
                1 => 0.0,
                _ => quad_form(prep.quad(1, 0), xi),
            };
            let wait = stage + tr1[f] + interp_far(prep, 1, &g1[f], far1[f], xi);
            if send {
                // σ-form: s_f + p·wait + (1 − p)·G_f(0).
                [theta, 1.0, 0.0][f] + loss * wait + (1.0 - loss) * (tr1[f] + g1[f][c])
            } else {
                wait
            }
        })?;
    }
    Ok(Evaluation {
        cost: out[0],
        sends: out[1],
        mse_part: out[2],
    })
}

/// The error's mass, summed over stages, that comes within the margin of a
/// singular box's edge or leaves a box under `policy`'s decisions on these
/// grids: where a singular grid's valuation of a policy sends whatever the
/// policy would do (docs/singular.md), so an error in the policy's send
/// count of up to this many sends. Under the optimum it is
/// [`Solution::box_mass`]'s `total`. Its loops run as `par` says.
pub fn policy_box_mass(
    par: Par,
    ws: &Workspace,
    prep: &Prepared,
    policy: &dyn Policy,
) -> Result<f64> {
    let s = to_row_major(&prep.whitening.s);
    let mut eta = vec![0.0; prep.state_dim()];
    let vmax = vec![0.0; prep.stages + 1];
    let mass = super::forward::forward_mass(
        par,
        ws,
        prep,
        &vmax,
        prep.margin,
        |k, w| node_decisions(prep, &s, policy, k, &mut eta, &mut w.send),
        |_, _| {},
    )?;
    Ok(mass.total)
}
