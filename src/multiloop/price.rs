//! The decentralised price scheme's calibration: the price θ at which the
//! loops' mean attempt rate equals c/N.

use super::*;
use crate::error::{Error, Result};
use crate::linalg::trace_prod;
use serde::{Deserialize, Serialize};

/// Settings of [`calibrate_price`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PriceOptions {
    /// Calibrate on `sample` loops only, evenly spread over the loop
    /// indices (loop ⌊j·N/sample⌋ for j < sample; capacity scaled to
    /// round(c · sample / N)); None: all loops.
    pub sample: Option<usize>,
    /// Stop when |rate − c/N| ≤ tolerance · c/N.
    pub tolerance: f64,
    /// Bisection steps at most.
    pub max_iterations: usize,
    /// Steps run before each calibration run's rate is counted (0: from
    /// η = 0 on); set it to the burn-in of the runs the price is for.
    #[serde(default)]
    pub burn_in: usize,
}

impl Default for PriceOptions {
    fn default() -> Self {
        PriceOptions {
            sample: None,
            tolerance: 1e-3,
            max_iterations: 60,
            burn_in: 0,
        }
    }
}

/// The price found by [`calibrate_price`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PriceCalibration {
    pub theta: f64,
    /// Mean send-attempt rate of the calibration run at θ.
    pub rate: f64,
    /// c / N.
    pub target: f64,
    /// Simulation runs used.
    pub runs: usize,
    /// Loops and capacity of the calibration runs.
    pub loops: usize,
    pub capacity: usize,
}

/// Finds by bisection the price θ at which the loops' mean send-attempt
/// rate of the price scheme equals c/N on a calibration run of `steps`
/// steps with seed `seed` (use another seed for the run that follows).
/// The rate is non-increasing in θ. c = 0 is refused (no finite price
/// silences every loop); c ≥ N gives θ = −1 (every loop always attempts,
/// and all are delivered).
pub fn calibrate_price(
    types: &[LoopType],
    assignment: &[u32],
    capacity: usize,
    steps: usize,
    seed: u64,
    opts: &PriceOptions,
) -> Result<PriceCalibration> {
    check_inputs(types, assignment)?;
    check_steps(steps)?;
    let nl = assignment.len();
    if capacity == 0 {
        return Err(Error::param(
            "capacity",
            0,
            "a price can only be calibrated for a capacity of at least 1",
        ));
    }
    if !(opts.tolerance > 0.0 && opts.tolerance.is_finite()) {
        return Err(Error::param("tolerance", opts.tolerance, "must be > 0"));
    }
    let target = capacity as f64 / nl as f64;
    let sample = opts.sample.unwrap_or(nl).min(nl);
    if sample == 0 {
        return Err(Error::param("sample", 0, "must be at least 1"));
    }
    // Loops evenly spread over the index range (the types of a systems
    // list come in blocks), each with the stream of its new index.
    let sub: Vec<u32> = (0..sample)
        .map(|j| assignment[(j as u128 * nl as u128 / sample as u128) as usize])
        .collect();
    let sub = &sub[..];
    let c_sub = ((capacity as f64 * sample as f64 / nl as f64).round() as usize).max(1);
    let mut runs = 0;
    let mut rate_at = |theta: f64| -> Result<f64> {
        runs += 1;
        let r = simulate_after_burn_in(
            types,
            sub,
            c_sub,
            Scheduler::Price { theta },
            opts.burn_in,
            steps,
            seed,
        )?;
        Ok(r.summary.attempt_rate)
    };
    if capacity >= nl {
        let rate = rate_at(-1.0)?;
        return Ok(PriceCalibration {
            theta: -1.0,
            rate,
            target: 1.0,
            runs,
            loops: sample,
            capacity: c_sub,
        });
    }
    let close = |r: f64| (r - target).abs() <= opts.tolerance * target;
    let mut lo = 0.0;
    let mut r_lo = rate_at(lo)?;
    let mean_scale = types
        .iter()
        .map(|t| {
            let n = t.n;
            trace_prod(&from_row_major(n, &t.m), &from_row_major(n, &t.w))
        })
        .sum::<f64>()
        / types.len() as f64;
    let mut hi = mean_scale.max(1e-12);
    let mut r_hi = rate_at(hi)?;
    let mut doublings = 0;
    while r_hi > target {
        lo = hi;
        r_lo = r_hi;
        hi *= 2.0;
        r_hi = rate_at(hi)?;
        doublings += 1;
        if doublings > 200 || !hi.is_finite() {
            return Err(Error::param(
                "capacity",
                capacity,
                "no finite price brings the attempt rate down to c/N",
            ));
        }
    }
    let mut best = if (r_lo - target).abs() < (r_hi - target).abs() {
        (lo, r_lo)
    } else {
        (hi, r_hi)
    };
    for _ in 0..opts.max_iterations {
        if close(best.1) {
            break;
        }
        let mid = 0.5 * (lo + hi);
        let r = rate_at(mid)?;
        if (r - target).abs() < (best.1 - target).abs() {
            best = (mid, r);
        }
        if r > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(PriceCalibration {
        theta: best.0,
        rate: best.1,
        target,
        runs,
        loops: sample,
        capacity: c_sub,
    })
}
