//! `voi.solve`, `voi.compare`, `voi.best_period`: the library calls of
//! `dp_solve` (`voi_solvers::compare`, `best_period`, the tables of
//! `Solution::stage_tables` laid out as its `.npy` files), so the numbers
//! are the same bits.

use crate::args::{bytes, system_arg, type_name, Flag, Int, Real};
use crate::run::{guard, interruptible, Failure};
use crate::system::{Model, System};
use numpy::ndarray::{Array2, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::exceptions::PyUserWarning;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple, PyType};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use voi_solvers::dp::{self, SolveParams, DEFAULT_GRID, DEFAULT_MAX_MEMORY};
use voi_solvers::report::Mode;
use voi_solvers::PolicyId;

// The defaults of the signatures below are written out so that help()
// shows them; they are the library's.
const _: () = assert!(DEFAULT_GRID == 65 && DEFAULT_MAX_MEMORY == 4294967296);

/// The nodes per axis of a `grid=` argument (None: the default).
fn grid_arg(grid: Option<Int>) -> Result<Option<usize>, Failure> {
    grid.map(|g| g.size("grid", "an odd number of nodes per axis, at least 9"))
        .transpose()
}

/// Solver settings with the call's cancel flag, unchecked:
/// [`voi_solvers::plan`] checks them (with the grid and grade, defaulted
/// by the grids' dimension where not given).
fn params(margin: f64, max_memory: u64, cancel: &Arc<AtomicBool>) -> SolveParams {
    SolveParams {
        margin,
        max_memory,
        cancel: Some(cancel.clone()),
        ..SolveParams::default()
    }
}

/// The observer of `observer=`: the callable gets one dict per stage of
/// every backward pass (keys of `dp::StageEvent`, and `theta` when given),
/// under the GIL, from the solve's thread. An exception it raises is kept
/// in `failed` and stops the call (through the cancel flag); the call then
/// raises it.
fn py_observer(
    callback: Arc<Py<PyAny>>,
    theta: Option<f64>,
    cancel: Arc<AtomicBool>,
    failed: Arc<Mutex<Option<PyErr>>>,
) -> dp::Observer {
    dp::Observer::new(move |e: &dp::StageEvent| {
        if cancel.load(Ordering::SeqCst) {
            return;
        }
        Python::attach(|py| {
            let call = || -> PyResult<()> {
                let d = PyDict::new(py);
                if let Some(t) = theta {
                    d.set_item("theta", t)?;
                }
                d.set_item("stage", e.stage)?;
                d.set_item("done", e.done)?;
                d.set_item("total", e.total)?;
                d.set_item("nodes", e.nodes)?;
                d.set_item("send_share", e.send_share)?;
                d.set_item("elapsed", e.elapsed)?;
                callback.call1(py, (d,))?;
                Ok(())
            };
            if let Err(err) = call() {
                if let Ok(mut f) = failed.lock() {
                    f.get_or_insert(err);
                }
                cancel.store(true, Ordering::SeqCst);
            }
        });
    })
}

/// `observer=` as given: None, or a callable (else TypeError).
fn checked_observer(py: Python<'_>, observer: Option<Py<PyAny>>) -> PyResult<Option<Py<PyAny>>> {
    let observer = observer.filter(|o| !o.is_none(py));
    if let Some(o) = &observer {
        if !o.bind(py).is_callable() {
            return Err(Failure::Type(
                "observer: must be a callable that takes one dict per stage (or None)".into(),
            )
            .into_pyerr());
        }
    }
    Ok(observer)
}

/// What one solve computes.
struct SolveOut {
    theta: f64,
    optimal_cost: f64,
    metrics: voi::Metrics,
    expected_cost: f64,
    grid: usize,
    margin: f64,
    grade: f64,
    loss: f64,
    solution: dp::Solution,
    tables: Option<dp::StackedTables>,
}

/// `dp_solve`'s checks ([`voi_solvers::plan`]: the delay, θ, the grid
/// and grade where not given, every rule of a solve; the memory of the
/// solve and of the stacked tables), then the optimum as `dp_solve`
/// computes it: `compare` with the optimum, its backward-pass cost, its
/// exact rate and mse, and its tables.
fn solve_core(
    model: &Model,
    theta: f64,
    params: SolveParams,
    (grid, grade): (Option<usize>, Option<f64>),
    tables: bool,
) -> Result<SolveOut, Failure> {
    let plan = voi_solvers::plan(
        model,
        &[theta],
        params,
        grid,
        grade,
        Mode::FiniteHorizon { box_check: false },
    )?;
    let tp = model.trigger();
    let table_bytes = if tables {
        dp::StackedTables::bytes(tp.stages(), plan.nodes())
    } else {
        0
    };
    plan.check_memory(table_bytes)?;
    let opts = &plan.opts;
    let t = model.target();
    let cmp = voi_solvers::compare(&t, theta, &[PolicyId::Optimal], opts)?;
    let metrics = cmp
        .metrics(PolicyId::Optimal)
        .ok_or_else(|| Failure::Internal("the optimum was not compared".into()))?;
    let solution = cmp
        .solution
        .ok_or_else(|| Failure::Internal("the optimum was not solved".into()))?;
    // One cost per policy: the optimum's Ψ, rate and mse from one evaluation.
    let optimal_cost = metrics.total_cost;
    let tables = if tables {
        Some(solution.stacked_tables()?)
    } else {
        None
    };
    Ok(SolveOut {
        theta,
        optimal_cost,
        metrics,
        expected_cost: solution.expected_cost,
        grid: opts.grid(),
        margin: opts.margin(),
        grade: opts.grade(),
        loss: tp.loss(),
        solution,
        tables,
    })
}

/// The exact optimum at one transmission cost θ: its cost, rate and mse,
/// and (with ``tables=True``) the value tables at the grid's nodes.
///
/// Made by ``voi.solve``. Pickles and deep-copies (the arrays are copied;
/// the solver's internal state behind ``voi()`` is rebuilt, by the same
/// solve, the first time ``voi()`` is called on a copy).
///
/// Attributes
/// ----------
/// theta : float
///     The transmission cost θ charged per send.
/// optimal_cost : float
///     The optimal total cost: for a plant Ψ, the expected LQG cost plus
///     θ times the expected number of sends, per step; for an abstract
///     problem V_0/K, per stage.
/// optimal_rate, optimal_mse : float
///     The optimum's expected sends per step and mean squared estimation
///     error per step. All three figures come from one exact evaluation of
///     the optimal policy on the solve's grid.
/// optimal_lqg_cost : float
///     ``optimal_cost - theta * optimal_rate``.
/// expected_cost : float
///     E V_0 of the triggering problem from the backward induction itself
///     (before the cost's constant and normalisation); it agrees with
///     ``optimal_cost`` to the grid's resolution.
/// grid : int
///     Nodes per axis of every stage's grid.
/// margin, grade, loss : float
///     The box margin (noise standard deviations), the grading of the
///     grids (0 = uniform) and the packet-loss probability solved for.
/// stages : int
///     K, the number of decision stages (T − τ + 1 for a plant).
/// grid_dim : int
///     d, the grids' dimension: n, or fewer when some directions of the
///     sensor error are seen by no stage weight (they are reduced away
///     exactly).
/// units : str
///     What the costs are.
/// V : numpy.ndarray of float64, shape (K, grid, …, grid) (d grid axes)
///     V[k, i, j, …]: the optimal cost-to-go at stage k at the node
///     (axes[0][k, i], axes[1][k, j], …) of the whitened sensor error.
/// rho : numpy.ndarray of float64, same shape
///     ρ_k at the nodes: the value of the future of sending minus not
///     sending, G_{k+1}(Aη) − G_{k+1}(0).
/// decision : numpy.ndarray of uint8, same shape
///     1 where the optimum sends (its value of information is positive).
/// axes : tuple of d numpy.ndarray of float64, each of shape (K, grid)
///     axes[i][k]: the nodes of stage k along whitened axis i.
/// whitening : numpy.ndarray of float64, shape (n, d)
///     S, the map from whitened coordinates ξ to the sensor error η = S ξ.
///
/// V, rho, decision, axes and whitening raise ValueError on a Solution
/// made with ``tables=False``.
#[pyclass(module = "voi", name = "Solution", frozen)]
pub struct Solution {
    #[pyo3(get)]
    theta: f64,
    #[pyo3(get)]
    optimal_cost: f64,
    #[pyo3(get)]
    optimal_rate: f64,
    #[pyo3(get)]
    optimal_mse: f64,
    #[pyo3(get)]
    optimal_lqg_cost: f64,
    #[pyo3(get)]
    expected_cost: f64,
    #[pyo3(get)]
    grid: usize,
    #[pyo3(get)]
    margin: f64,
    #[pyo3(get)]
    grade: f64,
    #[pyo3(get)]
    loss: f64,
    #[pyo3(get)]
    stages: usize,
    #[pyo3(get)]
    grid_dim: usize,
    #[pyo3(get)]
    units: &'static str,
    /// V, rho, decision, axes, whitening (None with tables=False).
    tables: Option<[Py<PyAny>; 5]>,
    /// The system solved, for the rebuild of a copy's solver state.
    system: Py<System>,
    max_memory: u64,
    /// The solver's state behind `voi()`: set by the solve, or rebuilt by
    /// the same solve on a copy.
    solution: OnceLock<dp::Solution>,
}

const PLANT_UNITS: &str = "Psi: total cost per step (LQG cost + theta * sends, per step)";
const ABSTRACT_UNITS: &str = "V_0(0)/K: cost per stage";

fn units(model: &Model) -> &'static str {
    match model {
        Model::Plant(_) => PLANT_UNITS,
        Model::Abstract(_) => ABSTRACT_UNITS,
    }
}

/// The names of the table attributes, in the order of `Solution::tables`.
const TABLE_NAMES: [&str; 5] = ["V", "rho", "decision", "axes", "whitening"];

impl Solution {
    fn new(
        py: Python<'_>,
        out: SolveOut,
        system: Py<System>,
        max_memory: u64,
    ) -> PyResult<Solution> {
        let internal = |e: numpy::ndarray::ShapeError| Failure::Internal(e.to_string());
        let tables = match out.tables {
            Some(t) => {
                let shape = IxDyn(&t.shape);
                let v = ArrayD::from_shape_vec(shape.clone(), t.v).map_err(internal)?;
                let rho = ArrayD::from_shape_vec(shape.clone(), t.rho).map_err(internal)?;
                let dec = ArrayD::from_shape_vec(shape, t.decision).map_err(internal)?;
                let k_stages = t.shape[0];
                let nodes = t.shape.get(1).copied().unwrap_or(0);
                let axes: Vec<Bound<'_, PyAny>> = t
                    .axes
                    .into_iter()
                    .map(|a| {
                        Array2::from_shape_vec((k_stages, nodes), a)
                            .map(|a| a.into_pyarray(py).into_any())
                    })
                    .collect::<Result<_, _>>()
                    .map_err(internal)?;
                let whitening =
                    Array2::from_shape_vec(t.whitening_shape, t.whitening).map_err(internal)?;
                Some([
                    v.into_pyarray(py).into_any().unbind(),
                    rho.into_pyarray(py).into_any().unbind(),
                    dec.into_pyarray(py).into_any().unbind(),
                    PyTuple::new(py, axes)?.into_any().unbind(),
                    whitening.into_pyarray(py).into_any().unbind(),
                ])
            }
            None => None,
        };
        let solution = OnceLock::new();
        let (stages, grid_dim) = (out.solution.stages(), out.solution.prep.dim());
        let _ = solution.set(out.solution);
        Ok(Solution {
            theta: out.theta,
            optimal_cost: out.optimal_cost,
            optimal_rate: out.metrics.rate,
            optimal_mse: out.metrics.mse,
            optimal_lqg_cost: out.optimal_cost - out.theta * out.metrics.rate,
            expected_cost: out.expected_cost,
            grid: out.grid,
            margin: out.margin,
            grade: out.grade,
            loss: out.loss,
            stages,
            grid_dim,
            units: units(&system.bind(py).get().model),
            tables,
            system,
            max_memory,
            solution,
        })
    }

    fn table(&self, py: Python<'_>, i: usize) -> PyResult<Py<PyAny>> {
        match &self.tables {
            Some(t) => Ok(t[i].clone_ref(py)),
            None => Err(Failure::input(format!(
                "Solution.{}: this solution was made with tables=False and keeps no tables; solve with tables=True",
                TABLE_NAMES[i]
            ))
            .into_pyerr()),
        }
    }

    /// The solver's state, rebuilt by the same solve when this Solution
    /// is a copy.
    fn state(&self, py: Python<'_>) -> PyResult<&dp::Solution> {
        if let Some(s) = self.solution.get() {
            return Ok(s);
        }
        let system = self.system.bind(py).get();
        let (theta, grid, margin, grade, loss, max_memory) = (
            self.theta,
            self.grid,
            self.margin,
            self.grade,
            self.loss,
            self.max_memory,
        );
        let out = interruptible(py, |cancel| {
            let model = system.model.with_loss(loss)?;
            let params = params(margin, max_memory, cancel);
            solve_core(&model, theta, params, (Some(grid), Some(grade)), false)
        })?;
        let _ = self.solution.set(out.solution);
        self.solution
            .get()
            .ok_or_else(|| Failure::Internal("the solver state was not kept".into()).into_pyerr())
    }
}

#[pymethods]
impl Solution {
    /// V_k at the nodes, float64 of shape (K, grid, …, grid).
    #[getter(V)]
    fn v(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.table(py, 0)
    }
    /// ρ_k = G_{k+1}(Aη) − G_{k+1}(0) at the nodes, the shape of V.
    #[getter]
    fn rho(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.table(py, 1)
    }
    /// 1 where the optimum sends, uint8, the shape of V.
    #[getter]
    fn decision(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.table(py, 2)
    }
    /// The grid's nodes: d arrays of shape (K, grid), axes[i][k] along
    /// whitened axis i at stage k.
    #[getter]
    fn axes(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.table(py, 3)
    }
    /// S (n × d): the sensor error is η = S ξ for whitened coordinates ξ.
    #[getter]
    fn whitening(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.table(py, 4)
    }
    /// Whether the tables (V, rho, decision, axes, whitening) are kept.
    #[getter]
    fn has_tables(&self) -> bool {
        self.tables.is_some()
    }

    /// The exact value of information at stage k.
    ///
    /// VoI_k(η) = −θ + η'M_kη + ρ_k(η): the optimal policy sends iff it is
    /// positive. Exact in its quadratic term, interpolated between the
    /// grid's nodes in ρ_k; defined off the grid too.
    ///
    /// Parameters
    /// ----------
    /// k : int
    ///     The stage, 0 ≤ k < K.
    /// eta : array_like of float, shape (n,) or (..., n)
    ///     One sensor error η (the plant's estimation error at the
    ///     sensor, length n), or many along the leading axes.
    ///
    /// Returns
    /// -------
    /// float, or numpy.ndarray of float64 of shape (...)
    ///     VoI_k at each point.
    ///
    /// Raises
    /// ------
    /// ValueError
    ///     k outside [0, K), a last axis not of length n, or a point that
    ///     is not finite.
    fn voi<'py>(&self, py: Python<'py>, k: Int, eta: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let stages = self.stages;
        let k: usize = k
            .within(
                "k",
                0,
                stages as i128 - 1,
                &format!("a stage in [0, {stages})"),
            )
            .map_err(Failure::into_pyerr)?;
        let np = py.import("numpy")?;
        let arr = np
            .call_method1("asarray", (eta, np.getattr("float64")?))
            .map_err(|e| {
                Failure::input(format!("eta: expected real numbers ({e})")).into_pyerr()
            })?;
        let arr = arr
            .cast_into::<numpy::PyArrayDyn<f64>>()
            .map_err(|_| Failure::input("eta: expected an array of real numbers").into_pyerr())?;
        let ro = arr.readonly();
        let a = ro.as_array();
        let sol = self.state(py)?;
        let n = sol.prep.state_dim();
        let shape = a.shape().to_vec();
        match shape.last() {
            Some(&len) if len == n => {}
            _ => {
                let got = shape
                    .last()
                    .map_or("a scalar".to_string(), |l| format!("{l} entries"));
                return Err(Failure::input(format!(
                    "eta: expected {n} entries along its last axis, got {got}"
                ))
                .into_pyerr());
            }
        }
        if let Some(bad) = a.iter().find(|x| !x.is_finite()) {
            return Err(Failure::input(format!(
                "eta: has an entry {bad}: every point must be finite"
            ))
            .into_pyerr());
        }
        let flat: Vec<f64> = a.iter().copied().collect();
        let values: Vec<f64> = guard(|| Ok(flat.chunks(n).map(|p| sol.voi(k, p)).collect()))?;
        if shape.len() == 1 {
            return Ok(values[0].into_pyobject(py)?.into_any().unbind());
        }
        let out = ArrayD::from_shape_vec(IxDyn(&shape[..shape.len() - 1]), values)
            .map_err(|e| Failure::Internal(e.to_string()).into_pyerr())?;
        Ok(out.into_pyarray(py).into_any().unbind())
    }

    /// The attributes as a dict (numbers, and the arrays when kept).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("theta", self.theta)?;
        d.set_item("optimal_cost", self.optimal_cost)?;
        d.set_item("optimal_rate", self.optimal_rate)?;
        d.set_item("optimal_mse", self.optimal_mse)?;
        d.set_item("optimal_lqg_cost", self.optimal_lqg_cost)?;
        d.set_item("expected_cost", self.expected_cost)?;
        d.set_item("grid", self.grid)?;
        d.set_item("margin", self.margin)?;
        d.set_item("grade", self.grade)?;
        d.set_item("loss", self.loss)?;
        d.set_item("stages", self.stages)?;
        d.set_item("grid_dim", self.grid_dim)?;
        d.set_item("units", self.units)?;
        if let Some(t) = &self.tables {
            for (name, a) in TABLE_NAMES.iter().zip(t) {
                d.set_item(name, a.clone_ref(py))?;
            }
        }
        Ok(d)
    }

    /// Pickling and copying: the figures, the arrays and the system; the
    /// solver's state is rebuilt when voi() needs it.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let this = slf.get();
        let state = this.to_dict(py)?;
        state.set_item("system", this.system.clone_ref(py))?;
        state.set_item("max_memory", this.max_memory)?;
        let ctor = slf.get_type().getattr("_from_state")?;
        PyTuple::new(py, [ctor, PyTuple::new(py, [state])?.into_any()])
    }

    /// The inverse of __reduce__ (not for direct use).
    #[classmethod]
    fn _from_state(_cls: &Bound<'_, PyType>, state: &Bound<'_, PyDict>) -> PyResult<Solution> {
        let py = state.py();
        let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
            state
                .get_item(k)?
                .ok_or_else(|| Failure::input(format!("Solution state: no `{k}`")).into_pyerr())
        };
        let system: Py<System> = get("system")?.extract()?;
        let units = units(&system.bind(py).get().model);
        let tables = if state.contains("V")? {
            Some([
                get("V")?.unbind(),
                get("rho")?.unbind(),
                get("decision")?.unbind(),
                get("axes")?.unbind(),
                get("whitening")?.unbind(),
            ])
        } else {
            None
        };
        Ok(Solution {
            theta: get("theta")?.extract()?,
            optimal_cost: get("optimal_cost")?.extract()?,
            optimal_rate: get("optimal_rate")?.extract()?,
            optimal_mse: get("optimal_mse")?.extract()?,
            optimal_lqg_cost: get("optimal_lqg_cost")?.extract()?,
            expected_cost: get("expected_cost")?.extract()?,
            grid: get("grid")?.extract()?,
            margin: get("margin")?.extract()?,
            grade: get("grade")?.extract()?,
            loss: get("loss")?.extract()?,
            stages: get("stages")?.extract()?,
            grid_dim: get("grid_dim")?.extract()?,
            units,
            tables,
            system,
            max_memory: get("max_memory")?.extract()?,
            solution: OnceLock::new(),
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "voi.Solution(theta={}, optimal_cost={}, optimal_rate={}, optimal_mse={}, grid={}, stages={})",
            self.theta, self.optimal_cost, self.optimal_rate, self.optimal_mse, self.grid, self.stages
        )
    }
}

/// The exact optimal triggering policy at transmission cost θ.
///
/// Backward induction over the sensor error η (the noise accumulated at the
/// sensor since the last delivered send), on a grid in whitened
/// coordinates (noise standard deviations), one grid per stage. The
/// optimum sends at stage k iff its value of information
/// VoI_k(η) = −θ + η'M_kη + ρ_k(η) is positive.
///
/// Parameters
/// ----------
/// system : voi.System
///     The plant (costs per step, Ψ) or abstract problem (costs per stage).
/// theta : float
///     The transmission cost θ charged per send (finite).
/// grid : int, optional
///     Nodes per axis, odd, at least 9. Default ``voi.DEFAULT_GRID`` (65),
///     or ``voi.DEFAULT_GRID_4D`` (21) when the grids have four dimensions.
/// margin : float, default 4
///     How far the grid's box reaches beyond the no-send region, in noise
///     standard deviations.
/// grade : float, optional
///     Grading of the grids, 0 (uniform) to 8: nodes finer where the policy
///     switches. Default 0, or ``voi.DEFAULT_GRADE_4D`` (3) when the grids
///     have four dimensions, and 3 for singular stage weights in two or
///     three.
/// loss : float, default 0
///     Probability that a sent packet is lost (i.i.d., acknowledged at
///     once), in [0, 1).
/// max_memory : int, default 4294967296 (4 GiB)
///     Refuse a solve whose tables need more bytes (the solve's own, plus V,
///     rho and decision with ``tables=True``).
/// tables : bool, default True
///     Keep V, rho, decision, axes and whitening in the Solution.
/// observer : callable, optional
///     Called with one dict per stage of every backward pass (the
///     optimum's, and those by which a singular problem's boxes are
///     sized): ``stage`` (k, from K − 1 down to 0), ``done`` and ``total``
///     (stages of this pass), ``nodes`` (of the stage's grid),
///     ``send_share`` (the share of those nodes at which sending is
///     optimal: the mean of the stage's ``decision`` table) and
///     ``elapsed`` (seconds since the pass began). An exception it raises
///     stops the solve and is raised by ``solve``.
///
/// Returns
/// -------
/// voi.Solution
///     The optimum's cost, rate and mse (one exact evaluation of the
///     optimal policy on the solve's grids) and its tables.
///
/// Raises
/// ------
/// ValueError
///     Bad input, with the rule it breaks (an integer out of range names the
///     argument and the range).
/// TypeError
///     An argument of the wrong type.
/// MemoryError
///     The tables need more memory than the machine has available, or the
///     allocator refused them.
/// RuntimeError
///     A numerical failure (a grid too coarse for the problem's boxes).
/// KeyboardInterrupt
///     Ctrl-C: the solve stops within a stage.
///
/// Notes
/// -----
/// The same numbers, bit for bit, as the command-line solver with the same
/// settings. The solve runs without the GIL.
#[pyfunction]
#[pyo3(signature = (system, theta, *, grid=None, margin=Real::Value(4.0), grade=None, loss=Real::Value(0.0), max_memory=None, tables=Flag::Value(true), observer=None))]
#[pyo3(
    text_signature = "(system, theta, *, grid=None, margin=4.0, grade=None, loss=0.0, max_memory=4294967296, tables=True, observer=None)"
)]
pub fn solve(
    py: Python<'_>,
    system: &Bound<'_, PyAny>,
    theta: Real,
    grid: Option<Int>,
    margin: Real,
    grade: Option<Real>,
    loss: Real,
    max_memory: Option<Int>,
    tables: Flag,
    observer: Option<Py<PyAny>>,
) -> PyResult<Solution> {
    let system = system_arg(system)?;
    let theta = theta.get("theta")?;
    let (margin, loss) = (margin.get("margin")?, loss.get("loss")?);
    let grade = Real::opt(grade, "grade")?;
    let tables = tables.get("tables")?;
    let grid = grid_arg(grid)?;
    let max_memory = bytes("max_memory", max_memory, DEFAULT_MAX_MEMORY)?;
    let observer = checked_observer(py, observer)?;
    let model = &system.get().model;
    let failed: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
    let out = interruptible(py, |cancel| {
        let model = model.with_loss(loss)?;
        let params = SolveParams {
            observer: observer
                .map(|o| py_observer(Arc::new(o), None, cancel.clone(), failed.clone())),
            ..params(margin, max_memory, cancel)
        };
        solve_core(&model, theta, params, (grid, grade), tables)
    });
    // The observer's own exception, not the cancellation it caused.
    if let Some(e) = failed.lock().ok().and_then(|mut f| f.take()) {
        return Err(e);
    }
    let out = out?;
    Solution::new(py, out, system.unbind(), max_memory)
}

/// A policy by its label: the names of voi.POLICIES, and periodic as
/// `periodic:P` or `periodic:P:OFFSET` (what the records' "policy" holds).
fn parse_policy(s: &str) -> Result<PolicyId, Failure> {
    Ok(PolicyId::from_label(s)?)
}

/// A float or a sequence of floats (not a string); anything else is a
/// `TypeError` that names the argument.
fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let bad = |what: String| {
        Failure::Type(format!(
            "{name}: expected a number or a sequence of numbers, got {what}"
        ))
        .into_pyerr()
    };
    if obj.is_instance_of::<PyString>() {
        return Err(bad("str".into()));
    }
    if let Ok(x) = obj.extract::<f64>() {
        return Ok(vec![x]);
    }
    let mut out = Vec::new();
    for x in obj.try_iter().map_err(|_| bad(type_name(obj)))? {
        let x = x?;
        if x.is_instance_of::<PyString>() {
            return Err(bad("a sequence holding a str".into()));
        }
        out.push(
            x.extract::<f64>()
                .map_err(|_| bad(format!("a sequence holding a {}", type_name(&x))))?,
        );
    }
    Ok(out)
}

/// A string or a sequence of strings; anything else is a `TypeError`
/// that names the argument.
fn strings(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    if obj.is_instance_of::<PyString>() {
        return Ok(vec![obj.extract()?]);
    }
    let bad = |what: String| {
        Failure::Type(format!(
            "{name}: expected a name or a sequence of names, got {what}"
        ))
        .into_pyerr()
    };
    let mut out = Vec::new();
    for x in obj.try_iter().map_err(|_| bad(type_name(obj)))? {
        let x = x?;
        out.push(
            x.extract::<String>()
                .map_err(|_| bad(format!("a sequence holding a {}", type_name(&x))))?,
        );
    }
    Ok(out)
}

/// Values policies at one or many transmission costs θ, exactly.
///
/// Every policy whose rule depends on the sensor error (optimal, voip,
/// voip_loss_aware) is valued on the same grids and by the same recursion
/// as the optimum; schedule-only rules (aoi, age_optimal, periodic, always,
/// never) by the exact recursion over their schedule.
///
/// Parameters
/// ----------
/// system : voi.System
/// thetas : float or sequence of float
///     The transmission costs θ (finite; at least one).
/// policies : str or sequence of str, optional
///     Labels: the names of ``voi.POLICIES``, periodic as ``"periodic:P"``
///     or ``"periodic:P:OFFSET"``. Default optimal, voip, aoi, age_optimal
///     (and voip_loss_aware when loss > 0).
/// grid, margin, grade, loss, max_memory
///     As for ``voi.solve``.
/// observer : callable, optional
///     As for ``voi.solve``, told of every stage of each θ's optimum, the
///     dict with ``theta`` too (the θ run in parallel: their events
///     interleave, from several threads, one call at a time under the GIL).
///
/// Returns
/// -------
/// voi.Records
///     A list with one dict per (θ, policy), in θ order, with keys
///     ``theta``; ``policy`` (its label, which ``policies=`` reads back);
///     ``period`` and ``offset`` (None unless periodic); ``total_cost``
///     (Ψ per step for a plant, V_0/K per stage for an abstract problem);
///     ``rate`` (sends per step); ``mse`` (per step); ``lqg_cost``; and
///     ``gap`` = (total_cost − optimal)/optimal (None unless "optimal" is
///     compared; 0 for the optimum). ``.to_pandas()`` makes a DataFrame.
///
/// Raises
/// ------
/// ValueError, TypeError, MemoryError, RuntimeError, KeyboardInterrupt
///     As for ``voi.solve``.
///
/// Warns
/// -----
/// UserWarning
///     When a policy is valued below the optimum by more than the solve's
///     discretisation estimate (the change of the optimum on a grid of half
///     the resolution): the grid does not resolve these policies; the
///     warning names them and the fix (``grade=3`` or a finer ``grid=``).
///
/// Notes
/// -----
/// The θ run in parallel, without the GIL. Ctrl-C stops them within a
/// second, however many are queued (a queued θ stops before it prepares
/// its grids).
#[pyfunction]
#[pyo3(signature = (system, thetas, *, policies=None, grid=None, margin=Real::Value(4.0), grade=None, loss=Real::Value(0.0), max_memory=None, observer=None))]
#[pyo3(
    text_signature = "(system, thetas, *, policies=None, grid=None, margin=4.0, grade=None, loss=0.0, max_memory=4294967296, observer=None)"
)]
pub fn compare<'py>(
    py: Python<'py>,
    system: &Bound<'py, PyAny>,
    thetas: &Bound<'py, PyAny>,
    policies: Option<&Bound<'py, PyAny>>,
    grid: Option<Int>,
    margin: Real,
    grade: Option<Real>,
    loss: Real,
    max_memory: Option<Int>,
    observer: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyList>> {
    let system = system_arg(system)?;
    let system = system.get();
    let (margin, loss) = (margin.get("margin")?, loss.get("loss")?);
    let grade = Real::opt(grade, "grade")?;
    let grid = grid_arg(grid)?;
    let max_memory = bytes("max_memory", max_memory, DEFAULT_MAX_MEMORY)?;
    let thetas = floats("thetas", thetas)?;
    let observer = checked_observer(py, observer)?.map(Arc::new);
    let failed: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
    let names = match policies {
        Some(p) if !p.is_none() => Some(strings("policies", p)?),
        _ => None,
    };
    let model = &system.model;
    let records = interruptible(py, |cancel| {
        if thetas.is_empty() {
            return Err(Failure::input("thetas: give at least one θ"));
        }
        let model = model.with_loss(loss)?;
        let ids: Vec<PolicyId> = match &names {
            Some(n) => n
                .iter()
                .map(|s| parse_policy(s))
                .collect::<Result<_, _>>()?,
            // dp_solve's policies (without its extra periods).
            None => voi_solvers::ReportOptions::default().policies(model.trigger()),
        };
        if ids.is_empty() {
            return Err(Failure::input("policies: give at least one policy"));
        }
        // dp_solve's checks of a sweep (the delay, θ, the grid and grade
        // where not given, every rule of a solve at the first and largest
        // θ) when a policy needs the grid; else only the delay and θ.
        let opts = if ids.iter().any(PolicyId::needs_grid) {
            let plan = voi_solvers::plan(
                &model,
                &thetas,
                params(margin, max_memory, cancel),
                grid,
                grade,
                Mode::FiniteHorizon { box_check: false },
            )?;
            plan.opts
        } else {
            model.check_solvable()?;
            voi::policy::check_thetas(&thetas)?;
            SolveParams {
                grid: grid.unwrap_or(DEFAULT_GRID),
                grade: grade.unwrap_or(0.0),
                ..params(margin, max_memory, cancel)
            }
            .check()?
        };
        let t = model.target();
        type PerTheta = (Vec<voi_solvers::compare::Record>, Vec<String>);
        let per_theta: Vec<Result<PerTheta, Failure>> = thetas
            .par_iter()
            .map(|&theta| {
                guard(|| {
                    let observed = observer.as_ref().map(|o| {
                        py_observer(o.clone(), Some(theta), cancel.clone(), failed.clone())
                    });
                    let cmp = voi_solvers::compare(&t, theta, &ids, &opts.with_observer(observed))?;
                    let mut warning: Vec<String> =
                        voi_solvers::compare::resolution_check(&t, &cmp, &opts)?
                            .into_iter()
                            .collect();
                    warning.extend(voi_solvers::compare::impossible_cost_warnings(&t, &cmp));
                    warning.extend(voi_solvers::compare::unresolved_rate_warnings(&cmp));
                    Ok((cmp.records(), warning))
                })
            })
            .collect();
        let mut out = Vec::new();
        let mut warnings = Vec::new();
        for r in per_theta {
            let (records, warning) = r?;
            out.extend(records);
            warnings.extend(warning);
        }
        Ok((out, warnings))
    });
    // The observer's own exception, not the cancellation it caused.
    if let Some(e) = failed.lock().ok().and_then(|mut f| f.take()) {
        return Err(e);
    }
    let (records, warnings) = records?;
    for w in warnings {
        let msg = std::ffi::CString::new(w).unwrap_or_default();
        PyErr::warn(py, &py.get_type::<PyUserWarning>(), &msg, 1)?;
    }
    let list = PyList::empty(py);
    for r in records {
        let d = PyDict::new(py);
        d.set_item("theta", r.theta)?;
        d.set_item("policy", r.policy)?;
        d.set_item("period", r.period)?;
        d.set_item("offset", r.offset)?;
        d.set_item("total_cost", r.total_cost)?;
        d.set_item("rate", r.rate)?;
        d.set_item("mse", r.mse)?;
        d.set_item("lqg_cost", r.lqg_cost)?;
        d.set_item("gap", r.gap)?;
        list.append(d)?;
    }
    Ok(list)
}

/// The best periodic schedule at θ.
///
/// Among the schedules "send iff k ≡ 0 mod p", p = 1 … max_period, the one
/// of least total cost, each valued exactly over its schedule (the first
/// such p on ties).
///
/// Parameters
/// ----------
/// system : voi.System
/// theta : float
///     The transmission cost θ charged per send.
/// max_period : int, default 20
///     The largest period searched (at least 1).
/// loss : float, default 0
///     Probability that a sent packet is lost (i.i.d., acknowledged).
///
/// Returns
/// -------
/// dict
///     Keys ``period``, ``total_cost``, ``rate``, ``mse``, ``lqg_cost``.
#[pyfunction]
#[pyo3(signature = (system, theta, *, max_period=Int::Value(voi_solvers::DEFAULT_MAX_PERIOD as i128), loss=Real::Value(0.0)))]
#[pyo3(text_signature = "(system, theta, *, max_period=20, loss=0.0)")]
pub fn best_period<'py>(
    py: Python<'py>,
    system: &Bound<'py, PyAny>,
    theta: Real,
    max_period: Int,
    loss: Real,
) -> PyResult<Bound<'py, PyDict>> {
    let system = system_arg(system)?;
    let system = system.get();
    let (theta, loss) = (theta.get("theta")?, loss.get("loss")?);
    let max_period = max_period.size("max_period", "an integer number of steps, at least 1")?;
    let model = &system.model;
    let (p, m) = interruptible(py, |_| {
        let model = model.with_loss(loss)?;
        model.check_solvable()?;
        voi::policy::check_theta(theta)?;
        if max_period == 0 {
            return Err(voi::Error::param("max_period", 0, "must be at least 1").into());
        }
        voi_solvers::best_period(&model.target(), theta, max_period)?
            .ok_or_else(|| Failure::Internal("no period evaluated".into()))
    })?;
    let d = PyDict::new(py);
    d.set_item("period", p)?;
    d.set_item("total_cost", m.total_cost)?;
    d.set_item("rate", m.rate)?;
    d.set_item("mse", m.mse)?;
    d.set_item("lqg_cost", m.lqg_cost)?;
    Ok(d)
}

/// For the overhead measurement (python/bench/overhead.py): the wall time
/// in seconds of each of `reps` runs of the library work of voi.solve
/// (checks, voi_solvers::compare with the optimum, the tables gathered),
/// on this thread, without Python objects. Not part of the API.
#[pyfunction]
#[pyo3(signature = (system, theta, *, grid=65, reps=10, tables=true))]
pub fn _bench_library_solve(
    py: Python<'_>,
    system: PyRef<'_, System>,
    theta: f64,
    grid: usize,
    reps: usize,
    tables: bool,
) -> PyResult<Vec<f64>> {
    let model = &system.model;
    let times = py.detach(|| {
        guard(|| {
            let cancel = Arc::new(AtomicBool::new(false));
            let mut times = Vec::with_capacity(reps);
            for _ in 0..reps {
                let start = std::time::Instant::now();
                let params = params(4.0, DEFAULT_MAX_MEMORY, &cancel);
                let out = solve_core(model, theta, params, (Some(grid), Some(0.0)), tables)?;
                times.push(start.elapsed().as_secs_f64());
                drop(std::hint::black_box(out));
            }
            Ok(times)
        })
    })?;
    Ok(times)
}
