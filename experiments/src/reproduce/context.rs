//! The running experiment: the spec, the plant, the solver options and
//! the output folder, with the helpers every part of it uses (policy
//! comparison, Monte Carlo, files, figures).

use crate::outputs::Outputs;
use crate::plot::Panel;
use crate::spec::Spec;
use crate::CliError;
use voi::montecarlo::{self, Entry, McConfig};
use voi::NcsProblem;
use voi_solvers::dp::SolveOptions;
use voi_solvers::{compare, Comparison, PolicyId, Target};

pub(crate) struct Ctx<'a> {
    pub(crate) spec: &'a Spec,
    pub(crate) ncs: NcsProblem,
    pub(crate) opts: SolveOptions,
    pub(crate) quiet: bool,
    /// The output folder and the files written into it.
    pub(crate) out: Outputs<'a>,
    /// Sends of the traced trial: (proxy, optimal).
    pub(crate) trace_sends: (usize, usize),
}

impl Ctx<'_> {
    /// The comparison of `policies` on the spec's plant at θ.
    pub(crate) fn compare(
        &self,
        theta: f64,
        policies: &[PolicyId],
    ) -> Result<Comparison, CliError> {
        Ok(compare(
            &Target::Plant(&self.ncs),
            theta,
            policies,
            &self.opts,
        )?)
    }
    pub(crate) fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), CliError> {
        self.out.file(name, bytes)
    }
    pub(crate) fn figure(
        &mut self,
        stem: &str,
        panels: &[Panel],
        width: u32,
        height: u32,
    ) -> Result<(), CliError> {
        self.out.figure(stem, panels, width, height)
    }
    pub(crate) fn mc(
        &self,
        entries: &[Entry],
        trace: Option<usize>,
    ) -> Result<montecarlo::McResult, CliError> {
        let cancel = self.opts.cancel().cloned().unwrap_or_default();
        Ok(montecarlo::run_cancellable(
            &self.ncs,
            entries,
            &McConfig {
                trials: self.spec.experiment.trials,
                seed: self.spec.experiment.seed,
                trace_trial: trace,
            },
            &cancel,
        )?)
    }
}
