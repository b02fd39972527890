//! Valuing policies: one entry point that sends each policy to the exact
//! recursion that fits it — the grid recursion of [`dp`] for
//! (k, η)-feedback policies, the schedule recursion of [`age`] for
//! schedule-only ones.

use crate::age;
use crate::dp::{self, SolveOptions};
use crate::error::Result;
use crate::evaluation::Evaluation;
use voi::policy::{Policy, PolicyKind};
use voi::problem::TriggerProblem;

/// Exact evaluation of any policy: (k, η)-feedback policies on the grid,
/// schedule-only policies exactly over the schedule.
pub fn evaluate(
    problem: &TriggerProblem,
    theta: f64,
    policy: &dyn Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    match policy.kind() {
        PolicyKind::ScheduleOnly => age::evaluate_schedule(problem, theta, policy),
        PolicyKind::StateFeedback => {
            let prep = dp::prepare(problem, theta, opts)?;
            dp::evaluate_prepared(&prep, theta, policy, opts)
        }
    }
}
