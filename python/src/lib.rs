//! Python bindings of the VoI toolkit (`import voi`): the native module
//! `voi._voi`, re-exported by the package `voi` (python/voi/__init__.py).
//!
//! - [`system`]: `voi.System`, a validated plant (or abstract triggering
//!   problem) from numpy arrays, a preset, a TOML config, a continuous-time
//!   plant or a python-control `StateSpace`;
//! - [`solve`]: `voi.solve` (the exact optimum and its tables, as
//!   `dp_solve` writes them), `voi.compare` (one record per θ and policy),
//!   `voi.best_period`;
//! - [`simulate`]: `voi.simulate`, the Monte Carlo of `simulate --json`;
//! - [`run`]: how a long call runs — on a worker thread, without the GIL,
//!   while the calling thread polls for Ctrl-C — and how the libraries'
//!   errors (and, as a last line of defence, panics) become Python
//!   exceptions;
//! - [`convert`]: serde_json values to Python objects.
//!
//! Every number comes from the same library calls as the binaries, so the
//! results are bit-identical to theirs.

use pyo3::prelude::*;

mod args;
mod certify;
mod convert;
mod run;
mod simulate;
mod solve;
mod system;

/// The native part of the `voi` package.
#[pymodule]
fn _voi(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<system::System>()?;
    m.add_class::<solve::Solution>()?;
    m.add_function(wrap_pyfunction!(solve::solve, m)?)?;
    m.add_function(wrap_pyfunction!(solve::compare, m)?)?;
    m.add_function(wrap_pyfunction!(solve::best_period, m)?)?;
    m.add_function(wrap_pyfunction!(certify::certify, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(solve::_bench_library_solve, m)?)?;
    m.add("__version__", voi::VERSION)?;
    m.add("PRESETS", voi::model::PRESETS.to_vec())?;
    let names: Vec<&str> = voi_solvers::PolicyId::all(1, 0)
        .iter()
        .map(|p| p.name())
        .collect();
    m.add("POLICIES", names)?;
    m.add("DEFAULT_GRID", voi_solvers::dp::DEFAULT_GRID)?;
    m.add("DEFAULT_GRID_4D", voi_solvers::dp::DEFAULT_GRID_4D)?;
    m.add("DEFAULT_GRADE_4D", voi_solvers::dp::DEFAULT_GRADE_4D)?;
    m.add("DEFAULT_MAX_MEMORY", voi_solvers::dp::DEFAULT_MAX_MEMORY)?;
    m.add("DEFAULT_MAX_PERIOD", voi_solvers::DEFAULT_MAX_PERIOD)?;
    Ok(())
}
