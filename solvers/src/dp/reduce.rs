//! MODEL.md §5b's exact reduction for an unobservable (A, M) pair
//! (docs/singular.md, "Directions no stage sees").
//!
//! Let N be the directions that no stage weight sees within n steps: the
//! null space of the window Σ_{j<n} (A^j)'M̄A^j of the average weight M̄
//! (M_k ⪰ 0, so N = ∩_{k,j} null(M_k^{1/2}A^j)). N is A-invariant
//! (Cayley–Hamilton) and every M_k vanishes on it. With η = L₁z₁ + L₂z₂,
//! span(L₂) = N, the coordinates z₁ = P₁η evolve on their own and carry
//! every stage cost, so V_k(η + ν) = V_k(η) for ν ∈ N and the triggering
//! problem *is* the r-dimensional problem of z₁
//! ([`TriggerProblem::restricted`]): its cost and sends are those of every
//! policy that reads z₁ (all of the toolkit's do), exactly.
//!
//! The mse E Σ (1−δ_k) η_k'Eη_k also charges z₂, which no decision reads:
//! given z₁'s path, z₂ is a linear function of it plus Gaussian noise
//! independent of it,
//!
//! ```text
//! z₂' = A₂₁S ξ + A₂₂ z₂ + G ε + v,   ε = ξ' − Ãξ,   v ~ N(0, Q_v) ⟂ ε
//! ```
//!
//! (ξ the grid's whitened z₁, G = Cov(P₂w, ε)), so a forward pass of the
//! policy on the r-dimensional grid that carries, per node, the mass, the
//! mass-weighted first moment h and second moment T of z₂ gives the rest
//! of the mse: Σ_k Σ_i (1 − delivered_i)(2ξ_i'Ẽ₁₂h_i + tr(Ẽ₂₂T_i)).

use super::forward::{gaussian_masses, scatter};
use super::prepare::Prepared;
use super::unseen::Unseen;
use crate::bellman::Work;
use crate::error::{Result, SolverError};
use crate::grid::{Support, Whitening};
use crate::pool::Buffer;
use voi::linalg::{spd_inverse, sym_eig, symmetrize, to_row_major, Matrix};
use voi::problem::{StageWeights, TriggerProblem};

/// A direction of the whitened n-step window whose eigenvalue is below
/// this fraction of the largest is one no stage sees.
pub const UNSEEN_TOL: f64 = 1e-10;

/// The reduction of one problem: the problem of z₁ and the maps.
#[derive(Debug, Clone)]
pub(super) struct Reduction {
    /// The problem of z₁ = P₁η.
    pub(super) problem: TriggerProblem,
    full: TriggerProblem,
    p1: Matrix,
    l1: Matrix,
    p2: Matrix,
    l2: Matrix,
}

fn average_weight(problem: &TriggerProblem) -> Matrix {
    let n = problem.n();
    let mut s = Matrix::zeros(n, n);
    let count = match problem.weights() {
        StageWeights::Constant(m) => {
            s += m;
            1
        }
        StageWeights::Sequence(v) => {
            v.iter().for_each(|m| s += m);
            v.len()
        }
    };
    s * faer::Scale(1.0 / count.max(1) as f64)
}

/// The reduction of `problem`, if some direction is seen by no stage; an
/// error if no direction is seen at all (every M_k = 0).
pub(super) fn reduce(problem: &TriggerProblem) -> Result<Option<Reduction>> {
    let n = problem.n();
    if n > crate::grid::MAX_DIM {
        return Err(SolverError::DimensionTooLarge {
            dim: n,
            max: crate::grid::MAX_DIM,
        });
    }
    let wh = Whitening::new(problem.w())?;
    let (s, s_inv) = (&wh.s, &wh.s_inv);
    let a_t = s_inv * problem.a() * s;
    let mean = symmetrize(&(s.transpose() * average_weight(problem) * s));
    let window = super::prepare::window_weight(&a_t, &mean);
    let (vals, vecs) = sym_eig("window weight", &window)?;
    let vmax = vals[n - 1];
    if vmax <= 0.0 {
        return Err(SolverError::NothingSeen);
    }
    let unseen: Vec<usize> = (0..n).filter(|&i| vals[i] <= UNSEEN_TOL * vmax).collect();
    if unseen.is_empty() {
        return Ok(None);
    }
    let seen: Vec<usize> = (0..n).filter(|i| !unseen.contains(i)).collect();
    let cols = |idx: &[usize]| Matrix::from_fn(n, idx.len(), |i, j| vecs[(i, idx[j])]);
    let (v1, v2) = (cols(&seen), cols(&unseen));
    let (p1, l1) = (v1.transpose() * s_inv, s * &v1);
    let (p2, l2) = (v2.transpose() * s_inv, s * &v2);
    Ok(Some(Reduction {
        problem: problem.restricted(&p1, &l1),
        full: problem.clone(),
        p1,
        l1,
        p2,
        l2,
    }))
}

impl Reduction {
    /// Lifts the grids of the z₁-problem to the full problem: the
    /// whitening maps ξ ↔ η (η = L₁Sξ, ξ = S^{−1}P₁η) and the unseen
    /// coordinates' data.
    pub(super) fn lift(&self, prep: &mut Prepared) -> Result<()> {
        let r = self.p1.nrows();
        let n2 = self.p2.nrows();
        let (s, s_inv) = (prep.whitening.s.clone(), prep.whitening.s_inv.clone());
        let a = self.full.a();
        let w = self.full.w();
        let e = self.full.mse_weight();
        let a_t = &s_inv * self.problem.a() * &s;
        let pi = Matrix::from_fn(r, r, |i, j| {
            if i == j && prep.whitening.noisy[i] {
                1.0
            } else {
                0.0
            }
        });
        let a21 = &self.p2 * a * &self.l1;
        let a22 = &self.p2 * a * &self.l2;
        let cov_we = &self.p2 * w * self.p1.transpose() * s_inv.transpose();
        let g = &cov_we * &pi;
        let qv = symmetrize(&(&self.p2 * w * self.p2.transpose() - &g * &pi * g.transpose()));
        let d = &a21 * &s - &g * &a_t;
        let e12 = s.transpose() * self.l1.transpose() * e * &self.l2;
        let e22 = symmetrize(&(self.l2.transpose() * e * &self.l2));
        let init = match &prep.xi0_cov {
            None => None,
            Some(cov_xi) => {
                let sigma = self.full.eta0_cov();
                let cross = &self.p2 * sigma * self.p1.transpose() * s_inv.transpose();
                let b0 = &cross * spd_inverse("cov(ξ_0)", cov_xi)?;
                let resid = symmetrize(
                    &(&self.p2 * sigma * self.p2.transpose() - &b0 * cov_xi * b0.transpose()),
                );
                Some((to_row_major(&b0), to_row_major(&resid)))
            }
        };
        let lifted = &self.l1 * &s;
        prep.whitening = Whitening {
            s_inv: &s_inv * &self.p1,
            s: lifted,
            noisy: prep.whitening.noisy.clone(),
            strip: prep.whitening.strip.clone(),
        };
        prep.s_inv = to_row_major(&prep.whitening.s_inv);
        prep.unseen = Some(std::sync::Arc::new(Unseen {
            n: self.full.n(),
            n2,
            a22: to_row_major(&a22),
            d: to_row_major(&d),
            g: to_row_major(&g),
            qv: to_row_major(&qv),
            e12: to_row_major(&e12),
            e22: to_row_major(&e22),
            init,
        }));
        Ok(())
    }
}

/// The part of the mse that the unseen coordinates z₂ carry under the
/// decisions `decide(k, work)` (in `work.send`): the forward pass of the
/// module docs.
///
/// A node's mass stands for its hat function: where the decision switches
/// inside a cell along the last axis (at the crossing `locate(k, idx)` of
/// cell [idx, idx+1], as the backward evaluation finds it), the part of
/// the hat beyond the crossing takes the other decision, so the switching
/// surface is integrated to second order like the lumped projection
/// does, not snapped to the nodes.
pub(super) fn unseen_mse(
    par: crate::grid::Par,
    ws: &crate::pool::Workspace,
    prep: &Prepared,
    u: &Unseen,
    mut decide: impl FnMut(usize, &mut Work),
    mut locate: impl FnMut(usize, usize) -> f64,
) -> Result<f64> {
    let total = prep.grids[0].grid.total;
    let r = prep.dim();
    let n2 = u.n2;
    let keep = 1.0 - prep.loss;
    // Channels: mass, h (n2), T (n2×n2).
    let ch = 1 + n2 + n2 * n2;
    let mut p: Vec<Buffer> = (0..ch).map(|_| ws.zeros(total)).collect();
    let mut q: Vec<Buffer> = (0..ch).map(|_| ws.zeros(total)).collect();
    let mut scratch = ws.zeros(total);
    let mut w = Work::new(ws, total, false);
    match (&prep.xi0_cov, &u.init) {
        (Some(cov), Some((b0, resid))) => {
            let (mass, _) = gaussian_masses(ws, prep, cov)?;
            let sg = prep.grid(0);
            let mut m = vec![0.0; n2];
            for i in 0..total {
                let f = mass[i];
                p[0][i] = f;
                mat_vec_rm(b0, sg.point(i), &mut m);
                for a in 0..n2 {
                    p[1 + a][i] = f * m[a];
                    for b in 0..n2 {
                        p[1 + n2 + a * n2 + b][i] = f * (m[a] * m[b] + resid[a * n2 + b]);
                    }
                }
            }
        }
        _ => p[0][prep.grid(0).grid.centre()] = 1.0,
    }
    let mut mse = 0.0;
    let (mut y1, mut y2, mut vals) = (vec![0.0; n2], vec![0.0; n2 * n2], vec![0.0; ch]);
    let (mut dx, mut ah) = (vec![0.0; n2], vec![0.0; n2]);
    let (mut ex, mut qh) = (vec![0.0; n2], vec![0.0; n2]);
    let mut t = vec![0.0; total];
    let mut frac = vec![0.0; total];
    for k in 0..prep.stages {
        decide(k, &mut w);
        let sg = prep.grid(k);
        crate::grid::find_crossings(&sg.grid, &w.send, &mut t, |i| locate(k, i));
        send_fractions(&sg.grid, &w.send, &t, &mut frac);
        let last = k + 1 == prep.stages;
        for c in q.iter_mut() {
            c.iter_mut().for_each(|x| *x = 0.0);
        }
        let st = (!last).then(|| prep.stencil(k, par));
        let to = &prep.grid(k + 1).grid;
        let mut sent = 0.0;
        for i in 0..total {
            let f = p[0][i];
            if f == 0.0 {
                continue;
            }
            // The fraction not delivered: charged the stage's mse, and
            // moved on by the dynamics.
            let stay = 1.0 - keep * frac[i];
            sent += keep * frac[i] * f;
            if stay == 0.0 {
                continue;
            }
            let x = sg.point(i);
            let h = |a: usize| p[1 + a][i];
            let t = |a: usize, b: usize| p[1 + n2 + a * n2 + b][i];
            // 2ξ'Ẽ₁₂h + tr(Ẽ₂₂T).
            let mut c = 0.0;
            for a in 0..n2 {
                let xe: f64 = (0..r).map(|j| x[j] * u.e12[j * n2 + a]).sum();
                c += 2.0 * xe * h(a);
                for b in 0..n2 {
                    c += u.e22[a * n2 + b] * t(b, a);
                }
            }
            mse += stay * c;
            let Some(st) = &st else { continue };
            // y = A₂₂z₂ + Dξ: its mass-weighted moments at the source.
            mat_vec_rm(&u.d, x, &mut dx);
            for a in 0..n2 {
                ah[a] = (0..n2).map(|b| u.a22[a * n2 + b] * h(b)).sum();
                y1[a] = ah[a] + dx[a] * f;
            }
            for a in 0..n2 {
                for b in 0..n2 {
                    let mut att = 0.0;
                    for c1 in 0..n2 {
                        for c2 in 0..n2 {
                            att += u.a22[a * n2 + c1] * t(c1, c2) * u.a22[b * n2 + c2];
                        }
                    }
                    y2[a * n2 + b] = att + ah[a] * dx[b] + dx[a] * ah[b] + dx[a] * dx[b] * f;
                }
            }
            vals[0] = stay * f;
            for a in 0..n2 {
                vals[1 + a] = stay * y1[a];
            }
            for (v, y) in vals[1 + n2..].iter_mut().zip(&y2) {
                *v = stay * y;
            }
            scatter(st, to, r, i, &vals, &mut q);
        }
        if last {
            break;
        }
        q[0][to.centre()] += sent;
        let blur = &prep.grid(k + 1).blur;
        for c in q.iter_mut() {
            blur.apply_on(par, to, c, &mut scratch, &Support::All, false);
        }
        // z₂' = y + Gξ' + v at the destination.
        let sg1 = prep.grid(k + 1);
        for j in 0..total {
            let f = q[0][j];
            let x = sg1.point(j);
            mat_vec_rm(&u.g, x, &mut ex);
            for (a, h) in qh.iter_mut().enumerate() {
                *h = q[1 + a][j];
            }
            for a in 0..n2 {
                q[1 + a][j] += ex[a] * f;
            }
            for a in 0..n2 {
                for b in 0..n2 {
                    q[1 + n2 + a * n2 + b][j] +=
                        qh[a] * ex[b] + ex[a] * qh[b] + (ex[a] * ex[b] + u.qv[a * n2 + b]) * f;
                }
            }
        }
        std::mem::swap(&mut p, &mut q);
    }
    Ok(mse)
}

/// Per node, the fraction of its hat function on the send side: 1 or 0,
/// less (or plus) the hat's parts beyond the crossings of its two cells
/// along the last axis ((1−t)²/2 of the right cell, t²/2 of the left).
fn send_fractions(grid: &crate::grid::Grid, send: &[bool], t: &[f64], frac: &mut [f64]) {
    let nn = grid.nodes;
    for (i, f) in frac.iter_mut().enumerate() {
        let j = i % nn;
        let mut other = 0.0;
        if j + 1 < nn && send[i + 1] != send[i] {
            other += 0.5 * (1.0 - t[i]).powi(2);
        }
        if j > 0 && send[i - 1] != send[i] {
            other += 0.5 * t[i - 1].powi(2);
        }
        *f = if send[i] { 1.0 - other } else { other };
    }
}

/// y = Mx for a row-major M with `x.len()` columns and `y.len()` rows.
fn mat_vec_rm(m: &[f64], x: &[f64], y: &mut [f64]) {
    let c = x.len();
    for (i, yi) in y.iter_mut().enumerate() {
        *yi = (0..c).map(|j| m[i * c + j] * x[j]).sum();
    }
}
