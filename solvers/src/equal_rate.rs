//! Equal rate: a threshold rule's price θ′ at which its exact send rate is
//! a target rate (the optimum's at θ), and its lqg cost J there.
//!
//! A rule's rate falls as its θ′ rises. For a rule whose rate moves
//! continuously with θ′ (VoIP, valued on the comparison's own grids) θ′ is
//! found by the Illinois variant of regula falsi, each step one valuation
//! on the prepared grids, never a solve. For a rule whose rate moves in
//! steps (AoI, the age-optimal schedule: a schedule changes at discrete
//! θ′), bisection narrows θ′ to the step where the rate crosses the target
//! and the answer is the mixture of the two rules on either side of it
//! (one drawn per run, with the weight that meets the rate), whose cost is
//! exactly the weighted mean of theirs.
//!
//! Either way the result carries its two bracketing rules: a
//! [`RateMatch`] is exact for the mixture it describes, and its residual
//! (|rate − target|) is reported, not assumed.

use crate::age;
use crate::compare::{Comparison, PolicyId, Target};
use crate::dp::{self, SolveOptions};
use crate::error::{Result, SolverError};
use voi::policy::{Aoi, Voip};
use voi::Metrics;

/// One rule at a price θ′, valued exactly.
#[derive(Debug, Clone, Copy)]
pub struct Priced {
    pub theta: f64,
    pub metrics: Metrics,
}

/// A rule of one family matched to a target rate.
#[derive(Debug, Clone, Copy)]
pub struct RateMatch {
    pub policy: PolicyId,
    pub target_rate: f64,
    /// The rule whose rate is at or above the target (lower θ′) and the
    /// one at or below it (higher θ′).
    pub lo: Priced,
    pub hi: Priced,
    /// The weight of `lo` in the mixture (1 when `lo` alone meets the
    /// target to the tolerance, 0 when `hi` does).
    pub weight_lo: f64,
    /// Valuations the search took.
    pub evaluations: usize,
}

impl RateMatch {
    /// The mixture's send rate (the target, up to the residual).
    pub fn rate(&self) -> f64 {
        self.mix(|m| m.rate)
    }
    /// The mixture's lqg cost per step, J = Ψ − θ′·rate of each rule.
    pub fn lqg_cost(&self) -> f64 {
        self.mix(|m| m.lqg_cost)
    }
    pub fn mse(&self) -> f64 {
        self.mix(|m| m.mse)
    }
    /// |rate − target|.
    pub fn residual(&self) -> f64 {
        (self.rate() - self.target_rate).abs()
    }
    /// Whether one rule meets the target (no mixture).
    pub fn is_single(&self) -> bool {
        self.weight_lo == 0.0 || self.weight_lo == 1.0
    }
    /// The θ′ of the single rule, or of the step between the two.
    pub fn theta(&self) -> f64 {
        if self.weight_lo == 1.0 {
            self.lo.theta
        } else if self.weight_lo == 0.0 {
            self.hi.theta
        } else {
            0.5 * (self.lo.theta + self.hi.theta)
        }
    }
    fn mix(&self, f: impl Fn(&Metrics) -> f64) -> f64 {
        let w = self.weight_lo;
        if w == 1.0 {
            return f(&self.lo.metrics);
        }
        if w == 0.0 {
            return f(&self.hi.metrics);
        }
        w * f(&self.lo.metrics) + (1.0 - w) * f(&self.hi.metrics)
    }
}

/// Relative rate tolerance at which a continuous rule counts as matched.
pub const RATE_TOL: f64 = 1e-4;

/// The rule of `policy` (VoIP, AoI or age-optimal) whose exact rate is
/// `target_rate`, searched from θ′ = 0 up: VoIP valued on the grids of
/// `cmp` (which must hold a solve), the schedule rules by the exact
/// schedule recursion. `start` is a θ′ whose rule is known (the
/// comparison's θ and its figures) and seeds the bracket. None when no θ′
/// reaches the rate (the rule sends less than the target even at θ′ = 0).
pub fn match_rate(
    target: &Target,
    cmp: &Comparison,
    policy: PolicyId,
    target_rate: f64,
    opts: &SolveOptions,
) -> Result<Option<RateMatch>> {
    let tp = target.trigger();
    let prep = match policy {
        PolicyId::Voip => Some(
            cmp.solution
                .as_ref()
                .ok_or_else(|| {
                    SolverError::from(voi::Error::param(
                        "comparison",
                        "without a solve",
                        "VoIP at equal rate is valued on the solve's grids",
                    ))
                })?
                .prep
                .clone(),
        ),
        PolicyId::Aoi | PolicyId::AgeOptimal => None,
        other => {
            return Err(voi::Error::param(
                "policy",
                other.name(),
                "has no price to match a rate with (voip, aoi, age_optimal)",
            )
            .into())
        }
    };
    let count = std::cell::Cell::new(0usize);
    let value = |theta: f64| -> Result<Priced> {
        opts.check_cancel()?;
        count.set(count.get() + 1);
        let ev = match policy {
            // The first two probes read the rate alone (about 60 % of the
            // work on a graded 4-D grid); the later ones, usually the last,
            // and the rules the search ends on are valued whole (`full`).
            PolicyId::Voip => {
                let rule = Voip::new(tp, theta)?;
                let p = prep.as_ref().expect("prepared for VoIP");
                if count.get() <= 2 {
                    crate::evaluation::Evaluation {
                        cost: f64::NAN,
                        sends: dp::evaluate_sends(p, theta, &rule, opts)?,
                        mse_part: f64::NAN,
                    }
                } else {
                    dp::evaluate_prepared(p, theta, &rule, opts)?
                }
            }
            PolicyId::Aoi => age::evaluate_schedule(tp, theta, &Aoi::new(tp, theta)?)?,
            _ => age::age_optimal(tp, theta)?.0,
        };
        Ok(Priced {
            theta,
            metrics: target.metrics(theta, &ev),
        })
    };
    // A rule's whole figures (the search's VoIP values carry the rate
    // alone).
    let full = |p: Priced| -> Result<Priced> {
        if p.metrics.lqg_cost.is_finite() {
            return Ok(p);
        }
        count.set(count.get() + 1);
        let rule = Voip::new(tp, p.theta)?;
        let prep = prep.as_ref().expect("prepared for VoIP");
        let ev = dp::evaluate_prepared(prep, p.theta, &rule, opts)?;
        Ok(Priced {
            theta: p.theta,
            metrics: target.metrics(p.theta, &ev),
        })
    };
    let known = cmp.metrics(policy).map(|m| Priced {
        theta: cmp.theta,
        metrics: m,
    });
    let tol = RATE_TOL * target_rate.max(f64::MIN_POSITIVE);
    let single = |p: Priced| -> Result<RateMatch> {
        let p = full(p)?;
        Ok(RateMatch {
            policy,
            target_rate,
            lo: p,
            hi: p,
            weight_lo: 1.0,
            evaluations: count.get(),
        })
    };
    let close = |p: &Priced| (p.metrics.rate - target_rate).abs() <= tol;
    // From the known rule at θ (the comparison's, when it holds it),
    // walk θ′ by the power law a rate roughly follows (rate ∝ θ′^−½, and
    // at least a factor 1.5 a step) until the target is bracketed: lo
    // sends more than the target, hi less.
    let start = match known {
        Some(k) if k.theta > 0.0 => k,
        _ => value(cmp.theta.max(f64::MIN_POSITIVE))?,
    };
    if close(&start) {
        return Ok(Some(single(start)?));
    }
    let guess = |p: &Priced| p.theta * (p.metrics.rate / target_rate).powi(2);
    let (mut lo, mut hi);
    if start.metrics.rate > target_rate {
        lo = start;
        loop {
            if count.get() > 60 {
                return Ok(None);
            }
            // A definite weight's box, sized for the comparison's θ, may
            // not hold a much larger θ′: then the rate is out of reach.
            let p = match value(guess(&lo).max(1.5 * lo.theta)) {
                Err(SolverError::BoxTooSmall { .. }) => return Ok(None),
                other => other?,
            };
            if close(&p) {
                return Ok(Some(single(p)?));
            }
            if p.metrics.rate < target_rate {
                hi = p;
                break;
            }
            lo = p;
        }
    } else {
        hi = start;
        loop {
            let t = guess(&hi).min(hi.theta / 1.5);
            // Down to θ′ = 0 (the rule's largest rate) at the last.
            let t = if t < 1e-12 * cmp.theta.max(f64::MIN_POSITIVE) {
                0.0
            } else {
                t
            };
            let p = value(t)?;
            if close(&p) {
                return Ok(Some(single(p)?));
            }
            if p.metrics.rate > target_rate {
                lo = p;
                break;
            }
            if t == 0.0 {
                return Ok(None);
            }
            hi = p;
        }
    }
    // In ln θ′ and ln rate (nearly linear) while lo.θ′ > 0: Illinois steps
    // for a continuous rate, bisection for a stepped one.
    let logs = lo.theta > 0.0;
    let x = |t: f64| if logs { t.ln() } else { t };
    let from_x = |v: f64| if logs { v.exp() } else { v };
    let y = |p: &Priced| p.metrics.rate.ln() - target_rate.ln();
    let continuous = policy == PolicyId::Voip;
    let (mut flo, mut fhi) = (y(&lo), y(&hi));
    let mut kept = 0i8;
    for _ in 0..200 {
        let (xl, xh) = (x(lo.theta), x(hi.theta));
        if hi.theta - lo.theta <= 1e-10 * hi.theta {
            break;
        }
        let mid = 0.5 * (xl + xh);
        let xn = if continuous {
            let s = xh - fhi * (xh - xl) / (fhi - flo);
            if s.is_finite() && s > xl && s < xh {
                s
            } else {
                mid
            }
        } else {
            mid
        };
        let p = value(from_x(xn))?;
        if close(&p) {
            return Ok(Some(single(p)?));
        }
        let f = y(&p);
        if f > 0.0 {
            lo = p;
            flo = f;
            if kept == 1 {
                fhi *= 0.5;
            }
            kept = 1;
        } else {
            hi = p;
            fhi = f;
            if kept == -1 {
                flo *= 0.5;
            }
            kept = -1;
        }
    }
    // The rate steps over the target between lo and hi: their mixture.
    let (rl, rh) = (lo.metrics.rate, hi.metrics.rate);
    let weight_lo = ((target_rate - rh) / (rl - rh)).clamp(0.0, 1.0);
    let (lo, hi) = (full(lo)?, full(hi)?);
    Ok(Some(RateMatch {
        policy,
        target_rate,
        lo,
        hi,
        weight_lo,
        evaluations: count.get(),
    }))
}
