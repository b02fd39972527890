//! Policies that see only the schedule (MODEL.md §6): exact evaluation of
//! any schedule-only rule, and the age-optimal policy by a DP over the
//! discrete age.
//!
//! Given only the send times, η_k is zero-mean with covariance Σ_a after a
//! send a steps ago, or A^k Cov(η_0) A^k' + Σ_k if the sensor never sent; so
//! the expected stage cost of not sending is tr(M_k C), and a deterministic
//! rule produces one deterministic schedule whose expected cost is a sum.

use crate::dp::Evaluation;
use crate::error::{Result, SolverError};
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
            mse: AgeCostTable::new(problem, |_| problem.mse_weight.clone()),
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
    (0..problem.stages)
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

/// Exact expected totals of a schedule-only policy.
pub fn evaluate_schedule(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
) -> Result<Evaluation> {
    voi::policy::check_theta(theta)?;
    if policy.kind() != PolicyKind::ScheduleOnly {
        return Err(voi::Error::param(
            "policy",
            policy.name(),
            "is not schedule-only; evaluate it on the grid",
        )
        .into());
    }
    if problem.stages == 0 {
        return Err(SolverError::NoStages);
    }
    Ok(schedule_totals(
        &Tables::new(problem),
        theta,
        &schedule_of(problem, policy),
    ))
}

/// A fixed send schedule as a policy (the age-optimal policy is one).
#[derive(Debug, Clone)]
pub struct FixedSchedule {
    pub name: String,
    pub schedule: Vec<bool>,
}

impl Policy for FixedSchedule {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn kind(&self) -> PolicyKind {
        PolicyKind::ScheduleOnly
    }
    fn value(&self, v: &SensorView) -> f64 {
        if self.schedule.get(v.k).copied().unwrap_or(false) {
            1.0
        } else {
            -1.0
        }
    }
}

/// The age-optimal policy: V_k(a) = min{θ + V_{k+1}(1), tr(M_k C(a)) +
/// V_{k+1}(a+1)} over the age a (or "never sent"), exact.
pub fn age_optimal(problem: &TriggerProblem, theta: f64) -> Result<(Evaluation, FixedSchedule)> {
    voi::policy::check_theta(theta)?;
    let k_stages = problem.stages;
    if k_stages == 0 {
        return Err(SolverError::NoStages);
    }
    let tables = Tables::new(problem);
    // State index 0 = never sent, a = 1..=k: sent a steps ago.
    let mut next = vec![0.0; k_stages + 2];
    let mut choice: Vec<Vec<bool>> = vec![Vec::new(); k_stages];
    for k in (0..k_stages).rev() {
        let mut cur = vec![0.0; k + 1];
        let mut ch = vec![false; k + 1];
        let send_val = theta + next[1];
        for (a, (c, chi)) in cur.iter_mut().zip(ch.iter_mut()).enumerate() {
            let (stage, to) = if a == 0 {
                (tables.cost.never[k], 0)
            } else {
                (tables.cost.after_send[k][a], a + 1)
            };
            let wait = stage + next[to];
            *chi = send_val < wait;
            *c = if *chi { send_val } else { wait };
        }
        choice[k] = ch;
        next = cur;
        next.push(0.0);
    }
    let mut schedule = Vec::with_capacity(k_stages);
    let mut state = 0usize;
    for ch in choice.iter() {
        let send = ch[state];
        schedule.push(send);
        state = if send {
            1
        } else if state == 0 {
            0
        } else {
            state + 1
        };
    }
    let ev = schedule_totals(&tables, theta, &schedule);
    Ok((
        ev,
        FixedSchedule {
            name: "age-optimal".into(),
            schedule,
        },
    ))
}
