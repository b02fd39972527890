//! The tuned proxy (MODEL.md §10): the paper's rule with its own
//! threshold, send iff η'M_kη > θ′, charged θ per send, θ′ chosen to
//! minimise its own exact cost Ψ(θ′; θ).
//!
//! Most of VoIP's gap is its threshold: the rule's no-send region is
//! sized for a price θ as if no later stage paid for the error, so it
//! sends too rarely. Lowering θ′ trades sends for a smaller error. The
//! search runs on r = θ′/θ ∈ [[`MIN_RATIO`], 1]: a scan at r = 1, ½, ¼, …
//! (r = 1 is VoIP itself, so the tuned rule never costs more than VoIP on
//! the same grid), then a golden-section refinement in log r around the
//! best scanned point until the bracket is narrower than
//! [`RESOLUTION`] (a factor in θ′). Every probe is one exact valuation
//! ([`dp::evaluate_prepared`]) on the comparison's own grids: θ′ ≤ θ
//! shrinks the no-send region, so the boxes sized for θ hold it.

use crate::dp::{self, Prepared, SolveOptions};
use crate::error::Result;
use crate::evaluation::Evaluation;
use voi::policy::Voip;
use voi::problem::TriggerProblem;

/// The smallest θ′/θ searched.
pub const MIN_RATIO: f64 = 1.0 / 64.0;

/// The search ends when its bracket on θ′ spans less than this factor.
pub const RESOLUTION: f64 = 1.1;

/// The trials of each probe of the tuned proxy's Monte Carlo search
/// beyond the grid ([`tune_mc`]).
pub const TUNE_TRIALS: usize = 4000;

/// The search's seed is the run's with these bits flipped, so that the run
/// values the rule on other noise paths than those it was chosen on.
pub const TUNE_SEED: u64 = 0x9E37_79B9_7F4A_7C15;

/// What the tuned proxy is and how θ′ was found, in words (for records).
pub const WHAT: &str = "send iff eta'M_k eta > theta' (charged theta per send), theta' <= theta minimising its own exact cost on the optimum's grids: a scan of theta'/theta = 1, 1/2, ..., 1/64 and a golden-section search in log theta' to the bracket (MODEL.md section 10)";

/// What the search for θ′ found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Search {
    /// θ′, the rule's threshold.
    pub threshold: f64,
    /// The bracket [θ′_lo, θ′_hi] of the last step around the minimiser
    /// (its width, at most a factor [`RESOLUTION`], is the search's
    /// resolution).
    pub bracket: (f64, f64),
    /// Valuations the search took.
    pub evaluations: usize,
}

/// The tuned proxy at a price θ.
#[derive(Debug, Clone)]
pub struct Tuned {
    pub search: Search,
    /// The exact valuation of the rule at θ′, charged θ.
    pub evaluation: Evaluation,
    /// The rule.
    pub rule: Voip,
}

/// Searches θ′ for the tuned proxy at price θ > 0 on prepared grids
/// (`voip`: VoIP's own valuation at θ on them, if known, spares a probe).
/// At θ ≤ 0 every rule sends at every node worth it and θ′ = θ.
pub fn tune(
    problem: &TriggerProblem,
    prep: &Prepared,
    theta: f64,
    voip: Option<Evaluation>,
    opts: &SolveOptions,
) -> Result<Tuned> {
    let mut count = 0usize;
    let value = |ratio: f64| -> Result<(f64, (Evaluation, Voip))> {
        opts.check_cancel()?;
        let rule = Voip::tuned(problem, theta * ratio)?;
        let ev = match voip {
            Some(ev) if ratio == 1.0 => ev,
            _ => {
                count += 1;
                dp::evaluate_prepared(prep, theta, &rule, opts)?
            }
        };
        Ok((ev.cost, (ev, rule)))
    };
    let m = minimise(theta, value)?;
    let search = m.search(theta, count);
    let (evaluation, rule) = m.best;
    Ok(Tuned {
        search,
        evaluation,
        rule,
    })
}

/// The tuned proxy of a plant found by Monte Carlo, for plants beyond the
/// grid: each probe the rule's mean total cost over the same `cfg.trials`
/// trials (common random numbers: one seed for every θ′, so the search
/// compares θ′ on the same noise paths and sees a smooth objective).
#[derive(Debug, Clone)]
pub struct TunedMc {
    pub search: Search,
    /// The Monte Carlo of the rule found (the search's own trials: its
    /// mean is biased low by the selection; value the rule afresh, with
    /// another seed, to report its cost).
    pub report: voi::montecarlo::PolicyReport,
    pub rule: Voip,
}

/// [`TunedMc`] at price θ on `ncs` over `channel`.
pub fn tune_mc(
    ncs: &voi::NcsProblem,
    theta: f64,
    channel: &voi::montecarlo::Channel,
    cfg: &voi::montecarlo::McConfig,
    cancel: &std::sync::atomic::AtomicBool,
) -> Result<TunedMc> {
    let mut count = 0usize;
    let value = |ratio: f64| -> Result<(f64, (voi::montecarlo::PolicyReport, Voip))> {
        let rule = Voip::tuned(&ncs.trigger, theta * ratio)?;
        count += 1;
        let entries = [voi::montecarlo::Entry {
            policy: &rule,
            theta,
        }];
        let res = voi::montecarlo::run_with_channel(ncs, &entries, cfg, channel, cancel)?;
        let rep = res.reports[0].clone();
        Ok((rep.total_cost.mean, (rep, rule)))
    };
    let m = minimise(theta, value)?;
    let search = m.search(theta, count);
    let (report, rule) = m.best;
    Ok(TunedMc {
        search,
        report,
        rule,
    })
}

/// [`TunedMc`]'s search on the triggering problem itself (the
/// Rao–Blackwellised Monte Carlo of [`voi::montecarlo::trigger`], lossless
/// or acknowledged loss): each probe the rule's mean total over the same
/// `cfg.trials` trials. Returns the search and the rule.
pub fn tune_trigger_mc(
    problem: &TriggerProblem,
    theta: f64,
    cfg: &voi::montecarlo::McConfig,
    cancel: &std::sync::atomic::AtomicBool,
) -> Result<TunedRule> {
    let mut count = 0usize;
    let value = |ratio: f64| -> Result<(f64, Voip)> {
        let rule = Voip::tuned(problem, theta * ratio)?;
        count += 1;
        let entries = [voi::montecarlo::Entry {
            policy: &rule,
            theta,
        }];
        let run = voi::montecarlo::trigger::run(problem, &entries, cfg, cancel)?;
        Ok((run.estimate(0, |t| t[0]).mean, rule))
    };
    let m = minimise(theta, value)?;
    Ok(TunedRule {
        search: m.search(theta, count),
        rule: m.best,
    })
}

/// A tuned rule and its search (the rule's cost is valued elsewhere).
#[derive(Debug, Clone)]
pub struct TunedRule {
    pub search: Search,
    pub rule: Voip,
}

/// What [`minimise`] found: the best ratio r = θ′/θ, what its probe
/// returned, and the last bracket on r.
struct Minimum<T> {
    ratio: f64,
    best: T,
    bracket: (f64, f64),
}

impl<T> Minimum<T> {
    /// The [`Search`] at price θ, after `evaluations` valuations.
    fn search(&self, theta: f64, evaluations: usize) -> Search {
        Search {
            threshold: theta * self.ratio,
            bracket: (theta * self.bracket.0, theta * self.bracket.1),
            evaluations,
        }
    }
}

/// The search of the module's doc on r = θ′/θ: `value(r)` returns the
/// cost of the rule at θ′ = rθ and what to keep of it. At θ ≤ 0 only
/// r = 1 is probed.
fn minimise<T: Clone>(
    theta: f64,
    mut value: impl FnMut(f64) -> Result<(f64, T)>,
) -> Result<Minimum<T>> {
    let (c1, t1) = value(1.0)?;
    if theta <= 0.0 {
        return Ok(Minimum {
            ratio: 1.0,
            best: t1,
            bracket: (1.0, 1.0),
        });
    }
    // The scan: r = 1, 1/2, …, MIN_RATIO; the best, with its neighbours.
    let mut scan: Vec<(f64, f64, T)> = vec![(1.0, c1, t1)];
    let mut r = 0.5;
    while r >= MIN_RATIO {
        let (c, t) = value(r)?;
        scan.push((r, c, t));
        r *= 0.5;
    }
    let best = (0..scan.len())
        .min_by(|&a, &b| scan[a].1.total_cmp(&scan[b].1))
        .expect("the scan has points");
    let (r_best, c_best, t_best) = scan[best].clone();
    // Golden section in x = ln r between the neighbours of the best.
    let mut lo = scan.get(best + 1).map_or(r_best, |p| p.0).ln();
    let mut hi = if best == 0 {
        0.0
    } else {
        scan[best - 1].0.ln()
    };
    let mut best = (r_best, c_best, t_best);
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut a = hi - phi * (hi - lo);
    let mut b = lo + phi * (hi - lo);
    let (mut fa, mut fb) = (value(a.exp())?, value(b.exp())?);
    let keep = |best: &mut (f64, f64, T), x: f64, f: &(f64, T)| {
        if f.0 < best.1 {
            *best = (x.exp(), f.0, f.1.clone());
        }
    };
    while hi - lo > RESOLUTION.ln() {
        if fa.0 <= fb.0 {
            hi = b;
            b = a;
            fb = fa;
            a = hi - phi * (hi - lo);
            fa = value(a.exp())?;
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + phi * (hi - lo);
            fb = value(b.exp())?;
        }
        keep(&mut best, a, &fa);
        keep(&mut best, b, &fb);
    }
    keep(&mut best, a, &fa);
    keep(&mut best, b, &fb);
    Ok(Minimum {
        ratio: best.0,
        best: best.2,
        bracket: (lo.exp(), hi.exp()),
    })
}
