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
use crate::grid::StageGrid;
use crate::grid::MAX_DIM;
use crate::pool::Buffer;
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
    // η's dimension: S is n×d (n > d when some directions no stage sees).
    let n = s.len() / d;
    let x0 = sg.point(idx);
    let h = sg
        .grid
        .cell_width(d - 1, (idx / sg.grid.stride[d - 1]) % sg.grid.nodes);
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
    let mut ev = backward_evaluation(prep, theta, &decisions, opts)?;
    if let Some(u) = &prep.unseen {
        let s = to_row_major(&prep.whitening.s);
        let mut eta = vec![0.0; prep.state_dim()];
        let keep = 1.0 - prep.loss;
        let policy = decisions.policy();
        ev.mse_part += super::reduce::unseen_mse(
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

fn backward_evaluation(
    prep: &Prepared,
    theta: f64,
    decisions: &Decisions,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    let policy = decisions.policy();
    let total = prep.grids[0].grid.total;
    let d = prep.dim();
    let s = to_row_major(&prep.whitening.s);
    let mut g: [Buffer; 3] = std::array::from_fn(|_| Buffer::zeros(total));
    let mut far = [0.0f64; 3];
    let mut dv: [Buffer; 3] = std::array::from_fn(|_| Buffer::zeros(total));
    let loss = prep.loss;
    let keep = 1.0 - loss;
    let mut w = Work::new(total, loss > 0.0);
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
        let st = prep.stencil(k);
        let step = prep.step(k, &st);
        let sg = step.sg;
        let (qc, qe) = (prep.quad(0, k), prep.quad(1, k));
        let c1 = step.to.centre();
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
                    floor_of(next.g, next.far, step.to.dim, step.to.curvature_ratio())
                } else {
                    f64::NEG_INFINITY
                };
                differences(&step, qc, next, vmax, floor, &mut w);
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
        {
            let [g0, g1, g2] = &g;
            let [d0, d1, d2] = &mut dv;
            let need = if loss == 0.0 && k > 0 {
                needed_nodes(&sg.grid, &w.send, &mut need_buf);
                Some(&need_buf[..])
            } else {
                None
            };
            policy_differences(&step, [qc, qe], [g0, g1, g2], far, sv, need, [d0, d1, d2]);
        }
        if k == 0 {
            let c = sg.grid.centre();
            for f in 0..3 {
                at0[f] = tr1[f] + sv[f] + if w.send[c] { loss * dv[f][c] } else { dv[f][c] };
            }
            break;
        }
        crate::grid::find_crossings_par(&sg.grid, &w.send, &mut w.s.t, |i| {
            policy_crossing(sg, &s, policy, k, i)
        });
        let support = if loss == 0.0 {
            crate::grid::no_send_support(&sg.grid, &w.send)
        } else {
            crate::grid::Support::All
        };
        for f in 0..3 {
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
            expectation(
                sg, &dv[f], &w.send, false, lossy, &support, &mut w.s, &mut g[f],
            );
            g[f].iter_mut().for_each(|x| *x += offset);
            far[f] = offset;
        }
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
/// [`Solution::box_mass`]'s `total`.
pub fn policy_box_mass(prep: &Prepared, policy: &dyn Policy) -> Result<f64> {
    let s = to_row_major(&prep.whitening.s);
    let mut eta = vec![0.0; prep.state_dim()];
    let vmax = vec![0.0; prep.stages + 1];
    let mass = super::forward::forward_mass(
        prep,
        &vmax,
        prep.margin,
        |k, w| node_decisions(prep, &s, policy, k, &mut eta, &mut w.send),
        |_, _| {},
    )?;
    Ok(mass.total)
}
