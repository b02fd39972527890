//! `voi.simulate`: the Monte Carlo of `simulate --json`, by the library
//! calls that binary makes (`voi_solvers::build` on the problem of the
//! simulated channel, `voi::montecarlo::run_with_channel`), returned as the
//! dict of its JSON object.

use crate::args::{system_arg, Int, Real};
use crate::convert::to_py;
use crate::run::{interruptible, Failure};
use pyo3::exceptions::PyUserWarning;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use voi::montecarlo::{Channel, Loss, McConfig};
use voi_solvers::{PolicyId, SolveParams};

/// The keys a channel dict may have.
const CHANNEL_KEYS: &[&str] = &["delay_pmf", "loss", "gilbert_elliott", "acks"];

/// A delay pmf: `{delay: probability}`, a sequence of (delay, probability)
/// pairs, or the CLI's text `D=P,D=P`.
fn pmf(obj: &Bound<'_, PyAny>) -> PyResult<Vec<(usize, f64)>> {
    if obj.is_instance_of::<PyString>() {
        let text: String = obj.extract()?;
        return text
            .split(',')
            .map(|item| {
                let bad = || {
                    Failure::input(format!(
                        "delay_pmf {text}: `{item}` is not DELAY=PROBABILITY (e.g. 2=0.7,3=0.3)"
                    ))
                    .into_pyerr()
                };
                let (d, p) = item.trim().split_once('=').ok_or_else(bad)?;
                Ok((
                    d.trim().parse().map_err(|_| bad())?,
                    p.trim().parse().map_err(|_| bad())?,
                ))
            })
            .collect();
    }
    let pairs: Vec<Bound<'_, PyAny>> = if let Ok(d) = obj.cast::<PyDict>() {
        d.items().into_iter().collect()
    } else {
        obj.try_iter()
            .map_err(|_| {
                Failure::input("delay_pmf: give {delay: probability, ...}, e.g. {2: 0.7, 3: 0.3}")
                    .into_pyerr()
            })?
            .collect::<PyResult<_>>()?
    };
    pairs
        .iter()
        .map(|item| {
            // A tuple, or any other two-item sequence (a list: JSON's pairs).
            let pair = item
                .extract::<(usize, f64)>()
                .or_else(|_| match item.extract::<Vec<Bound<'_, PyAny>>>() {
                    Ok(v) if v.len() == 2 => Ok((v[0].extract()?, v[1].extract()?)),
                    _ => Err(pyo3::exceptions::PyValueError::new_err("not a pair")),
                });
            pair.map_err(|_| {
                Failure::input(format!(
                    "delay_pmf: {} is not a (delay, probability) pair with a delay ≥ 0 in steps (e.g. {{2: 0.7, 3: 0.3}})",
                    item.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
                .into_pyerr()
            })
        })
        .collect()
}

/// The channel of a dict (keys [`CHANNEL_KEYS`]), as simulate's options
/// build it; None is the system's constant delay without loss.
fn channel(obj: Option<&Bound<'_, PyAny>>, tau: usize) -> PyResult<Channel> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Channel::constant(tau));
    };
    let d = obj.cast::<PyDict>().map_err(|_| {
        Failure::input(format!(
            "channel: give a dict with any of the keys {}",
            CHANNEL_KEYS.join(", ")
        ))
        .into_pyerr()
    })?;
    for k in d.keys() {
        let k: String = k.str()?.to_string();
        if !CHANNEL_KEYS.contains(&k.as_str()) {
            return Err(Failure::input(format!(
                "channel: unknown key `{k}`; allowed: {}",
                CHANNEL_KEYS.join(", ")
            ))
            .into_pyerr());
        }
    }
    let get = |k: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
        Ok(d.get_item(k)?.filter(|v| !v.is_none()))
    };
    let delay = match get("delay_pmf")? {
        Some(p) => pmf(&p)?,
        None => vec![(tau, 1.0)],
    };
    let number = |name: &str, v: &Bound<'_, PyAny>| -> PyResult<f64> {
        v.extract::<f64>()
            .map_err(|_| Failure::input(format!("channel: {name}: expected a number")).into_pyerr())
    };
    let loss = match (get("loss")?, get("gilbert_elliott")?) {
        (Some(_), Some(_)) => {
            return Err(
                Failure::input("channel: give either loss or gilbert_elliott, not both")
                    .into_pyerr(),
            )
        }
        (Some(p), None) => Loss::Bernoulli(number("loss", &p)?),
        (None, Some(g)) => {
            let bad = || {
                Failure::input(
                    "channel: gilbert_elliott: give four numbers (p_gb, p_bg, loss_good, loss_bad) or a dict with those keys",
                )
                .into_pyerr()
            };
            let v: Vec<f64> = if let Ok(gd) = g.cast::<PyDict>() {
                ["p_gb", "p_bg", "loss_good", "loss_bad"]
                    .iter()
                    .map(|k| match gd.get_item(k)? {
                        Some(x) => number(k, &x),
                        None => Err(bad()),
                    })
                    .collect::<PyResult<_>>()?
            } else {
                g.extract().map_err(|_| bad())?
            };
            let [p_gb, p_bg, loss_good, loss_bad] = v[..] else {
                return Err(bad());
            };
            Loss::GilbertElliott {
                p_gb,
                p_bg,
                loss_good,
                loss_bad,
            }
        }
        (None, None) => Loss::None,
    };
    let acks = match get("acks")? {
        Some(a) => a.is_truthy()?,
        None => false,
    };
    let ch = Channel { delay, loss, acks };
    ch.check().map_err(|e| Failure::from(e).into_pyerr())?;
    Ok(ch)
}

/// Monte Carlo of one triggering policy on the plant.
///
/// Estimates, per step, the send rate, the mse of the controller's
/// estimate, the LQG cost and the total cost Ψ = LQG cost + θ · rate, with
/// standard errors and 95 % confidence intervals, over independent trials
/// of the whole horizon (common random numbers: the same seed gives every
/// policy the same noise).
///
/// Parameters
/// ----------
/// system : voi.System
///     A plant (not an abstract problem).
/// policy : str
///     A label: optimal, voip, voip_loss_aware, voip_tuned, aoi,
///     age_optimal, periodic, always or never (``voi.POLICIES``); periodic
///     also as ``"periodic:P"`` or ``"periodic:P:OFFSET"``. voip_tuned is
///     the proxy with its own threshold θ′ ≤ θ, found by a search on the
///     grid first, or beyond four states by paired Monte Carlo (MODEL.md
///     §10; the record's ``threshold``).
/// theta : float, optional
///     The transmission cost θ; needed by optimal, the voip rules, aoi and
///     age_optimal; default 0 for the others (where it only enters the
///     total cost).
/// trials : int, default 1000
///     Number of trials (at least 1; their results must fit the memory the
///     machine has available).
/// seed : int, default 0
///     Seed of the random streams, in [0, 2^64).
/// period, offset : int, default 1 and 0
///     The periodic schedule: send iff k ≡ offset (mod period).
/// grid, grade : optional
///     The exact solve behind policy optimal, as for ``voi.solve``.
/// channel : dict, optional
///     None: the system's constant delay, no loss. Else any of
///     ``delay_pmf`` ({delay: probability}, pairs, or "2=0.7,3=0.3"),
///     ``loss`` (i.i.d. loss probability), ``gilbert_elliott`` ((p_gb, p_bg,
///     loss_good, loss_bad) bursts) and ``acks`` (bool: the sensor learns
///     of each loss at once); optimal and voip_loss_aware are then built
///     for that channel.
///
/// Returns
/// -------
/// dict
///     ``policy`` (the label), ``theta``, ``period``, ``offset``,
///     ``trials``, ``seed``, ``rate``, ``rate_se``, ``mse``, ``mse_se``,
///     ``lqg_cost``, ``lqg_cost_se``, ``total_cost``, ``total_cost_se``,
///     ``ci95`` (a dict of [low, high] per quantity), ``delay``,
///     ``horizon``, ``system`` (its matrices), ``channel`` (``loss`` is None
///     without loss), ``rule_built_for`` (the problem the rule was built
///     on, as its definition says: the configured system, or the simulated
///     channel's DP problem) and ``version``. A quantity that is the same
///     in every trial has a standard error of exactly 0.
///
/// Raises
/// ------
/// ValueError, TypeError, KeyboardInterrupt
///     Bad input; a wrong type; Ctrl-C (the run stops within a trial).
///
/// Warns
/// -----
/// UserWarning
///     When the delay exceeds the horizon (no packet arrives in time).
///
/// Notes
/// -----
/// The same run and the same numbers as the command-line simulator, bit
/// for bit, for any thread count. Runs without the GIL.
#[pyfunction]
#[pyo3(signature = (system, policy, *, theta=None, trials=Int::Value(1000), seed=Int::Value(0), period=Int::Value(1), offset=Int::Value(0), grid=None, grade=None, channel=None))]
#[pyo3(
    text_signature = "(system, policy, *, theta=None, trials=1000, seed=0, period=1, offset=0, grid=None, grade=None, channel=None)"
)]
pub fn simulate<'py>(
    py: Python<'py>,
    system: &Bound<'py, PyAny>,
    policy: &str,
    theta: Option<Real>,
    trials: Int,
    seed: Int,
    period: Int,
    offset: Int,
    grid: Option<Int>,
    grade: Option<Real>,
    channel: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let system = system_arg(system)?;
    let system = system.get();
    let theta = Real::opt(theta, "theta")?;
    let grade = Real::opt(grade, "grade")?;
    let ncs = system.plant("simulate")?;
    let sys = &ncs.system;
    let trials: usize = match trials {
        Int::Value(v) if v < 1 => {
            return Err(Failure::input(format!("trials = {v}: must be at least 1")).into())
        }
        t => t.size("trials", "a number of trials in [1, 2^64)")?,
    };
    let seed: u64 = seed.within("seed", 0, u64::MAX as i128, "an integer in [0, 2^64)")?;
    let (period, offset) = (period.steps("period")?, offset.steps("offset")?);
    let grid = grid
        .map(|g| g.size("grid", "an odd number of nodes per axis, at least 9"))
        .transpose()?;
    if let Some(t) = theta {
        voi::policy::check_theta(t).map_err(Failure::from)?;
    }
    // "periodic:P[:OFFSET]" as a shorthand of period=P, offset=OFFSET.
    let (name, period, offset) = match policy.strip_prefix("periodic:") {
        Some(rest) => {
            let bad = || {
                Failure::input(format!(
                    "policy = {policy}: give periodic:P or periodic:P:OFFSET with integers P ≥ 1 and OFFSET ≥ 0"
                ))
            };
            let mut it = rest.split(':');
            let p: i64 = it.next().and_then(|p| p.parse().ok()).ok_or_else(bad)?;
            let o: i64 = match it.next() {
                Some(o) => o.parse().map_err(|_| bad())?,
                None => 0,
            };
            ("periodic", p, o)
        }
        None => (policy, period, offset),
    };
    if period < 0 || offset < 0 {
        let (what, v) = if period < 0 {
            ("period", period)
        } else {
            ("offset", offset)
        };
        return Err(Failure::input(format!("{what} = {v}: must be a non-negative integer")).into());
    }
    let (period, offset) = (period as usize, offset as usize);
    if sys.delay_exceeds_horizon() {
        let msg = format!(
            "delay {} exceeds horizon {}: no packet arrives in time, no policy can matter",
            sys.delay(),
            sys.horizon()
        );
        let msg = std::ffi::CString::new(msg).unwrap_or_default();
        PyErr::warn(py, &py.get_type::<PyUserWarning>(), &msg, 1)?;
    }
    let ch = self::channel(channel, sys.delay())?;
    let json = interruptible(py, |cancel| {
        let id = PolicyId::parse(name, period, offset)?;
        if id.needs_theta() && theta.is_none() {
            return Err(Failure::input(format!(
                "theta = (missing): policy `{}` needs a transmission cost: pass theta=X",
                id.name()
            )));
        }
        let theta_or_0 = theta.unwrap_or(0.0);
        let params = SolveParams {
            cancel: Some(cancel.clone()),
            ..SolveParams::default()
        };
        let opts =
            voi_solvers::simulate::rule_options(&ncs.trigger, id, theta_or_0, params, grid, grade)?;
        let theta = theta.unwrap_or(0.0);
        let cfg = McConfig {
            trials,
            seed,
            trace_trial: None,
        };
        let sim =
            voi_solvers::simulate::simulate_policy(ncs, id, theta, &ch, &cfg, &opts, cancel, None)?;
        Ok(sim.record(sys, &ch, seed).json())
    })?;
    to_py(py, &json)
}
