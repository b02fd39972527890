//! `voi.System`: a validated plant, or an abstract triggering problem.
//!
//! Every constructor goes through the core's own validation
//! (`SystemSpec::check`, `ContinuousSpec::check`, `TriggerSpec::check`, the
//! config parser of the binaries) and builds the reduction to the
//! triggering problem (`NcsProblem::new`) at once, so that a bad plant is
//! refused where it is made, with the library's message.

use crate::args::{Int, Real};
use crate::convert::matrix;
use crate::run::{guard, Failure};
use numpy::{PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple, PyType};
use voi::continuous::ContinuousSpec;
use voi::model::SystemSpec;
use voi::problem::TriggerSpec;

/// The largest condition number of a square output map C that
/// `System.from_statespace` inverts to bring a realisation to C = I
/// (beyond it C⁻¹ would amplify rounding into the plant's matrices).
const MAX_OUTPUT_MAP_CONDITION: f64 = 1e12;
use voi::NcsProblem;

/// What a `voi.System` holds: the library's owned plant or abstract
/// problem, the same type `dp_solve` solves.
pub use voi_solvers::Model;

/// A networked control system: the plant x_{k+1} = A x_k + B u_k + w_k,
/// w_k ~ N(0, W), x_0 ~ N(0, R0), its LQG weights Q, R, Qf, a constant
/// network delay τ (steps) and a horizon T (steps k = 0..T) — or an
/// abstract triggering problem (A, W, M, K stages) from a `[trigger]`
/// config.
///
/// System(A, B, W, Q, R, *, delay, horizon, Qf=None, R0=None)
///
/// Args:
///     A: plant matrix, n×n (a 2-D array, a list of rows, or a number for
///         n = 1).
///     B: input matrix, n×m.
///     W: process-noise covariance, n×n, symmetric positive semidefinite.
///     Q: state weight, n×n, symmetric positive semidefinite.
///     R: input weight, m×m, symmetric positive definite.
///     delay: the network delay τ in steps (an integer ≥ 0).
///     horizon: the horizon T in steps (an integer ≥ 1; steps k = 0..T).
///     Qf: terminal state weight, n×n PSD (default Q).
///     R0: covariance of x_0, n×n PSD (default 0).
///
/// Raises ValueError with the library's message when any rule is broken
/// (shapes, finite entries, symmetry, semidefiniteness, delay, horizon,
/// overflow of the Riccati recursion or of A^τ).
///
/// Other constructors: System.preset(name), System.from_toml(path),
/// System.from_toml_str(text), System.continuous(...),
/// System.from_statespace(sys, ...), System.abstract(...).
#[pyclass(module = "voi", name = "System", frozen)]
pub struct System {
    pub model: Model,
    /// Sampling period, when known (continuous-time or StateSpace origin).
    dt: Option<f64>,
    /// Where the system came from, for the repr.
    source: String,
}

/// A matrix argument as rows: a list of rows (ragged and empty rows are
/// left to the core's checks, which name them), a number (1×1) or
/// anything numpy reads as a 2-D real array.
fn rows(field: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<f64>>> {
    let not_matrix = |what: String| {
        Failure::input(format!(
            "{field}: expected a matrix (a 2-D array or a list of rows), got {what}"
        ))
        .into_pyerr()
    };
    let entry = |x: &Bound<'_, PyAny>, i: usize, j: usize| -> PyResult<f64> {
        x.extract::<f64>().map_err(|_| {
            Failure::input(format!(
                "{field}[{i}][{j}] = {}: not a real number",
                x.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
            .into_pyerr()
        })
    };
    if obj.is_none() {
        return Err(PyTypeError::new_err(format!(
            "{field}: expected a matrix (a 2-D array or a list of rows), got None"
        )));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, row) in obj.try_iter()?.enumerate() {
            let row = row?;
            if row.extract::<f64>().is_ok() {
                return Err(not_matrix(
                    "a flat sequence of numbers (give a list of rows)".into(),
                ));
            }
            let items = row
                .try_iter()
                .map_err(|_| not_matrix(format!("row {i} that is not a sequence")))?;
            let mut r = Vec::new();
            for (j, x) in items.enumerate() {
                r.push(entry(&x?, i, j)?);
            }
            out.push(r);
        }
        return Ok(out);
    }
    if let Ok(x) = obj.extract::<f64>() {
        return Ok(vec![vec![x]]);
    }
    let np = obj.py().import("numpy")?;
    if np.call_method1("iscomplexobj", (obj,))?.extract::<bool>()? {
        return Err(not_matrix("a complex array".into()));
    }
    let arr = np
        .call_method1("asarray", (obj, np.getattr("float64")?))
        .map_err(|e| not_matrix(format!("an object numpy cannot read as real numbers ({e})")))?;
    let arr = arr
        .cast_into::<numpy::PyArrayDyn<f64>>()
        .map_err(|_| not_matrix("an object numpy cannot read as real numbers".into()))?;
    let ro = arr.readonly();
    let a = ro.as_array();
    match a.ndim() {
        0 => Ok(vec![vec![a[[]]]]),
        2 => Ok(a
            .outer_iter()
            .map(|r| r.iter().copied().collect())
            .collect()),
        d => Err(not_matrix(format!(
            "a {d}-D array of shape {:?}",
            arr.shape()
        ))),
    }
}

fn opt_rows(field: &str, obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<Vec<f64>>>> {
    match obj {
        Some(o) if !o.is_none() => Ok(Some(rows(field, o)?)),
        _ => Ok(None),
    }
}

impl System {
    fn of_plant(system: &voi::System, dt: Option<f64>, source: String) -> PyResult<System> {
        // A long horizon's reduction stops on Ctrl-C (KeyboardInterrupt).
        let ncs = Python::attach(|py| {
            crate::run::interruptible(py, |cancel| {
                guard(|| Ok(NcsProblem::new_cancellable(system, Some(cancel))?))
            })
        })?;
        Ok(System {
            model: Model::Plant(ncs),
            dt,
            source,
        })
    }
    /// The system of a parsed config; `text` gives a `[continuous]`
    /// table's sampling period h as its `dt`, as `System.continuous` does.
    fn of_config(config: voi::config::Config, source: String, text: &str) -> PyResult<System> {
        match config {
            voi::config::Config::System(s) => {
                let h = text
                    .parse::<toml::Table>()
                    .ok()
                    .and_then(|t| t.get("continuous")?.get("h")?.as_float());
                System::of_plant(&s, h, source)
            }
            voi::config::Config::Trigger(t) => Ok(System {
                model: Model::Abstract(t),
                dt: None,
                source,
            }),
        }
    }
    /// What equality and hashing compare: the config text (every number
    /// written so that it reads back bit for bit), that is the discrete
    /// problem every figure is computed from. The sampling period `dt` is
    /// not part of it (nor of the TOML): it labels the time base and
    /// changes no number, so a plant built from a `[continuous]` file, by
    /// `System.continuous`, by `from_statespace` or read back from its
    /// `to_toml()` is one system however it came with its `dt`.
    fn key(&self) -> PyResult<String> {
        self.to_toml()
    }
    /// The plant, or the error of a method that needs one.
    pub fn plant(&self, what: &str) -> PyResult<&NcsProblem> {
        match &self.model {
            Model::Plant(n) => Ok(n),
            Model::Abstract(_) => Err(Failure::input(format!(
                "{what} needs a plant ([system] or [continuous]), not an abstract [trigger] problem"
            ))
            .into_pyerr()),
        }
    }
    fn plant_matrix<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&SystemSpec) -> Vec<Vec<f64>>,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        match &self.model {
            Model::Plant(n) => Ok(Some(matrix(py, &f(&n.system.spec()))?)),
            Model::Abstract(_) => Ok(None),
        }
    }
}

fn plant_spec(
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    w: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    r: &Bound<'_, PyAny>,
    delay: Int,
    horizon: Int,
    qf: Option<&Bound<'_, PyAny>>,
    r0: Option<&Bound<'_, PyAny>>,
) -> PyResult<SystemSpec> {
    let (delay, horizon) = (delay.steps("delay")?, horizon.steps("horizon")?);
    Ok(SystemSpec {
        a: rows("A", a)?,
        b: rows("B", b)?,
        w: rows("W", w)?,
        q: rows("Q", q)?,
        r: rows("R", r)?,
        qf: opt_rows("Qf", qf)?,
        r0: opt_rows("R0", r0)?,
        delay,
        horizon,
    })
}

#[pymethods]
impl System {
    #[new]
    #[pyo3(signature = (A, B, W, Q, R, *, delay, horizon, Qf=None, R0=None))]
    #[allow(non_snake_case)]
    fn new(
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        W: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        delay: Int,
        horizon: Int,
        Qf: Option<&Bound<'_, PyAny>>,
        R0: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<System> {
        let spec = plant_spec(A, B, W, Q, R, delay, horizon, Qf, R0)?;
        let s = guard(|| Ok(spec.check()?))?;
        System::of_plant(&s, None, "arrays".into())
    }

    /// A built-in preset by name (voi.PRESETS lists them; the same presets
    /// as the binaries' --preset):
    ///
    /// - "paper": the paper's Section IV example (2 states, discrete-time
    ///   as published, dt None);
    /// - "double_integrator": ẍ = u sampled with h = 0.1 s (2 states,
    ///   singular stage weights);
    /// - "dc_motor": a DC motor's angle, speed and current, h = 0.05 s;
    /// - "batch_reactor": the unstable batch reactor of Rosenbrock,
    ///   4 states, 2 inputs, h = 0.05 s;
    /// - "cart_pole": a cart-pole linearised about upright, 4 states,
    ///   h = 0.02 s;
    /// - "mass_chain_3", "mass_chain_6": the oscillating masses of Wang and
    ///   Boyd (2010), 3 or 6 unit masses between walls (6 or 12 states),
    ///   h = 0.5 s; beyond the grid solver's four states (simulate, and
    ///   the schedule-only policies of compare).
    ///
    /// dt is the sampling period of the sampled ones.
    #[classmethod]
    fn preset(_cls: &Bound<'_, PyType>, name: &str) -> PyResult<System> {
        let s = guard(|| Ok(voi::preset(name)?))?;
        System::of_plant(
            &s,
            voi::model::preset_period(name),
            format!("preset {name}"),
        )
    }

    /// A TOML config file, read by the binaries' parser (--config): a
    /// [system] table (a plant), a [continuous] table (a continuous-time
    /// plant, sampled by the exact zero-order hold) or a [trigger] table (an
    /// abstract triggering problem). Unknown keys, wrong types and syntax
    /// errors raise ValueError with the line and column; a file that
    /// cannot be read raises the OSError of its kind (FileNotFoundError,
    /// PermissionError, IsADirectoryError).
    #[classmethod]
    fn from_toml(_cls: &Bound<'_, PyType>, path: std::path::PathBuf) -> PyResult<System> {
        // A file that cannot be read is the OSError of its kind
        // (FileNotFoundError, PermissionError, IsADirectoryError, …).
        let text = std::fs::read_to_string(&path).map_err(|e| {
            let err = PyErr::from(e);
            let py = _cls.py();
            // The CLI's message (docs/errors.md), as the OSError's text.
            let msg = format!("cannot read config {}: {}", path.display(), err.value(py));
            let kind = err.get_type(py);
            kind.call1((msg,)).map(PyErr::from_value).unwrap_or(err)
        })?;
        let c = guard(|| Ok(voi::config::parse_config(&text)?))?;
        System::of_config(c, format!("config {}", path.display()), &text)
    }

    /// As from_toml, from the text of a config.
    #[classmethod]
    fn from_toml_str(_cls: &Bound<'_, PyType>, text: &str) -> PyResult<System> {
        let c = guard(|| Ok(voi::config::parse_config(text)?))?;
        System::of_config(c, "config text".into(), text)
    }

    /// A continuous-time plant dx = (A x + B u) dt + dβ, E dβdβ' = W dt,
    /// sampled with period h by the exact zero-order hold and Van Loan's
    /// noise covariance (the [continuous] table of a config).
    ///
    /// Args:
    ///     A, B: the continuous-time A_c (n×n) and B_c (n×m).
    ///     W: noise intensity W_c (n×n, PSD).
    ///     Q, R, Qf, R0: weights of each sampled step, as for System().
    ///     h: the sampling period in seconds (> 0).
    ///     delay, horizon: τ and T in sampling periods.
    #[classmethod]
    #[pyo3(signature = (A, B, W, Q, R, *, h, delay, horizon, Qf=None, R0=None))]
    #[allow(non_snake_case)]
    fn continuous(
        _cls: &Bound<'_, PyType>,
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        W: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        h: Real,
        delay: Int,
        horizon: Int,
        Qf: Option<&Bound<'_, PyAny>>,
        R0: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<System> {
        let h = h.get("h")?;
        let (delay, horizon) = (delay.steps("delay")?, horizon.steps("horizon")?);
        let spec = ContinuousSpec {
            a: rows("A", A)?,
            b: rows("B", B)?,
            w: rows("W", W)?,
            q: rows("Q", Q)?,
            r: rows("R", R)?,
            qf: opt_rows("Qf", Qf)?,
            r0: opt_rows("R0", R0)?,
            h,
            delay,
            horizon,
        };
        let s = guard(|| Ok(spec.check()?))?;
        System::of_plant(&s, Some(h), format!("continuous, h = {h}"))
    }

    /// A python-control StateSpace: its A and B, with the noise and weights
    /// given here. The sensor sees the whole state, so sys must have
    /// C = I (n × n) and D = 0, as System.to_statespace() writes it; a
    /// square, invertible C is brought to C = I by the change of state
    /// x̃ = C x (Ã = C A C⁻¹, B̃ = C B; W, Q, Qf and R0 are then taken in
    /// x̃'s coordinates, those of the outputs); another C or D is refused
    /// (ValueError), not ignored. A control.TransferFunction is converted
    /// by control.ss first, and so taken when its realisation has as many
    /// outputs as states (a first-order one, say).
    ///
    /// What W is depends on the time base of sys:
    ///
    /// - a discrete-time sys (dt > 0 or dt=True) is taken as it is, and W
    ///   is the covariance of the noise added at each step (as System());
    /// - a continuous-time sys (dt = 0) is sampled with period h by the
    ///   exact zero-order hold, as System.continuous does, and W is the
    ///   noise intensity W_c (E dβ dβ' = W_c dt), whose per-step
    ///   covariance is Van Loan's integral; without h it is refused.
    ///
    /// The same W thus means different noise in the two cases. python-control
    /// is imported only here.
    ///
    /// Args:
    ///     sys: a control.StateSpace (or anything with A, B, C, D and dt).
    ///     W: per-step noise covariance (discrete sys) or noise intensity
    ///         (continuous sys), n×n PSD.
    ///     Q, R, Qf, R0, delay, horizon: as for System().
    ///     h: sampling period for a continuous-time sys.
    #[classmethod]
    #[pyo3(signature = (sys, W, Q, R, *, delay, horizon, Qf=None, R0=None, h=None))]
    #[allow(non_snake_case)]
    fn from_statespace(
        cls: &Bound<'_, PyType>,
        sys: &Bound<'_, PyAny>,
        W: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        delay: Int,
        horizon: Int,
        Qf: Option<&Bound<'_, PyAny>>,
        R0: Option<&Bound<'_, PyAny>>,
        h: Option<Real>,
    ) -> PyResult<System> {
        let h = Real::opt(h, "h")?;
        let py = cls.py();
        let mut sys = sys.clone();
        if !(sys.hasattr("A")? && sys.hasattr("B")?) {
            let control = py.import("control").map_err(|_| {
                PyTypeError::new_err(
                    "sys: expected a python-control StateSpace (an object with A, B and dt)",
                )
            })?;
            if sys.is_instance(&control.getattr("TransferFunction")?)? {
                sys = control.call_method1("ss", (sys,))?;
            } else {
                return Err(PyTypeError::new_err(format!(
                    "sys: expected a python-control StateSpace, got {}",
                    sys.get_type().name()?
                )));
            }
        }
        let (mut a, mut b) = (sys.getattr("A")?, sys.getattr("B")?);
        // C = I and D = 0: what the toolkit models (a sensor that sees the
        // state). A square, well-conditioned C is brought to C = I by the
        // change of state x̃ = C x (Ã = C A C⁻¹, B̃ = C B: the sensor sees
        // x̃, and W, Q, R0, Qf are taken in x̃'s coordinates); anything else
        // would be silently dropped: refuse it.
        let np = py.import("numpy")?;
        let n = rows("A", &a)?.len();
        let mut transformed = false;
        if sys.hasattr("C")? {
            let c = np.call_method1("asarray", (sys.getattr("C")?, np.getattr("float64")?))?;
            let shape: Vec<usize> = c.getattr("shape")?.extract()?;
            let identity = np
                .call_method1("array_equal", (&c, np.call_method1("eye", (n,))?))?
                .extract::<bool>()?;
            if shape == [n, n] && !identity {
                let linalg = np.getattr("linalg")?;
                let cond: f64 = linalg.call_method1("cond", (&c,))?.extract()?;
                if cond.is_finite() && cond < MAX_OUTPUT_MAP_CONDITION {
                    let c_inv = linalg.call_method1("inv", (&c,))?;
                    let matmul = np.getattr("matmul")?;
                    a = matmul.call1((matmul.call1((&c, &a))?, c_inv))?;
                    b = matmul.call1((&c, &b))?;
                    transformed = true;
                }
            }
        }
        for (name, want) in [("C", "the identity"), ("D", "zero")] {
            if !sys.hasattr(name)? || (name == "C" && transformed) {
                continue;
            }
            let m = sys.getattr(name)?;
            let target = if name == "C" {
                np.call_method1("eye", (n,))?
            } else {
                np.call_method1(
                    "zeros_like",
                    (np.call_method1("asarray", (&m, np.getattr("float64")?))?,),
                )?
            };
            let same_shape = np
                .call_method1("shape", (&m,))?
                .eq(np.call_method1("shape", (&target,))?)?;
            let equal = same_shape
                && np
                    .call_method1("array_equal", (&m, &target))?
                    .extract::<bool>()?;
            if !equal {
                return Err(Failure::input(format!(
                    "sys.{name}: must be {want} or, for C, square and invertible ({name} = {}): the sensor sees the whole state, so an output map of fewer outputs than states is not modelled; give ss(A, B, eye(n), 0) (System.to_statespace() writes one)",
                    m.repr().map(|r| r.to_string().replace('\n', " ")).unwrap_or_default()
                ))
                .into_pyerr());
            }
        }
        let dt = sys.getattr("dt")?;
        // dt: True = discrete with an unspecified period, a positive
        // number = discrete with that period, 0 = continuous, None =
        // unspecified.
        let discrete_dt: Option<Option<f64>> = if dt.is_none() {
            return Err(Failure::input(
                "sys.dt = None: the time base is unspecified; give a discrete-time StateSpace (dt > 0) or a continuous one (dt = 0) with h",
            )
            .into_pyerr());
        } else if dt.is_instance_of::<pyo3::types::PyBool>() {
            if dt.extract::<bool>()? {
                Some(None)
            } else {
                None
            }
        } else {
            let d: f64 = dt.extract()?;
            if d > 0.0 {
                Some(Some(d))
            } else if d == 0.0 {
                None
            } else {
                return Err(
                    Failure::input(format!("sys.dt = {d}: must be 0, positive or True"))
                        .into_pyerr(),
                );
            }
        };
        match discrete_dt {
            Some(period) => {
                if h.is_some() {
                    return Err(Failure::input(
                        "h: only for a continuous-time sys (this one is discrete: its dt is the period)",
                    )
                    .into_pyerr());
                }
                let spec = plant_spec(&a, &b, W, Q, R, delay, horizon, Qf, R0)?;
                let s = guard(|| Ok(spec.check()?))?;
                System::of_plant(&s, period, "python-control StateSpace".into())
            }
            None => match h {
                Some(h) => {
                    System::continuous(cls, &a, &b, W, Q, R, Real::Value(h), delay, horizon, Qf, R0)
                }
                None => Err(Failure::input(
                    "sys is a continuous-time StateSpace (dt = 0): give h= to sample it by the exact zero-order hold, or pass control.c2d(sys, h)",
                )
                .into_pyerr()),
            },
        }
    }

    /// An abstract triggering problem (the [trigger] table of a config):
    /// error dynamics η_{k+1} = A η_k + w_k (reset by a send), noise
    /// covariance W, a constant stage weight M (stage cost η'Mη),
    /// K stages and the covariance of η_0 (default 0). Costs are then per
    /// stage (V_0/K) and simulate() is not available.
    #[classmethod]
    #[pyo3(name = "abstract", signature = (A, W, M, *, stages, eta0_cov=None))]
    #[allow(non_snake_case)]
    fn abstract_problem(
        _cls: &Bound<'_, PyType>,
        A: &Bound<'_, PyAny>,
        W: &Bound<'_, PyAny>,
        M: &Bound<'_, PyAny>,
        stages: Int,
        eta0_cov: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<System> {
        let stages = stages.steps("stages")?;
        let spec = TriggerSpec {
            a: rows("A", A)?,
            w: rows("W", W)?,
            m: rows("M", M)?,
            stages,
            eta0_cov: opt_rows("eta0_cov", eta0_cov)?,
        };
        let t = guard(|| Ok(spec.check()?))?;
        Ok(System {
            model: Model::Abstract(t),
            dt: None,
            source: "abstract".into(),
        })
    }

    /// The plant as a discrete-time python-control StateSpace (A, B, C = I,
    /// D = 0, dt = the sampling period when known, else True).
    fn to_statespace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.plant("to_statespace")?;
        let control = py.import("control")?;
        let np = py.import("numpy")?;
        let spec = n.system.spec();
        let (a, b) = (matrix(py, &spec.a)?, matrix(py, &spec.b)?);
        let c = np.call_method1("eye", (n.system.n(),))?;
        let d = np.call_method1("zeros", ((n.system.n(), n.system.m()),))?;
        let kwargs = pyo3::types::PyDict::new(py);
        match self.dt {
            Some(h) => kwargs.set_item("dt", h)?,
            None => kwargs.set_item("dt", true)?,
        }
        control.call_method("ss", (a, b, c, d), Some(&kwargs))
    }

    /// The config as TOML text (a [system] or [trigger] table), as the
    /// binaries read it: System.from_toml_str(s.to_toml()) is the same
    /// system, bit for bit.
    fn to_toml(&self) -> PyResult<String> {
        #[derive(serde::Serialize)]
        struct File {
            #[serde(skip_serializing_if = "Option::is_none")]
            system: Option<SystemSpec>,
            #[serde(skip_serializing_if = "Option::is_none")]
            trigger: Option<TriggerSpec>,
        }
        let file = match &self.model {
            Model::Plant(n) => File {
                system: Some(n.system.spec()),
                trigger: None,
            },
            Model::Abstract(t) => File {
                system: None,
                trigger: Some(t.spec().ok_or_else(|| {
                    Failure::Internal(
                        "a problem with stage-dependent weights has no [trigger] table".into(),
                    )
                    .into_pyerr()
                })?),
            },
        };
        toml::to_string(&file).map_err(|e| Failure::Internal(format!("TOML: {e}")).into_pyerr())
    }

    /// The stage weights M_k = (A^τ)'Γ_{k+τ}A^τ of the triggering problem
    /// (the weight of the sensor error in stage k's cost, η'M_kη), k = 0..K−1,
    /// as a K×n×n array.
    fn stage_weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let t = self.model.trigger();
        let n = t.n();
        let k = t.stages();
        let mut v = Vec::with_capacity(k * n * n);
        for s in 0..k {
            let m = t.m(s);
            for i in 0..n {
                for j in 0..n {
                    v.push(m[(i, j)]);
                }
            }
        }
        let arr = numpy::ndarray::Array3::from_shape_vec((k, n, n), v)
            .map_err(|e| Failure::Internal(e.to_string()).into_pyerr())?;
        Ok(numpy::IntoPyArray::into_pyarray(arr, py))
    }

    /// "plant" or "abstract".
    #[getter]
    fn kind(&self) -> &'static str {
        match self.model {
            Model::Plant(_) => "plant",
            Model::Abstract(_) => "abstract",
        }
    }
    /// Plant matrix A (for an abstract problem: its error dynamics A).
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match &self.model {
            Model::Plant(n) => matrix(py, &n.system.spec().a),
            Model::Abstract(t) => matrix(py, &voi::linalg::to_rows(t.a())),
        }
    }
    /// Input matrix B (None for an abstract problem).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.plant_matrix(py, |s| s.b.clone())
    }
    /// Process-noise covariance W.
    #[getter(W)]
    fn w<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match &self.model {
            Model::Plant(n) => matrix(py, &n.system.spec().w),
            Model::Abstract(t) => matrix(py, &voi::linalg::to_rows(t.w())),
        }
    }
    /// State weight Q (None for an abstract problem).
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.plant_matrix(py, |s| s.q.clone())
    }
    /// Input weight R (None for an abstract problem).
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.plant_matrix(py, |s| s.r.clone())
    }
    /// Terminal weight Qf (None for an abstract problem).
    #[getter(Qf)]
    fn qf<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.plant_matrix(py, |s| s.qf.clone().unwrap_or_default())
    }
    /// Covariance R0 of x_0 (None for an abstract problem).
    #[getter(R0)]
    fn r0<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.plant_matrix(py, |s| s.r0.clone().unwrap_or_default())
    }
    /// Network delay τ in steps (None for an abstract problem).
    #[getter]
    fn delay(&self) -> Option<usize> {
        match &self.model {
            Model::Plant(n) => Some(n.system.delay()),
            Model::Abstract(_) => None,
        }
    }
    /// Horizon T in steps (None for an abstract problem).
    #[getter]
    fn horizon(&self) -> Option<usize> {
        match &self.model {
            Model::Plant(n) => Some(n.system.horizon()),
            Model::Abstract(_) => None,
        }
    }
    /// State dimension n.
    #[getter]
    fn n(&self) -> usize {
        self.model.trigger().n()
    }
    /// Input dimension m (None for an abstract problem).
    #[getter]
    fn m(&self) -> Option<usize> {
        match &self.model {
            Model::Plant(n) => Some(n.system.m()),
            Model::Abstract(_) => None,
        }
    }
    /// Number of decision stages K (T − τ + 1 for a plant).
    #[getter]
    fn stages(&self) -> usize {
        self.model.trigger().stages()
    }
    /// Sampling period in seconds, when known (continuous-time plants,
    /// StateSpace with a numeric dt, the sampled presets), else None.
    #[getter]
    fn dt(&self) -> Option<f64> {
        self.dt
    }
    /// Value equality: the same plant (or abstract problem), bit for bit,
    /// and the same sampling period dt; where it came from does not count.
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> PyResult<bool> {
        match other.cast::<System>() {
            Ok(o) => Ok(self.key()? == o.get().key()?),
            Err(_) => Ok(false),
        }
    }
    fn __hash__(&self) -> PyResult<u64> {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.key()?.hash(&mut h);
        Ok(h.finish())
    }
    /// Pickling and copying: the config text (which rebuilds the system bit
    /// for bit), the sampling period and the origin.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let this = slf.get();
        let ctor = slf.get_type().getattr("_from_state")?;
        let args = (this.to_toml()?, this.dt, this.source.clone()).into_pyobject(py)?;
        PyTuple::new(py, [ctor, args.into_any()])
    }
    /// The inverse of __reduce__ (not for direct use).
    #[classmethod]
    fn _from_state(
        _cls: &Bound<'_, PyType>,
        toml: &str,
        dt: Option<f64>,
        source: String,
    ) -> PyResult<System> {
        let c = guard(|| Ok(voi::config::parse_config(toml)?))?;
        let mut s = System::of_config(c, source, toml)?;
        s.dt = dt;
        Ok(s)
    }

    fn __repr__(&self) -> String {
        match &self.model {
            Model::Plant(n) => format!(
                "voi.System(n={}, m={}, delay={}, horizon={}, from {})",
                n.system.n(),
                n.system.m(),
                n.system.delay(),
                n.system.horizon(),
                self.source
            ),
            Model::Abstract(t) => format!(
                "voi.System(abstract, n={}, stages={}, from {})",
                t.n(),
                t.stages(),
                self.source
            ),
        }
    }
}
