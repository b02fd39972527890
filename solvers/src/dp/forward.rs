//! The forward pass of a policy on the grid: how much of the error's
//! probability mass leaves the box (docs/singular.md).
//!
//! The grid's values assume that the sensor sends outside each stage's box
//! (zero padding of U = V − V_max). With a definite stage weight the box
//! check makes that exact; with a singular one it is a modelling choice,
//! and the mass that leaves the box says what it costs: starting from η_0,
//! each stage keeps the mass its decisions do not send (and, under loss,
//! the lost sends), moves it to Ãξ by the transpose of the multilinear
//! interpolation, puts the sent mass at 0, and spreads it by the noise (the
//! blur is symmetric, so it is its own transpose). Mass that lands outside
//! the next box is counted and dropped.

use super::prepare::Prepared;
use crate::bellman::{differences, Next, Work};
use crate::error::Result;
use crate::grid::{Grid, Par, Stencil};
use crate::pool::{Buffer, Workspace};

/// Where the error's mass goes under a policy: per stage and in total.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BoxMass {
    /// Probability that η_{k+1} falls outside the box of stage k + 1, or,
    /// at a singular stage, within the margin of its edge (where the far
    /// value the box assumes reaches the decisions), for k = 0..K−2.
    pub per_stage: Vec<f64>,
    /// Σ_k of `per_stage` plus the mass of η_0 outside the first box: the
    /// expected number of stages at which the error is there, an upper
    /// bound on the probability that it ever is.
    pub total: f64,
    /// Σ_k (mass near the edge at k + 1) · V_max,k+1: V_{k+1} lies in
    /// [0, V_max,k+1], and near the edge the grid's value leans on V_max, so
    /// this bounds what the box can move V_0 of this policy by.
    pub value_bound: f64,
}

/// The forward pass; `decide(k, work)` leaves the decisions of stage k in
/// `work.send`; `vmax[k]` is the value of sending at stage k.
pub(super) fn forward_mass(
    par: Par,
    ws: &Workspace,
    prep: &Prepared,
    vmax: &[f64],
    edge: f64,
    mut decide: impl FnMut(usize, &mut Work),
    mut observe: impl FnMut(usize, &[f64]),
) -> Result<BoxMass> {
    let total = prep.grids[0].grid.total;
    let n = prep.dim();
    let keep = 1.0 - prep.loss;
    let mut p = ws.zeros(total);
    let mut q = ws.zeros(total);
    let mut scratch = ws.zeros(total);
    let mut w = Work::new(ws, total, false);
    let mut left = 0.0;
    match &prep.xi0_cov {
        None => p[prep.grid(0).grid.centre()] = 1.0,
        Some(cov) => {
            let (mass, outside) = gaussian_masses(ws, prep, cov)?;
            p = mass;
            left += outside;
        }
    }
    let mut per_stage = Vec::with_capacity(prep.stages.saturating_sub(1));
    let mut value_bound = 0.0;
    for k in 0..prep.stages.saturating_sub(1) {
        decide(k, &mut w);
        let st = prep.stencil(k, par);
        let to = &prep.grid(k + 1).grid;
        q.iter_mut().for_each(|x| *x = 0.0);
        let (mut sent, mut lost) = (0.0, 0.0);
        for i in 0..total {
            let m = p[i];
            if m == 0.0 {
                continue;
            }
            let stay = if w.send[i] {
                sent += keep * m;
                m - keep * m
            } else {
                m
            };
            if stay == 0.0 {
                continue;
            }
            if !scatter(&st, to, n, i, &[stay], std::slice::from_mut(&mut q)) {
                lost += stay;
            }
        }
        q[to.centre()] += sent;
        let before: f64 = q.iter().sum();
        prep.grid(k + 1)
            .blur
            .apply_masses(par, to, &mut q, &mut scratch);
        let after: f64 = q.iter().sum();
        let sg = prep.grid(k + 1);
        // Near the edge matters only where the boundary need not send: a
        // definite stage's boundary sends (checked), so its box is exact.
        let singular = prep.singular.get(k + 1).copied().unwrap_or(false);
        let near: f64 = if !singular {
            0.0
        } else {
            q.iter()
                .enumerate()
                .filter(|&(i, _)| {
                    sg.point(i)
                        .iter()
                        .zip(&to.half)
                        .any(|(x, h)| x.abs() > h - edge)
                })
                .map(|(_, &m)| m)
                .sum()
        };
        let out = lost + (before - after).max(0.0) + near;
        per_stage.push(out);
        value_bound += out * vmax[k + 1];
        left += out;
        std::mem::swap(&mut p, &mut q);
        observe(k + 1, &p);
    }
    Ok(BoxMass {
        per_stage,
        total: left,
        value_bound,
    })
}

/// Nodal masses of N(0, cov) on the grid of stage 0 (density × cell
/// volume) and the mass outside it.
pub(super) fn gaussian_masses(
    ws: &Workspace,
    prep: &Prepared,
    cov: &voi::linalg::Matrix,
) -> Result<(Buffer, f64)> {
    let n = prep.dim();
    let mut p = ws.zeros(prep.grids[0].grid.total);
    let inv = voi::linalg::spd_inverse("cov(ξ_0)", cov)?;
    let det: f64 = voi::linalg::sym_eig("cov(ξ_0)", cov)?.0.iter().product();
    let sg = prep.grid(0);
    let root = ((2.0 * std::f64::consts::PI).powi(n as i32) * det).sqrt();
    let graded = sg.grid.is_graded();
    let norm = if graded {
        1.0 / root
    } else {
        sg.grid.h.iter().product::<f64>() / root
    };
    let inv = voi::linalg::to_row_major(&inv);
    for (i, x) in p.iter_mut().enumerate() {
        let vol = if graded { sg.grid.node_volume(i) } else { 1.0 };
        *x = vol * norm * (-0.5 * voi::linalg::quad_form(&inv, sg.point(i))).exp();
    }
    let outside = (1.0 - p.iter().sum::<f64>()).max(0.0);
    Ok((p, outside))
}

/// Moves `vals[c]` of node i (grid k) to the corners of Ãξ_i on the next
/// grid `to`, into `out[c]`, by the transpose of the multilinear
/// interpolation; false (nothing moved) when Ãξ_i leaves that box.
pub(super) fn scatter(
    st: &Stencil,
    to: &Grid,
    n: usize,
    i: usize,
    vals: &[f64],
    out: &mut [Buffer],
) -> bool {
    let Some(c) = st.cell(to, i) else {
        return false;
    };
    for corner in 0..(1usize << n) {
        let mut idx = c.base;
        for a in 0..n {
            if corner >> a & 1 == 1 {
                idx += to.stride[a];
            }
        }
        for (v, o) in vals.iter().zip(out.iter_mut()) {
            let mut wt = *v;
            for a in 0..n {
                if corner >> a & 1 == 1 {
                    wt *= c.t[a];
                } else {
                    wt *= 1.0 - c.t[a];
                }
            }
            o[idx] += wt;
        }
    }
    true
}

impl super::solve::Solution {
    /// The mass of the error that leaves the box under the optimal policy
    /// of this solve (its node decisions, as the solve made them).
    pub fn box_mass(&self) -> Result<BoxMass> {
        self.forward(|_, _| {})
    }

    /// Per whitened axis, the radius outside which at most `tail` of the
    /// error's mass lies at any stage, under the optimal policy of this
    /// solve (from its forward pass), and the pass's [`BoxMass`].
    pub fn extent(&self, tail: f64) -> Result<(Vec<f64>, BoxMass)> {
        let p = &self.prep;
        let n = p.dim();
        let mut radius = vec![0.0f64; n];
        let mass = self.forward(|k, m| {
            let g = &p.grid(k).grid;
            let nn = g.nodes;
            let c = nn / 2;
            // The marginal mass by distance from the centre along each
            // axis, every bin summed in node order (one pass over the
            // nodes, the node's indices kept by an odometer).
            let mut by = vec![vec![0.0; c + 1]; n];
            let mut j = [0usize; crate::grid::MAX_DIM];
            for line in m.chunks(nn) {
                for (jl, &x) in line.iter().enumerate() {
                    for a in 0..n - 1 {
                        by[a][j[a].abs_diff(c)] += x;
                    }
                    by[n - 1][jl.abs_diff(c)] += x;
                }
                for a in (0..n - 1).rev() {
                    j[a] += 1;
                    if j[a] < nn {
                        break;
                    }
                    j[a] = 0;
                }
            }
            for (a, r) in radius.iter_mut().enumerate() {
                let by = &by[a];
                let mut beyond = 0.0;
                let mut j = c;
                while j > 0 && beyond + by[j] <= tail {
                    beyond += by[j];
                    j -= 1;
                }
                *r = r.max(g.coord(a, c + j));
            }
        })?;
        Ok((radius, mass))
    }

    fn forward(&self, observe: impl FnMut(usize, &[f64])) -> Result<BoxMass> {
        let p = &self.prep;
        let keep = 1.0 - p.loss;
        let vmax: Vec<f64> = (0..p.stages)
            .map(|k| self.theta / keep + self.g[k + 1][p.grid(k + 1).grid.centre()])
            .collect();
        forward_mass(
            self.par,
            &self.workspace,
            p,
            &vmax,
            p.margin,
            |k, w| self.decide(k, vmax[k], w),
            observe,
        )
    }

    /// The optimal decisions of stage k at the nodes (in `w.send`), as
    /// the solve made them; `vmax` is the value of sending there.
    pub(super) fn decide(&self, k: usize, vmax: f64, w: &mut Work) {
        let p = &self.prep;
        let st = p.stencil(k, self.par);
        let step = p.step(k, &st, self.par);
        let next = Next {
            g: &self.g[k + 1],
            far: self.g_far[k + 1],
        };
        differences(&step, p.quad(0, k), next, vmax, f64::NEG_INFINITY, w);
    }
}
