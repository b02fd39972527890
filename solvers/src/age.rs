//! Policies that see only the schedule (MODEL.md §6): exact evaluation of
//! any schedule-only rule, and the age-optimal policy by a DP over the
//! discrete age.
//!
//! Given only the send times, η_k is zero-mean with covariance Σ_a after a
//! send a steps ago, or A^k Cov(η_0) A^k' + Σ_k if the sensor never sent; so
//! the expected stage cost of not sending is tr(M_k C), and a deterministic
//! rule produces one deterministic schedule whose expected cost is a sum.
//!
//! Under acknowledged loss p > 0 (docs/channel.md) the age is the time
//! since the last *delivery*, a Markov chain: a send moves it to 1 with
//! probability 1 − p; the evaluation propagates its distribution forward
//! and the age-optimal DP takes the expectation over the delivery, both
//! still exact.

use crate::error::{Result, SolverError};
use crate::evaluation::Evaluation;
use voi::policy::{AgeCostTable, Policy, PolicyKind, SensorView};
use voi::problem::TriggerProblem;

/// Tables of tr(M_k C) and tr(E C) over schedule states.
struct Tables {
    cost: AgeCostTable,
    mse: AgeCostTable,
}

impl Tables {
    fn new(problem: &TriggerProblem) -> Tables {
        Tables {
            cost: AgeCostTable::new(problem, |k| problem.m(k).clone()),
            mse: AgeCostTable::new(problem, |_| problem.mse_weight().clone()),
        }
    }
    fn at(t: &AgeCostTable, k: usize, since: Option<usize>) -> f64 {
        match since {
            Some(a) => t.after_send[k][a],
            None => t.never[k],
        }
    }
}

/// Totals of one deterministic schedule.
fn schedule_totals(tables: &Tables, theta: f64, schedule: &[bool]) -> Evaluation {
    let mut ev = Evaluation {
        cost: 0.0,
        sends: 0.0,
        mse_part: 0.0,
    };
    let mut last: Option<usize> = None;
    for (k, &send) in schedule.iter().enumerate() {
        if send {
            ev.cost += theta;
            ev.sends += 1.0;
            last = Some(k);
        } else {
            let since = last.map(|s| k - s);
            ev.cost += Tables::at(&tables.cost, k, since);
            ev.mse_part += Tables::at(&tables.mse, k, since);
        }
    }
    ev
}

/// The schedule a schedule-only policy produces over K stages.
pub fn schedule_of(problem: &TriggerProblem, policy: &dyn Policy) -> Vec<bool> {
    let mut last: Option<usize> = None;
    (0..problem.stages())
        .map(|k| {
            let send = policy.decide(&SensorView {
                k,
                eta: &[],
                since_send: last.map(|s| k - s),
            });
            if send {
                last = Some(k);
            }
            send
        })
        .collect()
}

/// Schedule state: 0 = never restarted, a ≥ 1 = restarted a steps ago.
fn since(state: usize) -> Option<usize> {
    (state > 0).then_some(state)
}

/// The state one step later without a restart.
fn advance(state: usize) -> usize {
    if state == 0 {
        0
    } else {
        state + 1
    }
}

/// Exact totals under acknowledged loss p: the distribution of the
/// schedule state, propagated forward through the policy's decisions.
fn lossy_totals(
    tables: &Tables,
    theta: f64,
    p: f64,
    stages: usize,
    decide: impl Fn(usize, usize) -> bool,
) -> Evaluation {
    let mut ev = Evaluation {
        cost: 0.0,
        sends: 0.0,
        mse_part: 0.0,
    };
    let mut prob = vec![0.0; stages + 2];
    prob[0] = 1.0;
    for k in 0..stages {
        let mut next = vec![0.0; stages + 2];
        for state in 0..=k {
            let pr = prob[state];
            if pr == 0.0 {
                continue;
            }
            let sa = since(state);
            // Mass that carries on without a restart (pays the error).
            let wait = if decide(k, state) {
                ev.cost += pr * theta;
                ev.sends += pr;
                next[1] += pr * (1.0 - p);
                pr * p
            } else {
                pr
            };
            ev.cost += wait * Tables::at(&tables.cost, k, sa);
            ev.mse_part += wait * Tables::at(&tables.mse, k, sa);
            next[advance(state)] += wait;
        }
        prob = next;
    }
    ev
}

/// Exact expected totals of a schedule-only policy.
pub fn evaluate_schedule(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
) -> Result<Evaluation> {
    Ok(evaluate_schedules(problem, theta, &[policy])?.remove(0))
}

/// [`evaluate_schedule`] of several policies, building the tables of
/// tr(M_k C) once for all of them.
pub fn evaluate_schedules(
    problem: &TriggerProblem,
    theta: f64,
    policies: &[&dyn Policy],
) -> Result<Vec<Evaluation>> {
    voi::policy::check_real_theta(theta)?;
    for policy in policies {
        if policy.kind() != PolicyKind::ScheduleOnly {
            return Err(voi::Error::param(
                "policy",
                policy.name(),
                "is not schedule-only; evaluate it on the grid",
            )
            .into());
        }
    }
    if problem.stages() == 0 {
        return Err(SolverError::NoStages);
    }
    voi::problem::check_loss(problem.loss())?;
    let tables = Tables::new(problem);
    Ok(policies
        .iter()
        .map(|policy| {
            if problem.loss() > 0.0 {
                lossy_totals(
                    &tables,
                    theta,
                    problem.loss(),
                    problem.stages(),
                    |k, state| {
                        policy.decide(&SensorView {
                            k,
                            eta: &[],
                            since_send: since(state),
                        })
                    },
                )
            } else {
                schedule_totals(&tables, theta, &schedule_of(problem, *policy))
            }
        })
        .collect())
}

/// A fixed send schedule as a policy (the age-optimal policy is one on a
/// lossless channel); under loss, a table over (k, schedule state).
#[derive(Debug, Clone)]
pub struct FixedSchedule {
    pub name: String,
    /// Send at step k (lossless).
    pub schedule: Vec<bool>,
    /// Under loss: send at step k in state s (`[k][s]`, s as in `since`).
    pub by_state: Option<Vec<Vec<bool>>>,
}

impl Policy for FixedSchedule {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::ScheduleOnly
    }
    fn value(&self, v: &SensorView) -> f64 {
        let send = match &self.by_state {
            None => self.schedule.get(v.k).copied().unwrap_or(false),
            Some(t) => t
                .get(v.k)
                .and_then(|row| row.get(v.since_send.unwrap_or(0)))
                .copied()
                .unwrap_or(false),
        };
        if send {
            1.0
        } else {
            -1.0
        }
    }
}

/// The age-optimal policy: V_k(a) = min{θ + V_{k+1}(1), tr(M_k C(a)) +
/// V_{k+1}(a+1)} over the age a (or "never sent"), exact.
pub fn age_optimal(problem: &TriggerProblem, theta: f64) -> Result<(Evaluation, FixedSchedule)> {
    voi::policy::check_real_theta(theta)?;
    let k_stages = problem.stages();
    if k_stages == 0 {
        return Err(SolverError::NoStages);
    }
    voi::problem::check_loss(problem.loss())?;
    let p = problem.loss();
    let tables = Tables::new(problem);
    // State index 0 = never sent, a = 1..=k: sent a steps ago.
    let mut next = vec![0.0; k_stages + 2];
    let mut choice: Vec<Vec<bool>> = vec![Vec::new(); k_stages];
    for k in (0..k_stages).rev() {
        let mut cur = vec![0.0; k + 1];
        let mut ch = vec![false; k + 1];
        for (a, (c, chi)) in cur.iter_mut().zip(ch.iter_mut()).enumerate() {
            let (stage, to) = if a == 0 {
                (tables.cost.never[k], 0)
            } else {
                (tables.cost.after_send[k][a], a + 1)
            };
            let wait = stage + next[to];
            let send_val = if p == 0.0 {
                theta + next[1]
            } else {
                theta + p * wait + (1.0 - p) * next[1]
            };
            *chi = send_val < wait;
            *c = if *chi { send_val } else { wait };
        }
        choice[k] = ch;
        next = cur;
        next.push(0.0);
    }
    if p > 0.0 {
        let ev = lossy_totals(&tables, theta, p, k_stages, |k, s| choice[k][s]);
        return Ok((
            ev,
            FixedSchedule {
                name: "age_optimal".into(),
                schedule: Vec::new(),
                by_state: Some(choice),
            },
        ));
    }
    let mut schedule = Vec::with_capacity(k_stages);
    let mut state = 0usize;
    for ch in choice.iter() {
        let send = ch[state];
        schedule.push(send);
        state = if send { 1 } else { advance(state) };
    }
    let ev = schedule_totals(&tables, theta, &schedule);
    Ok((
        ev,
        FixedSchedule {
            name: "age_optimal".into(),
            schedule,
            by_state: None,
        },
    ))
}
