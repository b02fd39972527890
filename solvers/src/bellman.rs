//! The expectation half of the Bellman recursion on the grid (MODEL.md §5,
//! §7), the one operator that backward induction ([`crate::dp::solve`]),
//! the exact evaluation of a fixed policy ([`crate::dp::evaluate_prepared`],
//! T_σ) and relative value iteration ([`crate::stationary`]) share.
//!
//! A stage's value at the nodes is V = σ + (1 − δ)·D, σ the value of
//! sending and D = (value if not sent) − σ, with δ the decision of the
//! optimum (T) or of the policy being valued (T_σ). Its expectation one
//! step earlier is
//!
//! ```text
//! G(y) = E V(y + w) = σ + blur[ lumped (1 − δ)·D ](y)
//! ```
//!
//! where the lumped projection integrates (1 − δ)·D over each cell along
//! the last axis with the switching surface at the crossings t (so the
//! jump of V there is integrated to second order), and the blur is the
//! separable Gaussian of the whitened noise. Under acknowledged loss p a
//! failed send keeps the error, which adds a smooth part projected over
//! whole cells ([`Lossy`]; docs/channel.md). The caller adds σ (it knows
//! the far value and, for the optimum, a lower bound on G).

use crate::error::{Result, SolverError};
use crate::grid::{fill_nodes, lumped_last_axis, StageGrid, Support};
use voi::linalg::quad_form;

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
    pub t: Vec<f64>,
    blur: Vec<f64>,
    /// Under loss: e, its projection, and an all-false send table (e is
    /// projected over whole cells).
    e: Vec<f64>,
    e_lumped: Vec<f64>,
    none: Vec<bool>,
}

impl Scratch {
    pub(crate) fn new(total: usize, lossy: bool) -> Scratch {
        let extra = if lossy { total } else { 0 };
        Scratch {
            t: vec![0.0; total],
            blur: vec![0.0; total],
            e: vec![0.0; extra],
            e_lumped: vec![0.0; extra],
            none: vec![false; extra],
        }
    }
}

/// blur[lumped (1 − δ)·D (+ the loss part)] into `out`: the expectation of
/// the stage's value less σ. `d`, `send` and the crossings `s.t` describe
/// the decision; `support` bounds where the lumped values can be non-zero
/// (lines outside are not transformed); `even` projects and blurs half the
/// lines of an even table and mirrors the rest.
#[allow(clippy::too_many_arguments)]
pub(crate) fn expectation(
    sg: &StageGrid,
    d: &[f64],
    send: &[bool],
    even: bool,
    lossy: Option<Lossy>,
    support: &Support,
    s: &mut Scratch,
    out: &mut [f64],
) {
    lumped_last_axis(&sg.grid, d, send, &s.t, out, even);
    if let Some(l) = lossy {
        fill_nodes(&mut s.e, |idx| {
            l.p * (d[idx] - quad_form(l.q, sg.point(idx)) + l.vmax - l.far)
        });
        lumped_last_axis(&sg.grid, &s.e, &s.none, &s.t, &mut s.e_lumped, false);
        let keep = 1.0 - l.p;
        for (x, &e) in out.iter_mut().zip(s.e_lumped.iter()) {
            *x = keep * *x + e;
        }
    }
    sg.blur.apply_on(&sg.grid, out, &mut s.blur, support, even);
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
