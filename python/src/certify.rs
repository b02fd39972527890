//! `voi.certify`: the library call of the `certify` binary
//! (`voi_solvers::certify::certify`), its record the same JSON object as
//! one entry of `summary.json`'s `results[]`, with the fitted value's
//! parameters as numpy arrays.

use crate::args::{system_arg, Int, Real};
use crate::run::{interruptible, Failure};
use numpy::ndarray::{Array1, Array3};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use voi_solvers::certify::{certify as certify_core, CertifyOptions};
use voi_solvers::fitted::FitOptions;

/// The certified interval of every implementable policy at θ, any
/// dimension (MODEL.md §10, docs/certify.md).
///
/// Fits a value function by fitted value iteration, takes its greedy rule
/// (the fitted VoI trigger ``voi_fitted``) and computes the
/// information-relaxation lower bound on the optimal cost with the fitted
/// value as penalty, on the same Monte Carlo trials as VoIP, the tuned
/// proxy and the fitted trigger (common random numbers); AoI, the best
/// period and the age-optimal schedule are valued exactly. The optimum
/// lies in ``[lower_bound, cost of best]``. Lossless channel only.
///
/// Parameters
/// ----------
/// system : voi.System
/// theta : float
///     The transmission cost θ > 0 charged per send.
/// trials : int, default 4000
///     Monte Carlo trials of the bound and the policies (at least 2).
/// seed : int, default 29
/// samples : int, default 4000
///     Sampled paths of the fit (at least 100).
/// max_period : int, default 20
///     The best period is searched over 1 … max_period.
/// max_hours : float, default 24
///     Refuse (ValueError, with the estimate) a run whose trials a pilot of
///     1 % of them, after the fit, puts above this many hours.
///
/// Returns
/// -------
/// dict
///     ``theta``, ``lower_bound``, ``lower_bound_se``, ``policies`` (a list
///     of dicts: ``name``, ``label``, ``cost``, ``cost_se``, ``method``,
///     ``rate``, ``gap``, ``gap_se``, ``gap_relative``, and ``threshold``
///     or ``period`` where they apply), ``best``, ``width_relative``,
///     ``width_relative_se``, ``interval`` (``"certified"``, or
///     ``"unresolved"`` when the best policy's gap over the bound is within
///     two standard errors: then only ``confidence``, the 95 % confidence
///     interval on the optimum, is a statement), ``confidence``,
///     ``fit_rms_over_theta``, ``trials``, ``seed``,
///     ``seconds``; and ``fitted``: a dict of numpy arrays ``b`` (K),
///     ``beta`` (K) and ``lambda`` (K×n×n), the parameters of the fitted
///     V_k(y) = b_k − β_k exp(−y'Λ_k y/2). Costs in the units of
///     ``voi.compare`` (Ψ per step of a plant).
#[pyfunction]
#[pyo3(signature = (system, theta, *, trials=Int::Value(4000), seed=Int::Value(29), samples=Int::Value(4000), max_period=Int::Value(voi_solvers::DEFAULT_MAX_PERIOD as i128), max_hours=Real::Value(24.0)))]
#[pyo3(
    text_signature = "(system, theta, *, trials=4000, seed=29, samples=4000, max_period=20, max_hours=24.0)"
)]
pub fn certify<'py>(
    py: Python<'py>,
    system: &Bound<'py, PyAny>,
    theta: Real,
    trials: Int,
    seed: Int,
    samples: Int,
    max_period: Int,
    max_hours: Real,
) -> PyResult<Bound<'py, PyAny>> {
    let max_hours = max_hours.get("max_hours")?;
    if !(max_hours.is_finite() && max_hours > 0.0) {
        return Err(Failure::input(format!(
            "max_hours = {max_hours}: must be a positive finite number of hours"
        ))
        .into());
    }
    let system = system_arg(system)?;
    let system = system.get();
    let theta = theta.get("theta")?;
    let trials = trials.size("trials", "an integer number of trials, at least 2")?;
    let seed: u64 = seed.within("seed", 0, u64::MAX as i128, "an integer in [0, 2^64)")?;
    let samples = samples.size("samples", "an integer number of paths, at least 100")?;
    let max_period = max_period.size("max_period", "an integer number of steps, at least 1")?;
    let model = &system.model;
    let c = interruptible(py, |cancel| {
        model.check_solvable()?;
        voi_solvers::certify::check_theta(theta)?;
        if max_period == 0 {
            return Err(voi::Error::param("max_period", 0, "must be at least 1").into());
        }
        let opts = CertifyOptions {
            trials,
            seed,
            fit: FitOptions {
                samples,
                ..FitOptions::default()
            },
            max_period,
            max_seconds: max_hours * 3600.0,
            say: Some(|m| eprintln!("certify: {m}")),
            ..CertifyOptions::default()
        };
        Ok(certify_core(&model.target(), theta, &opts, cancel)?)
    })?;
    let text = serde_json::to_string(&c).map_err(|e| Failure::Internal(e.to_string()))?;
    let record = py.import("json")?.call_method1("loads", (text,))?;
    if let Some(v) = &c.values {
        let (b, beta, lambda) = v.arrays();
        let (k, n) = (v.stages(), v.n());
        let fitted = PyDict::new(py);
        fitted.set_item("b", Array1::from(b).into_pyarray(py))?;
        fitted.set_item("beta", Array1::from(beta).into_pyarray(py))?;
        let lam = Array3::from_shape_vec((k, n, n), lambda)
            .map_err(|e| Failure::Internal(e.to_string()))?;
        fitted.set_item("lambda", lam.into_pyarray(py))?;
        record.set_item("fitted", fitted)?;
    }
    Ok(record)
}
