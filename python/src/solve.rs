//! `voi.solve`, `voi.compare`, `voi.best_period`: the library calls of
//! `dp_solve` (`voi_solvers::compare`, `best_period`, the tables of
//! `Solution::stage_tables` laid out as its `.npy` files), so the numbers
//! are the same bits.

use crate::run::{guard, interruptible, Failure};
use crate::system::{Model, System};
use numpy::ndarray::{Array2, ArrayD, IxDyn};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};
use rayon::prelude::*;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use voi_solvers::dp::{self, SolveOptions, SolveParams, DEFAULT_GRID, DEFAULT_MAX_MEMORY};
use voi_solvers::PolicyId;

// The defaults of the signatures below are written out so that help()
// shows them; they are the library's.
const _: () = assert!(DEFAULT_GRID == 65 && DEFAULT_MAX_MEMORY == 4294967296);

/// Checked solver settings with the call's cancel flag.
fn options(
    grid: usize,
    margin: f64,
    grade: f64,
    max_memory: u64,
    cancel: &Arc<AtomicBool>,
) -> Result<SolveOptions, Failure> {
    Ok(SolveParams {
        grid,
        margin,
        grade,
        max_memory,
        cancel: Some(cancel.clone()),
        ..SolveParams::default()
    }
    .check()?)
}

/// dp_solve's defaults for the grids' dimension, where not given
/// ([`dp::grid_and_grade_for`], with this margin).
pub(crate) fn grid_and_grade_for(
    tp: &voi::problem::TriggerProblem,
    theta: f64,
    margin: f64,
    grid: Option<usize>,
    grade: Option<f64>,
) -> Result<(usize, f64), Failure> {
    let params = SolveParams {
        margin,
        ..SolveParams::default()
    };
    Ok(dp::grid_and_grade_for(tp, theta, &params, grid, grade)?)
}

/// What one solve computes.
struct SolveOut {
    theta: f64,
    optimal_cost: f64,
    metrics: voi::Metrics,
    expected_cost: f64,
    grid: usize,
    margin: f64,
    loss: f64,
    solution: dp::Solution,
    tables: Option<dp::StackedTables>,
}

/// `dp_solve`'s checks (the delay, θ, every rule of a solve, the memory of
/// the solve and of the tables), then the optimum as `dp_solve` computes
/// it: `compare` with the optimum, its backward-pass cost, its exact
/// rate and mse, and its tables.
fn solve_core(
    model: &Model,
    theta: f64,
    opts: &SolveOptions,
    tables: bool,
) -> Result<SolveOut, Failure> {
    model.check_solvable()?;
    voi::policy::check_theta(theta)?;
    let tp = model.trigger();
    // The grids' dimension: n, less the directions no stage sees.
    let grid_dim = dp::check(tp, theta, opts)?.reduced_to.unwrap_or(tp.n());
    let table_bytes = if tables {
        (tp.stages() as u64) * (opts.grid() as u64).pow(grid_dim as u32) * 17
    } else {
        0
    };
    let needed = dp::memory_needed(grid_dim, opts.grid(), tp.stages()) + table_bytes;
    if needed > opts.max_memory() {
        return Err(voi_solvers::SolverError::MemoryLimit {
            needed,
            needed_gib: needed as f64 / (1u64 << 30) as f64,
            limit: opts.max_memory(),
        }
        .into());
    }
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
    let tables = tables.then(|| solution.stacked_tables());
    Ok(SolveOut {
        theta,
        optimal_cost,
        metrics,
        expected_cost: solution.expected_cost,
        grid: opts.grid(),
        margin: opts.margin(),
        loss: tp.loss(),
        solution,
        tables,
    })
}

/// The exact optimum of one θ: its costs, and its value tables with the
/// shapes and meaning of dp_solve's files (made by voi.solve).
///
/// Attributes:
///     theta: the transmission cost θ.
///     optimal_cost: the optimal total cost Ψ per step (a plant) or V_0/K
///         (an abstract problem): summary.json's optimal_cost.
///     optimal_rate, optimal_mse: its transmission rate and mse per step.
///         All three come from one exact evaluation of the optimal policy
///         on the solve's grid (one cost per policy).
///     optimal_lqg_cost: optimal_cost − θ · optimal_rate.
///     expected_cost: E V_0 of the triggering problem from the backward
///         pass itself (before the constant and the normalisation); it
///         agrees with optimal_cost to the grid's resolution.
///     grid, margin, loss, stages: the settings and K.
///     grid_dim: the grids' dimension d: n, or fewer when some directions
///         of the error are seen by no stage weight (MODEL.md §5b's exact
///         reduction; dp_solve's summary.json "reduction").
///     units: what the costs are.
///     V: V_k at the nodes, float64, shape K × grid^d (V.npy).
///     rho: ρ_k = G_{k+1}(Aη) − G_{k+1}(0), same shape (rho.npy).
///     decision: 1 = send (VoI_k > 0), uint8, same shape (decision.npy).
///     axes: tuple of n arrays K × grid, axes[i][k] the nodes of stage k
///         along axis i in whitened coordinates (axes.npz's axis_i).
///     whitening: S (n × d), η = S ξ (axes.npz's whitening).
///     V, rho, decision, axes and whitening are None with tables=False.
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
    loss: f64,
    #[pyo3(get)]
    stages: usize,
    #[pyo3(get)]
    grid_dim: usize,
    #[pyo3(get)]
    units: &'static str,
    #[pyo3(get, name = "V")]
    v: Py<PyAny>,
    #[pyo3(get)]
    rho: Py<PyAny>,
    #[pyo3(get)]
    decision: Py<PyAny>,
    #[pyo3(get)]
    axes: Py<PyAny>,
    #[pyo3(get)]
    whitening: Py<PyAny>,
    solution: dp::Solution,
}

fn units(model: &Model) -> &'static str {
    match model {
        Model::Plant(_) => "Psi: total cost per step (MODEL.md section 2)",
        Model::Abstract(_) => "V_0(0)/K: cost per stage",
    }
}

impl Solution {
    fn new(py: Python<'_>, out: SolveOut, units: &'static str) -> PyResult<Solution> {
        let none = || py.None();
        let internal = |e: numpy::ndarray::ShapeError| Failure::Internal(e.to_string());
        let (v, rho, decision, axes, whitening) = match out.tables {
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
                (
                    v.into_pyarray(py).into_any().unbind(),
                    rho.into_pyarray(py).into_any().unbind(),
                    dec.into_pyarray(py).into_any().unbind(),
                    PyTuple::new(py, axes)?.into_any().unbind(),
                    whitening.into_pyarray(py).into_any().unbind(),
                )
            }
            None => (none(), none(), none(), none(), none()),
        };
        Ok(Solution {
            theta: out.theta,
            optimal_cost: out.optimal_cost,
            optimal_rate: out.metrics.rate,
            optimal_mse: out.metrics.mse,
            optimal_lqg_cost: out.optimal_cost - out.theta * out.metrics.rate,
            expected_cost: out.expected_cost,
            grid: out.grid,
            margin: out.margin,
            loss: out.loss,
            stages: out.solution.stages(),
            grid_dim: out.solution.prep.dim(),
            units,
            v,
            rho,
            decision,
            axes,
            whitening,
            solution: out.solution,
        })
    }
}

#[pymethods]
impl Solution {
    /// The exact value of information VoI_k(η) = −θ + η'M_kη + ρ_k(η) at
    /// stage k (0 ≤ k < K) and sensor error η (length n), off the grid
    /// too (exact quadratic, interpolated G); the optimal policy sends iff
    /// it is positive.
    fn voi(&self, k: usize, eta: Vec<f64>) -> PyResult<f64> {
        let n = self.solution.prep.state_dim();
        if k >= self.stages {
            return Err(Failure::input(format!(
                "k = {k}: must be a stage below K = {}",
                self.stages
            ))
            .into_pyerr());
        }
        if eta.len() != n {
            return Err(
                Failure::input(format!("eta: expected {n} entries, got {}", eta.len()))
                    .into_pyerr(),
            );
        }
        Ok(guard(|| Ok(self.solution.voi(k, &eta)))?)
    }

    /// The attributes as a dict (numbers and arrays).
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
        d.set_item("loss", self.loss)?;
        d.set_item("stages", self.stages)?;
        d.set_item("grid_dim", self.grid_dim)?;
        d.set_item("units", self.units)?;
        d.set_item("V", self.v.clone_ref(py))?;
        d.set_item("rho", self.rho.clone_ref(py))?;
        d.set_item("decision", self.decision.clone_ref(py))?;
        d.set_item("axes", self.axes.clone_ref(py))?;
        d.set_item("whitening", self.whitening.clone_ref(py))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "voi.Solution(theta={}, optimal_cost={}, optimal_rate={}, optimal_mse={}, grid={}, stages={})",
            self.theta, self.optimal_cost, self.optimal_rate, self.optimal_mse, self.grid, self.stages
        )
    }
}

/// The exact optimal triggering policy at transmission cost θ, by backward
/// induction on a whitened grid (MODEL.md §5): the same library call and
/// the same numbers as `dp_solve --theta θ --grid grid` (summary.json's
/// optimal_cost, optimal_rate, optimal_mse and the theta_<θ>/ tables).
///
/// Args:
///     system: a voi.System.
///     theta: the transmission cost θ (finite).
///     grid: nodes per axis (odd, ≥ 9; default as dp_solve: 65, or 21
///         when the grids have four dimensions, voi.DEFAULT_GRID and
///         voi.DEFAULT_GRID_4D).
///     margin: box margin beyond the no-send ellipsoid, in noise standard
///         deviations (default 4).
///     grade: graded grids, 0 (uniform) to 8: nodes finer where the
///         policy switches (dp_solve --grade; docs/graded.md); default as
///         dp_solve: 0, or 3 when the grids have four dimensions
///         (voi.DEFAULT_GRADE_4D).
///     loss: probability that a sent packet is lost (i.i.d., acknowledged),
///         in [0, 1) (dp_solve --loss).
///     max_memory: refuse tables larger than this many bytes (default
///         4 GiB; the solve's tables plus, with tables=True, V, rho and
///         decision).
///     tables: return V, rho, decision, axes and whitening (default True).
///
/// Returns:
///     a voi.Solution.
///
/// Raises:
///     ValueError: bad input, with the library's message.
///     KeyboardInterrupt: on Ctrl-C (the solve stops within a stage).
///
/// The solve runs without the GIL.
#[pyfunction]
#[pyo3(signature = (system, theta, *, grid=None, margin=4.0, grade=None, loss=0.0, max_memory=4294967296, tables=true))]
pub fn solve(
    py: Python<'_>,
    system: PyRef<'_, System>,
    theta: f64,
    grid: Option<usize>,
    margin: f64,
    grade: Option<f64>,
    loss: f64,
    max_memory: u64,
    tables: bool,
) -> PyResult<Solution> {
    let model = &system.model;
    let out = interruptible(py, |cancel| {
        let model = model.with_loss(loss)?;
        if grid.is_none() || grade.is_none() {
            model.check_solvable()?;
            voi::policy::check_theta(theta)?;
        }
        let (grid, grade) = grid_and_grade_for(model.trigger(), theta, margin, grid, grade)?;
        let opts = options(grid, margin, grade, max_memory, cancel)?;
        solve_core(&model, theta, &opts, tables)
    })?;
    Solution::new(py, out, units(model))
}

/// A policy by its name: the names of voi.POLICIES, and periodic as
/// `periodic:P` or `periodic:P:OFFSET`.
fn parse_policy(s: &str) -> Result<PolicyId, Failure> {
    if let Some(rest) = s.strip_prefix("periodic:") {
        let bad = || {
            Failure::input(format!(
                "policy = {s}: give periodic:P or periodic:P:OFFSET with integers P ≥ 1 and OFFSET ≥ 0"
            ))
        };
        let mut it = rest.split(':');
        let period: usize = it.next().and_then(|p| p.parse().ok()).ok_or_else(bad)?;
        let offset: usize = match it.next() {
            Some(o) => o.parse().map_err(|_| bad())?,
            None => 0,
        };
        if it.next().is_some() {
            return Err(bad());
        }
        voi::policy::Periodic::new(period, offset)?;
        return Ok(PolicyId::Periodic { period, offset });
    }
    if s == "periodic" {
        return Err(Failure::input(
            "policy = periodic: give the period, e.g. periodic:4 (send iff k ≡ 0 mod 4) or periodic:4:1 (offset 1)",
        ));
    }
    Ok(PolicyId::parse(s, 1, 0)?)
}

/// A float or a sequence of floats.
fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    if let Ok(x) = obj.extract::<f64>() {
        return Ok(vec![x]);
    }
    let bad = || {
        Failure::input(format!(
            "{name}: expected a number or a sequence of numbers"
        ))
        .into_pyerr()
    };
    let mut out = Vec::new();
    for x in obj.try_iter().map_err(|_| bad())? {
        out.push(x?.extract::<f64>().map_err(|_| bad())?);
    }
    Ok(out)
}

/// A string or a sequence of strings.
fn strings(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    if obj.is_instance_of::<PyString>() {
        return Ok(vec![obj.extract()?]);
    }
    let bad =
        || Failure::input(format!("{name}: expected a name or a sequence of names")).into_pyerr();
    let mut out = Vec::new();
    for x in obj.try_iter().map_err(|_| bad())? {
        out.push(x?.extract::<String>().map_err(|_| bad())?);
    }
    Ok(out)
}

/// One compared policy's figures.
struct Record {
    theta: f64,
    policy: PolicyId,
    metrics: voi::Metrics,
    gap: Option<f64>,
}

/// Values every policy at every θ exactly, on the same grids and by the
/// same recursion as the optimum (voi_solvers::compare, what dp_solve
/// reports in summary.json): one record per (θ, policy), ready for
/// pandas.DataFrame(records).
///
/// Args:
///     system: a voi.System.
///     thetas: a θ or a sequence of θ (finite; at least one).
///     policies: names (voi.POLICIES), periodic as "periodic:P" or
///         "periodic:P:OFFSET"; default optimal, voip, aoi, age_optimal
///         (and voip_loss_aware when loss > 0), as dp_solve.
///     grid, margin, grade, loss, max_memory: as for voi.solve.
///
/// Returns:
///     a list of dicts with keys theta, policy, period, offset (None
///     unless periodic), total_cost (Ψ per step, or V_0/K), rate, mse,
///     lqg_cost and gap = (total_cost − optimal)/optimal (None unless
///     "optimal" is compared). The optimal record's total_cost is the
///     backward pass's (summary.json's optimal_cost), its gap 0; the
///     others are summary.json's <policy>_cost, _rate, _mse and gap_<policy>.
///
/// The θ run in parallel, without the GIL; Ctrl-C stops them.
#[pyfunction]
#[pyo3(signature = (system, thetas, *, policies=None, grid=None, margin=4.0, grade=None, loss=0.0, max_memory=4294967296))]
pub fn compare<'py>(
    py: Python<'py>,
    system: PyRef<'py, System>,
    thetas: &Bound<'py, PyAny>,
    policies: Option<&Bound<'py, PyAny>>,
    grid: Option<usize>,
    margin: f64,
    grade: Option<f64>,
    loss: f64,
    max_memory: u64,
) -> PyResult<Bound<'py, PyList>> {
    let thetas = floats("thetas", thetas)?;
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
            None => {
                let mut v = PolicyId::STATE_AND_AGE.to_vec();
                if model.trigger().loss() > 0.0 {
                    v.push(PolicyId::VoipLossAware);
                }
                v
            }
        };
        if ids.is_empty() {
            return Err(Failure::input("policies: give at least one policy"));
        }
        model.check_solvable()?;
        for &t in &thetas {
            voi::policy::check_theta(t)?;
        }
        let grid_policy = ids.iter().any(|id| {
            matches!(
                id,
                PolicyId::Optimal | PolicyId::Voip | PolicyId::VoipLossAware
            )
        });
        let (grid, grade) = if grid_policy {
            grid_and_grade_for(model.trigger(), thetas[0], margin, grid, grade)?
        } else {
            (grid.unwrap_or(DEFAULT_GRID), grade.unwrap_or(0.0))
        };
        let opts = options(grid, margin, grade, max_memory, cancel)?;
        if grid_policy {
            let top = thetas.iter().cloned().fold(thetas[0], f64::max);
            for theta in [thetas[0], top] {
                dp::check(model.trigger(), theta, &opts)?;
            }
        }
        let t = model.target();
        let per_theta: Vec<Result<Vec<Record>, Failure>> = thetas
            .par_iter()
            .map(|&theta| {
                guard(|| {
                    let cmp = voi_solvers::compare(&t, theta, &ids, &opts)?;
                    let optimal = cmp.optimal_cost();
                    Ok(cmp
                        .results
                        .iter()
                        .map(|c| {
                            let metrics = c.metrics;
                            let gap = optimal.map(|o| (metrics.total_cost - o) / o);
                            Record {
                                theta,
                                policy: c.policy,
                                metrics,
                                gap,
                            }
                        })
                        .collect())
                })
            })
            .collect();
        let mut out = Vec::new();
        for r in per_theta {
            out.extend(r?);
        }
        Ok(out)
    })?;
    let list = PyList::empty(py);
    for r in records {
        let d = PyDict::new(py);
        d.set_item("theta", r.theta)?;
        d.set_item("policy", r.policy.name())?;
        let (period, offset) = match r.policy {
            PolicyId::Periodic { period, offset } => (Some(period), Some(offset)),
            _ => (None, None),
        };
        d.set_item("period", period)?;
        d.set_item("offset", offset)?;
        d.set_item("total_cost", r.metrics.total_cost)?;
        d.set_item("rate", r.metrics.rate)?;
        d.set_item("mse", r.metrics.mse)?;
        d.set_item("lqg_cost", r.metrics.lqg_cost)?;
        d.set_item("gap", r.gap)?;
        list.append(d)?;
    }
    Ok(list)
}

/// The periodic policy (send iff k ≡ 0 mod p, p = 1..max_period) of least
/// total cost at θ, valued exactly over the schedule (dp_solve's
/// periodic_best_*; the first such p on ties).
///
/// Args:
///     system: a voi.System.
///     theta: the transmission cost θ.
///     max_period: the largest period searched (≥ 1, default 20).
///     loss: acknowledged i.i.d. loss probability, in [0, 1).
///
/// Returns:
///     a dict with keys period, total_cost, rate, mse, lqg_cost.
#[pyfunction]
#[pyo3(signature = (system, theta, *, max_period=20, loss=0.0))]
pub fn best_period<'py>(
    py: Python<'py>,
    system: PyRef<'py, System>,
    theta: f64,
    max_period: usize,
    loss: f64,
) -> PyResult<Bound<'py, PyDict>> {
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
                let model = model.with_loss(0.0)?;
                let opts = options(grid, 4.0, 0.0, DEFAULT_MAX_MEMORY, &cancel)?;
                let out = solve_core(&model, theta, &opts, tables)?;
                times.push(start.elapsed().as_secs_f64());
                drop(std::hint::black_box(out));
            }
            Ok(times)
        })
    })?;
    Ok(times)
}
