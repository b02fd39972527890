//! Triggering policies (MODEL.md §6) behind one trait.
//!
//! A policy sees what the sensor knows at step k: the step, its own error
//! η_k (it knows every x and u), and the time since its last send. It
//! returns a score — its "value of information" — and sends iff the score
//! is positive. Policies are immutable and `Sync`, so one instance serves
//! every Monte Carlo thread; the exact-VoI policy of the solver crate
//! implements the same trait.

use crate::error::{Error, Result};
use crate::linalg::{quad_form, to_row_major, trace_prod, Matrix};
use crate::problem::TriggerProblem;

/// What the sensor knows at step k.
#[derive(Debug, Clone, Copy)]
pub struct SensorView<'a> {
    /// Step k (decisions are asked for k = 0..K−1 only).
    pub k: usize,
    /// Sensor-side error η_k (empty when the caller evaluates a
    /// schedule-only policy without a state).
    pub eta: &'a [f64],
    /// Steps since the sensor's error last restarted (`Some(a)`: at k − a):
    /// its last send, or on a lossy channel with acknowledgements its last
    /// delivered send; `None` if it has not restarted yet.
    pub since_send: Option<usize>,
}

/// What a policy's decision depends on; the exact evaluator of the solver
/// crate picks its recursion from this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolicyKind {
    /// A function of (k, η_k).
    StateFeedback,
    /// A function of (k, send history) only.
    ScheduleOnly,
}

/// A sensor-side triggering rule.
pub trait Policy: Send + Sync {
    /// Short name, e.g. `voip`.
    fn name(&self) -> String;
    /// What the decision depends on.
    fn kind(&self) -> PolicyKind;
    /// The policy's score at this step; the sensor sends iff it is > 0.
    fn value(&self, view: &SensorView) -> f64;
    /// The decision δ_k.
    fn decide(&self, view: &SensorView) -> bool {
        self.value(view) > 0.0
    }
}

/// The rule for every θ a user gives an analysis (a solve with its
/// report, a comparison, a simulation, a study, Python): finite and ≥ 0.
/// θ is the price of one transmission; θ = 0 (free transmissions) is
/// allowed: the optimum then sends at every stage and the cost is that of
/// the delayed LQG loop with every state delivered (MODEL.md §8's always
/// send with no price). A negative θ would pay for every send and report
/// negative costs.
pub fn check_theta(theta: f64) -> Result<()> {
    check_real_theta(theta)?;
    if theta < 0.0 {
        return Err(Error::param(
            "theta",
            theta,
            "must be ≥ 0 (it is the price of one transmission; θ = 0, free transmissions, is allowed: the optimum then sends at every stage)",
        ));
    }
    Ok(())
}

/// The rule for a list of θ a user gives: every one by [`check_theta`],
/// and none twice (each θ is one result; a repeat would be computed and
/// written twice under one name).
pub fn check_thetas(thetas: &[f64]) -> Result<()> {
    for (i, &t) in thetas.iter().enumerate() {
        check_theta(t)?;
        if let Some(j) = thetas[..i].iter().position(|&s| s == t) {
            return Err(Error::param(
                "theta",
                t,
                &format!(
                    "given twice (entries {} and {} of the list); give each θ once",
                    j + 1,
                    i + 1
                ),
            ));
        }
    }
    Ok(())
}

/// The rule of the operators (the Bellman and policy recursions, the
/// policies' rules, the Monte Carlo engine): any finite θ. They are
/// defined for every real price, and θ < 0 is one of MODEL.md §8's
/// oracles (always send: V_k ≡ (K − k)θ); what a user asks for goes
/// through [`check_theta`].
pub fn check_real_theta(theta: f64) -> Result<()> {
    if !theta.is_finite() {
        return Err(Error::param("theta", theta, "must be a finite number"));
    }
    Ok(())
}

/// Sends at every step.
#[derive(Debug, Clone, Copy)]
pub struct Always;
impl Policy for Always {
    fn name(&self) -> String {
        "always".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::ScheduleOnly
    }
    fn value(&self, _: &SensorView) -> f64 {
        1.0
    }
}

/// Never sends.
#[derive(Debug, Clone, Copy)]
pub struct Never;
impl Policy for Never {
    fn name(&self) -> String {
        "never".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::ScheduleOnly
    }
    fn value(&self, _: &SensorView) -> f64 {
        -1.0
    }
}

/// Sends iff k ≡ offset (mod period).
#[derive(Debug, Clone, Copy)]
pub struct Periodic {
    pub period: usize,
    pub offset: usize,
}
impl Periodic {
    /// Validated constructor: period ≥ 1, offset < period.
    pub fn new(period: usize, offset: usize) -> Result<Periodic> {
        if period == 0 {
            return Err(Error::param("period", period, "must be at least 1"));
        }
        if offset >= period {
            return Err(Error::param(
                "offset",
                offset,
                &format!("must be smaller than the period ({period})"),
            ));
        }
        Ok(Periodic { period, offset })
    }
}
impl Policy for Periodic {
    fn name(&self) -> String {
        "periodic".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::ScheduleOnly
    }
    fn value(&self, v: &SensorView) -> f64 {
        if v.k % self.period == self.offset {
            1.0
        } else {
            -1.0
        }
    }
}

/// Row-major stage weights M_k for k = 0..K−1.
fn weights_row_major(p: &TriggerProblem) -> Vec<Vec<f64>> {
    (0..p.stages).map(|k| to_row_major(p.m(k))).collect()
}

/// The VoI proxy of the paper: ρ_k := 0, send iff η_k'M_kη_k > θ, on every
/// channel (`voip`). [`Voip::loss_aware`] is the variant that discounts an
/// attempt by its delivery probability (`voip_loss_aware`).
#[derive(Debug, Clone)]
pub struct Voip {
    pub theta: f64,
    m: Vec<Vec<f64>>,
    /// 1 for the paper's rule; 1 − p for the loss-aware variant.
    delivery: f64,
    loss_aware: bool,
    /// The tuned proxy: the threshold is its own θ′, not the price.
    tuned: bool,
}
impl Voip {
    /// The paper's rule: send iff η_k'M_kη_k > θ (whatever the channel).
    pub fn new(problem: &TriggerProblem, theta: f64) -> Result<Voip> {
        check_real_theta(theta)?;
        Ok(Voip {
            theta,
            m: weights_row_major(problem),
            delivery: 1.0,
            loss_aware: false,
            tuned: false,
        })
    }
    /// The loss-aware variant under acknowledged loss p: send iff
    /// (1 − p)·η_k'M_kη_k > θ, the expected gain of an attempt
    /// (docs/channel.md); the paper's rule when p = 0, under its own name.
    pub fn loss_aware(problem: &TriggerProblem, theta: f64) -> Result<Voip> {
        check_real_theta(theta)?;
        crate::problem::check_loss(problem.loss)?;
        Ok(Voip {
            theta,
            m: weights_row_major(problem),
            delivery: 1.0 - problem.loss,
            loss_aware: true,
            tuned: false,
        })
    }
    /// The tuned proxy (MODEL.md §10): the paper's rule with its own
    /// threshold θ′ (send iff η_k'M_kη_k > θ′; the price θ charged per send
    /// is the caller's), named `voip_tuned`.
    pub fn tuned(problem: &TriggerProblem, threshold: f64) -> Result<Voip> {
        Ok(Voip {
            tuned: true,
            ..Voip::new(problem, threshold)?
        })
    }
}
impl Policy for Voip {
    fn name(&self) -> String {
        if self.tuned {
            "voip_tuned".into()
        } else if self.loss_aware {
            "voip_loss_aware".into()
        } else {
            "voip".into()
        }
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::StateFeedback
    }
    /// Past the stages of the problem it was built on (a channel whose
    /// shortest delay leaves more stages than the configured delay, e.g.
    /// the paper's rule under a random delay) the rule keeps its last
    /// weight.
    fn value(&self, v: &SensorView) -> f64 {
        let m = &self.m[v.k.min(self.m.len() - 1)];
        self.delivery * quad_form(m, v.eta) - self.theta
    }
}

/// AoI-based rule (Soleymani, Baras, Hirche 2021): the error replaced by
/// its covariance given the schedule, send iff tr(M_k C_k) > θ (with an
/// acknowledged loss probability p: iff (1 − p)·tr(M_k C_k) > θ, C_k then
/// the covariance given the deliveries).
#[derive(Debug, Clone)]
pub struct Aoi {
    pub theta: f64,
    /// 1 − p.
    delivery: f64,
    /// tr(M_k Σ_a) indexed [k][a] for a = 1..=k.
    after_send: Vec<Vec<f64>>,
    /// tr(M_k (A^k R0 A^k' + Σ_k)).
    never: Vec<f64>,
}
impl Aoi {
    pub fn new(problem: &TriggerProblem, theta: f64) -> Result<Aoi> {
        check_real_theta(theta)?;
        crate::problem::check_loss(problem.loss)?;
        let table = AgeCostTable::new(problem, |k| problem.m(k).clone());
        Ok(Aoi {
            theta,
            delivery: 1.0 - problem.loss,
            after_send: table.after_send,
            never: table.never,
        })
    }
}
impl Policy for Aoi {
    fn name(&self) -> String {
        "aoi".into()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::ScheduleOnly
    }
    fn value(&self, v: &SensorView) -> f64 {
        let c = match v.since_send {
            Some(a) => self.after_send[v.k][a],
            None => self.never[v.k],
        };
        self.delivery * c - self.theta
    }
}

/// tr(E_k C) for every schedule state: `after_send[k][a]` = tr(E_k Σ_a)
/// (a = 1..=k, index 0 unused) and `never[k]` = tr(E_k (A^kR0A^k' + Σ_k)),
/// where E_k is a per-stage weight. This is the expected stage cost of not
/// sending given only the schedule.
#[derive(Debug, Clone)]
pub struct AgeCostTable {
    pub after_send: Vec<Vec<f64>>,
    pub never: Vec<f64>,
}
impl AgeCostTable {
    pub fn new(problem: &TriggerProblem, weight: impl Fn(usize) -> Matrix) -> AgeCostTable {
        let k_stages = problem.stages;
        let sig = problem.sigmas(k_stages);
        let nev = problem.never_sent_covariances();
        let mut after_send = Vec::with_capacity(k_stages);
        let mut never = Vec::with_capacity(k_stages);
        for k in 0..k_stages {
            let e = weight(k);
            let mut row = vec![0.0; k + 1];
            for (a, r) in row.iter_mut().enumerate().skip(1) {
                *r = trace_prod(&e, &sig[a]);
            }
            after_send.push(row);
            never.push(trace_prod(&e, &nev[k]));
        }
        AgeCostTable { after_send, never }
    }
}
