//! Many loops, one channel: N heterogeneous control loops share a channel
//! that carries at most c packets per step (issue 7).
//!
//! Every loop i is the reduced model of MODEL.md §4 in stationary form,
//!
//! ```text
//! η^i_{k+1} = (1 − δ̄^i_k) A_i η^i_k + w^i_k,     w ~ N(0, W_i),   η^i_0 = 0,
//! ```
//!
//! where δ̄ = 1 iff loop i's packet was sent **and delivered** at step k. The
//! scheduling-dependent stage cost is (1 − δ̄) η'M_iη with
//! M_i = (A_i^{τ_i})'Γ_i A_i^{τ_i}, Γ_i = L'ΛL of the DARE. The constant
//! delay τ_i needs no packet queue: the reduction puts it into M_i (and the
//! constant below), so a delivered packet simply restarts η at the sensor.
//! The per-loop average LQG cost per step is
//!
//! ```text
//! J_i = tr(P_i W_i) + tr(Γ_i Σ_{τ_i}) + mean_k (1 − δ̄^i_k) η_k'M_i η_k,
//! Σ_j = Σ_{r<j} A^r W A^r'.
//! ```
//!
//! Storage is struct-of-arrays; loops of one [`LoopType`] share its
//! matrices, a loop stores only its type index, η, its random stream and
//! its accumulators ([`bytes_per_loop`]). The state dimension n ≤ 3 is
//! common to all loops of a run and dispatched to fixed-size code.
//!
//! Determinism: loop i draws its noise from its own stream seeded from
//! (seed, i) (as [`trial_rng`]), the scheduler's randomness comes from a
//! stream per (seed, step); every per-loop update is independent of the
//! others and every total is reduced in loop order, so results are
//! bit-for-bit identical for any number of rayon threads. The noise of a
//! loop does not depend on the scheduler: comparisons between schedulers
//! use common random numbers.

use crate::error::{Error, Result};
use crate::linalg::{mat_pow, psd_factor, symmetrize, to_row_major, trace_prod, Matrix};
use crate::model::System;
use crate::montecarlo::trial_rng;
use crate::problem::{StageWeights, TriggerProblem};
use faer::Mat;
use rand::Rng;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

/// Below this many loops a step runs on one thread.
const SERIAL_LOOPS: usize = 1 << 14;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Largest supported state dimension: the many-loop simulation runs only
/// on the fixed-size paths of [`crate::fixed`].
pub const MAX_DIM: usize = crate::fixed::FIXED_MAX;

/// Salt of the scheduler's per-step streams (kept away from the loops').
const SCHED_SALT: u64 = 0x7363_6865_6475_6c65;
/// Salt of a family's type-assignment stream.
const ASSIGN_SALT: u64 = 0x6173_7369_676e_6d74;

/// One kind of loop: the matrices its loops share.
#[derive(Debug, Clone)]
pub struct LoopType {
    /// State dimension n.
    pub n: usize,
    /// A, row-major n×n.
    pub a: Vec<f64>,
    /// W, row-major.
    pub w: Vec<f64>,
    /// S with S S' = W (symmetric PSD factor), row-major.
    pub w_factor: Vec<f64>,
    /// M = (A^τ)'Γ A^τ, row-major.
    pub m: Vec<f64>,
    /// tr(P W) + tr(Γ Σ_τ): the policy-independent cost per step.
    pub constant: f64,
    /// Delay τ.
    pub tau: usize,
    /// Spectral radius of A (< 1: stable open loop).
    pub spectral_radius: f64,
}

fn from_row_major(n: usize, v: &[f64]) -> Matrix {
    Mat::from_fn(n, n, |i, j| v[i * n + j])
}

impl LoopType {
    /// The stationary loop type of a system (DARE of (A, B, Q, R); W; τ).
    /// The horizon, Qf and R0 of the system are not used.
    pub fn from_system(sys: &System) -> Result<LoopType> {
        let n = sys.n();
        if n == 0 || n > MAX_DIM {
            return Err(Error::param(
                "state dimension",
                n,
                "the multi-loop simulator supports n = 1, 2 or 3",
            ));
        }
        let tau = sys.delay;
        let crate::problem::StationaryReduction {
            weight: m,
            constant,
            ..
        } = crate::problem::stationary_reduction(sys)?;
        let m_rm = to_row_major(&m);
        if !constant.is_finite() || m_rm.iter().any(|x| !x.is_finite()) {
            return Err(Error::Overflow {
                what: "stage weight M = (A^τ)'Γ A^τ".into(),
                stage: tau,
            });
        }
        let s = psd_factor("W", &sys.w)?;
        let spectral_radius = sys
            .a
            .eigenvalues()
            .map_err(|_| Error::Eigen { field: "A".into() })?
            .iter()
            .map(|l| l.re.hypot(l.im))
            .fold(0.0, f64::max);
        Ok(LoopType {
            n,
            a: to_row_major(&sys.a),
            w: to_row_major(&sys.w),
            w_factor: to_row_major(&s),
            m: m_rm,
            constant,
            tau,
            spectral_radius,
        })
    }

    /// The stationary triggering problem of this type (constant weight M,
    /// η_0 = 0), for the solvers.
    pub fn trigger_problem(&self) -> TriggerProblem {
        let n = self.n;
        let a = from_row_major(n, &self.a);
        let a_tau = mat_pow(&a, self.tau);
        TriggerProblem {
            a,
            w: from_row_major(n, &self.w),
            weights: StageWeights::Constant(from_row_major(n, &self.m)),
            stages: 1,
            eta0_cov: Matrix::zeros(n, n),
            mse_weight: symmetrize(&(a_tau.transpose() * &a_tau)),
            loss: 0.0,
        }
    }

    /// tr(M Σ_a) for a = 0..=amax: the AoI score after a steps without a
    /// delivery.
    pub fn aoi_scores(&self, amax: usize) -> Vec<f64> {
        let mut t = AoiTable::new(self);
        while t.values.len() <= amax {
            t.extend(self);
        }
        t.values
    }
}

/// tr(M Σ_a), extended one age at a time (Σ_{a+1} = A Σ_a A' + W).
#[derive(Debug, Clone)]
struct AoiTable {
    sigma: Matrix,
    values: Vec<f64>,
}

impl AoiTable {
    fn new(t: &LoopType) -> AoiTable {
        AoiTable {
            sigma: Matrix::zeros(t.n, t.n),
            values: vec![0.0],
        }
    }
    fn extend(&mut self, t: &LoopType) {
        let a = from_row_major(t.n, &t.a);
        self.sigma = &a * &self.sigma * a.transpose() + from_row_major(t.n, &t.w);
        let m = from_row_major(t.n, &t.m);
        let v = trace_prod(&m, &self.sigma);
        // An unstable type's value leaves the range after many steps: it
        // stays the largest score, which is all a top-c choice needs.
        self.values.push(if v.is_finite() { v } else { f64::MAX });
    }
}

/// A per-type score function (type index, η) → score, for
/// [`Scheduler::TopExactVoi`].
pub type ScoreFn = Arc<ScoreFnDyn>;

/// The function behind a [`ScoreFn`].
pub type ScoreFnDyn = dyn Fn(usize, &[f64]) -> f64 + Send + Sync;

/// Who sends at each step.
#[derive(Clone)]
pub enum Scheduler {
    /// Centralised: the c loops of largest η'Mη (the VoI proxy).
    TopVoip,
    /// Centralised: the c loops of largest caller-supplied score, e.g. the
    /// exact value of sending η'Mη + G(Aη) − G(0) from a per-type DP.
    TopExactVoi(ScoreFn),
    /// Centralised: the c loops of largest tr(M C), C the covariance of η
    /// given the schedule alone (C ← (1−δ̄) A C A' + W, C_0 = 0).
    TopAoi,
    /// Loops (k·c + j) mod N, j < c, at step k.
    RoundRobin,
    /// c loops uniformly at random each step.
    Random,
    /// Decentralised: each loop attempts iff η'Mη > θ; if more than c
    /// attempt, c of them chosen uniformly at random are delivered and the
    /// rest are dropped (acknowledged: a dropped loop keeps its η).
    Price { theta: f64 },
}

impl std::fmt::Debug for Scheduler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Scheduler::Price { theta } => write!(f, "Price {{ theta: {theta} }}"),
            s => f.write_str(s.name()),
        }
    }
}

impl Scheduler {
    /// Short name (as in specs and tables).
    pub fn name(&self) -> &'static str {
        match self {
            Scheduler::TopVoip => "voip",
            Scheduler::TopExactVoi(_) => "exact",
            Scheduler::TopAoi => "aoi",
            Scheduler::RoundRobin => "round_robin",
            Scheduler::Random => "random",
            Scheduler::Price { .. } => "price",
        }
    }
    fn mode(&self) -> u8 {
        match self {
            Scheduler::TopVoip => VOIP,
            Scheduler::TopExactVoi(_) => EXACT,
            Scheduler::TopAoi => AOI,
            Scheduler::RoundRobin => RR,
            Scheduler::Random => RANDOM,
            Scheduler::Price { .. } => PRICE,
        }
    }
}

const VOIP: u8 = 0;
const EXACT: u8 = 1;
const AOI: u8 = 2;
const RR: u8 = 3;
const RANDOM: u8 = 4;
const PRICE: u8 = 5;

fn is_top(mode: u8) -> bool {
    matches!(mode, VOIP | EXACT | AOI)
}

/// Bytes of state per loop for a scheduler in dimension n (the simulator's
/// own arrays; the type tables are shared and not counted).
///
/// Every scheduler: η (8n), random stream (32), type index (4), cost
/// accumulator (8), attempt and delivery counters (4 + 4), score (8),
/// delivery flag (1). Top-c schedulers add the selection key (16: the
/// order-preserving score bits and the index), the AoI scheduler the age
/// (4), the random scheduler a permutation entry (4), the price scheme an
/// entry of its list of attempting loops (4).
pub fn bytes_per_loop_for(n: usize, scheduler: &Scheduler) -> usize {
    let common = 8 * n + std::mem::size_of::<Xoshiro256PlusPlus>() + 4 + 8 + 4 + 4 + 8 + 1;
    let extra = match scheduler.mode() {
        VOIP | EXACT => std::mem::size_of::<(u64, u32)>(),
        AOI => std::mem::size_of::<(u64, u32)>() + 4,
        RANDOM | PRICE => 4,
        _ => 0,
    };
    common + extra
}

/// The largest [`bytes_per_loop_for`] over the schedulers (the AoI
/// scheduler's): 81 + 8n bytes, 97 for n = 2.
pub fn bytes_per_loop(n: usize) -> usize {
    bytes_per_loop_for(n, &Scheduler::TopAoi)
}

/// The small summary of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub scheduler: String,
    /// θ of the price scheme (None for the others).
    pub theta: Option<f64>,
    pub loops: usize,
    pub steps: usize,
    pub capacity: usize,
    /// Mean over loops of J_i.
    pub mean_cost: f64,
    /// Standard error of that mean over loops.
    pub cost_se: f64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max_cost: f64,
    /// Index of the loop with the largest J_i (lowest index on ties).
    pub worst_loop: usize,
    /// Mean over loops and steps of the send attempts.
    pub attempt_rate: f64,
    /// Mean over loops and steps of the deliveries.
    pub delivery_rate: f64,
    pub attempts: u64,
    pub delivered: u64,
    /// Attempts that were not delivered (price scheme only).
    pub drops: u64,
    /// delivered / (c · steps); 0 when c = 0.
    pub utilisation: f64,
}

/// A run's summary and its per-loop vectors.
#[derive(Debug, Clone)]
pub struct MultiResult {
    pub summary: RunSummary,
    /// J_i per loop.
    pub costs: Vec<f64>,
    /// Send attempts per step, per loop.
    pub attempt_rates: Vec<f64>,
    /// Deliveries per step, per loop.
    pub delivery_rates: Vec<f64>,
}

/// Quantile q of sorted data (linear interpolation between order
/// statistics, the "type 7" rule).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Fixed-size copies of a type's matrices.
#[derive(Debug, Clone, Copy)]
struct Fixed<const D: usize> {
    a: [[f64; D]; D],
    s: [[f64; D]; D],
    m: [[f64; D]; D],
}

impl<const D: usize> Fixed<D> {
    fn of(t: &LoopType) -> Self {
        let get = |v: &[f64]| {
            let mut out = [[0.0; D]; D];
            for i in 0..D {
                for j in 0..D {
                    out[i][j] = v[i * D + j];
                }
            }
            out
        };
        Fixed {
            a: get(&t.a),
            s: get(&t.w_factor),
            m: get(&t.m),
        }
    }
}

#[inline(always)]
fn quad<const D: usize>(m: &[[f64; D]; D], x: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for i in 0..D {
        let mut r = 0.0;
        for j in 0..D {
            r += m[i][j] * x[j];
        }
        s += x[i] * r;
    }
    s
}

/// Order-preserving key of a score, smaller for larger scores (so that
/// an ascending selection on (key, index) takes the largest scores and,
/// among equal scores, the lower index). NaN counts as −∞.
#[inline(always)]
fn key_of(s: f64) -> u64 {
    let s = if s.is_nan() { f64::NEG_INFINITY } else { s };
    let b = s.to_bits();
    let ord = if b >> 63 == 1 { !b } else { b | (1 << 63) };
    !ord
}

/// Delivery flags.
const NONE: u8 = 0;
const DROPPED: u8 = 1;
const DELIVERED: u8 = 2;

/// The state of one run in dimension D.
struct State<const D: usize> {
    fixed: Vec<Fixed<D>>,
    eta: Vec<[f64; D]>,
    rng: Vec<Xoshiro256PlusPlus>,
    ty: Vec<u32>,
    cost: Vec<f64>,
    attempts: Vec<u32>,
    delivered: Vec<u32>,
    score: Vec<f64>,
    flag: Vec<u8>,
    /// Top-c: (key, index) of every loop, permuted by the selection.
    keys: Vec<(u64, u32)>,
    /// AoI: steps since the last delivery.
    age: Vec<u32>,
    /// Random: a permutation of the loops.
    perm: Vec<u32>,
    /// Price: the loops attempting this step.
    attempters: Vec<u32>,
}

/// Mutable views of one chunk of loops.
struct Chunk<'s, const D: usize> {
    start: usize,
    eta: &'s mut [[f64; D]],
    rng: &'s mut [Xoshiro256PlusPlus],
    ty: &'s [u32],
    cost: &'s mut [f64],
    attempts: &'s mut [u32],
    delivered: &'s mut [u32],
    score: &'s mut [f64],
    flag: &'s mut [u8],
    keys: &'s mut [(u64, u32)],
    age: &'s mut [u32],
}

/// Splits `v` into chunks of `size`, or gives `count` empty slices when
/// `v` is empty (an array the scheduler does not use).
fn split<T>(v: &mut [T], size: usize, count: usize) -> Vec<&mut [T]> {
    if v.is_empty() {
        (0..count).map(|_| <&mut [T]>::default()).collect()
    } else {
        v.chunks_mut(size).collect()
    }
}

/// A running simulation of N loops on one channel.
pub struct Simulation {
    types: Vec<LoopType>,
    scheduler: Scheduler,
    capacity: usize,
    seed: u64,
    step: usize,
    attempts_total: u64,
    delivered_total: u64,
    aoi: Vec<AoiTable>,
    state: StateDim,
}

enum StateDim {
    D1(State<1>),
    D2(State<2>),
    D3(State<3>),
}

// One variant per dimension of `crate::fixed` (the simulation has no
// generic path; `fixed_dim!` in `Simulation::new` picks the variant).
macro_rules! impl_from_state {
    ($($d:literal => $v:ident),*) => {
        $(impl From<State<$d>> for StateDim {
            fn from(s: State<$d>) -> StateDim {
                StateDim::$v(s)
            }
        })*
    };
}
impl_from_state!(1 => D1, 2 => D2, 3 => D3);

macro_rules! with_state {
    ($s:expr, $st:ident => $body:expr) => {
        match $s {
            StateDim::D1($st) => $body,
            StateDim::D2($st) => $body,
            StateDim::D3($st) => $body,
        }
    };
}

/// Checks the types and the assignment of a run; returns n.
fn check_inputs(types: &[LoopType], assignment: &[u32]) -> Result<usize> {
    if types.is_empty() {
        return Err(Error::param("types", 0, "give at least one loop type"));
    }
    let n = types[0].n;
    if let Some((i, t)) = types.iter().enumerate().find(|(_, t)| t.n != n) {
        return Err(Error::param(
            &format!("types[{i}] dimension"),
            t.n,
            &format!(
                "all loop types of a run must share one state dimension (types[0] has n = {n})"
            ),
        ));
    }
    if n == 0 || n > MAX_DIM {
        return Err(Error::param("state dimension", n, "must be 1, 2 or 3"));
    }
    if assignment.is_empty() {
        return Err(Error::param("loops", 0, "give at least one loop"));
    }
    if assignment.len() > u32::MAX as usize {
        return Err(Error::param(
            "loops",
            assignment.len(),
            "at most 2^32 − 1 loops",
        ));
    }
    if let Some((i, &t)) = assignment
        .iter()
        .enumerate()
        .find(|(_, &t)| t as usize >= types.len())
    {
        return Err(Error::param(
            &format!("assignment[{i}]"),
            t,
            &format!("is not a type index below {}", types.len()),
        ));
    }
    Ok(n)
}

impl Simulation {
    /// A run of `assignment.len()` loops (loop i of type `assignment[i]`)
    /// on a channel of capacity `capacity` packets per step. Every loop
    /// starts at η = 0. A capacity at or above N lets every loop through.
    pub fn new(
        types: &[LoopType],
        assignment: &[u32],
        capacity: usize,
        scheduler: Scheduler,
        seed: u64,
    ) -> Result<Simulation> {
        let n = check_inputs(types, assignment)?;
        if let Scheduler::Price { theta } = scheduler {
            if !theta.is_finite() {
                return Err(Error::param(
                    "theta",
                    theta,
                    "the price must be a finite number",
                ));
            }
        }
        let mode = scheduler.mode();
        let state = crate::fixed_dim!(
            n, D => StateDim::from(State::<D>::new(types, assignment, mode, seed)),
            _ => unreachable!("n ≤ MAX_DIM is checked by LoopType"),
        );
        let aoi = if mode == AOI {
            types.iter().map(AoiTable::new).collect()
        } else {
            Vec::new()
        };
        let mut sim = Simulation {
            types: types.to_vec(),
            scheduler,
            capacity,
            seed,
            step: 0,
            attempts_total: 0,
            delivered_total: 0,
            aoi,
            state,
        };
        sim.initial_scores();
        Ok(sim)
    }

    /// Number of loops N.
    pub fn loops(&self) -> usize {
        with_state!(&self.state, st => st.ty.len())
    }

    /// Steps run so far.
    pub fn steps(&self) -> usize {
        self.step
    }

    /// Bytes allocated per loop by this run's arrays.
    pub fn bytes_per_loop(&self) -> usize {
        bytes_per_loop_for(self.types[0].n, &self.scheduler)
    }

    fn initial_scores(&mut self) {
        if let Scheduler::TopExactVoi(f) = &self.scheduler {
            let f = f.clone();
            with_state!(&mut self.state, st => {
                let zero = vec![0.0; st.eta.first().map_or(0, |e| e.len())];
                for (i, s) in st.score.iter_mut().enumerate() {
                    *s = f(st.ty[i] as usize, &zero);
                }
                for (i, k) in st.keys.iter_mut().enumerate() {
                    *k = (key_of(st.score[i]), i as u32);
                }
            });
        }
    }

    /// Runs `steps` steps.
    pub fn run(&mut self, steps: usize) {
        for _ in 0..steps {
            self.step();
        }
    }

    /// One step: the scheduler's choice, then the fused update of every
    /// loop (stage cost, η, next score).
    pub fn step(&mut self) {
        let k = self.step;
        let c = self.capacity;
        let mode = self.scheduler.mode();
        let mut sched_rng = trial_rng(self.seed ^ SCHED_SALT, k as u64);
        if mode == AOI {
            // Ages after this step are at most k + 1.
            for (t, table) in self.types.iter().zip(&mut self.aoi) {
                while table.values.len() < k + 2 {
                    table.extend(t);
                }
            }
        }
        let theta = match self.scheduler {
            Scheduler::Price { theta } => theta,
            _ => 0.0,
        };
        let (att, del) =
            with_state!(&mut self.state, st => st.schedule(mode, c, k, theta, &mut sched_rng));
        self.attempts_total += att;
        self.delivered_total += del;
        let aoi: Vec<&[f64]> = self.aoi.iter().map(|t| t.values.as_slice()).collect();
        let ctx = Ctx {
            mode,
            step: k,
            capacity: c,
            aoi: &aoi,
            score_fn: match &self.scheduler {
                Scheduler::TopExactVoi(f) => Some(f.as_ref()),
                _ => None,
            },
        };
        with_state!(&mut self.state, st => st.update(&ctx));
        self.step += 1;
    }

    /// The summary and the per-loop vectors after the steps run so far.
    pub fn result(&self) -> MultiResult {
        let steps = self.step.max(1) as f64;
        let nl = self.loops();
        let (costs, attempt_rates, delivery_rates) = with_state!(&self.state, st => {
            let costs: Vec<f64> = (0..nl)
                .map(|i| self.types[st.ty[i] as usize].constant + st.cost[i] / steps)
                .collect();
            let ar: Vec<f64> = st.attempts.iter().map(|&a| a as f64 / steps).collect();
            let dr: Vec<f64> = st.delivered.iter().map(|&a| a as f64 / steps).collect();
            (costs, ar, dr)
        });
        let mean = costs.iter().sum::<f64>() / nl as f64;
        let var = if nl > 1 {
            costs.iter().map(|c| (c - mean) * (c - mean)).sum::<f64>() / (nl - 1) as f64
        } else {
            0.0
        };
        let mut worst = 0;
        for (i, &c) in costs.iter().enumerate() {
            if c > costs[worst] {
                worst = i;
            }
        }
        let mut sorted = costs.clone();
        sorted.sort_by(f64::total_cmp);
        let denom = (nl as f64) * steps;
        let summary = RunSummary {
            scheduler: self.scheduler.name().to_string(),
            theta: match self.scheduler {
                Scheduler::Price { theta } => Some(theta),
                _ => None,
            },
            loops: nl,
            steps: self.step,
            capacity: self.capacity,
            mean_cost: mean,
            cost_se: (var / nl as f64).sqrt(),
            p50: quantile_sorted(&sorted, 0.5),
            p90: quantile_sorted(&sorted, 0.9),
            p99: quantile_sorted(&sorted, 0.99),
            max_cost: costs[worst],
            worst_loop: worst,
            attempt_rate: self.attempts_total as f64 / denom,
            delivery_rate: self.delivered_total as f64 / denom,
            attempts: self.attempts_total,
            delivered: self.delivered_total,
            drops: self.attempts_total - self.delivered_total,
            utilisation: if self.capacity == 0 {
                0.0
            } else {
                self.delivered_total as f64 / (self.capacity as f64 * steps)
            },
        };
        MultiResult {
            summary,
            costs,
            attempt_rates,
            delivery_rates,
        }
    }
}

/// What the update of one step needs besides the state.
struct Ctx<'a> {
    mode: u8,
    step: usize,
    capacity: usize,
    aoi: &'a [&'a [f64]],
    score_fn: Option<&'a ScoreFnDyn>,
}

impl<const D: usize> State<D> {
    fn new(types: &[LoopType], assignment: &[u32], mode: u8, seed: u64) -> State<D> {
        let nl = assignment.len();
        let rng: Vec<Xoshiro256PlusPlus> = (0..nl as u64)
            .into_par_iter()
            .map(|i| trial_rng(seed, i))
            .collect();
        State {
            fixed: types.iter().map(Fixed::of).collect(),
            eta: vec![[0.0; D]; nl],
            rng,
            ty: assignment.to_vec(),
            cost: vec![0.0; nl],
            attempts: vec![0; nl],
            delivered: vec![0; nl],
            score: vec![0.0; nl],
            flag: vec![NONE; nl],
            keys: if is_top(mode) {
                (0..nl).map(|i| (key_of(0.0), i as u32)).collect()
            } else {
                Vec::new()
            },
            age: if mode == AOI { vec![0; nl] } else { Vec::new() },
            perm: if mode == RANDOM {
                (0..nl as u32).collect()
            } else {
                Vec::new()
            },
            attempters: Vec::new(),
        }
    }

    /// Sets the delivery flags of step k; returns (attempts, deliveries).
    fn schedule(
        &mut self,
        mode: u8,
        c: usize,
        k: usize,
        theta: f64,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (u64, u64) {
        let nl = self.ty.len();
        let served = c.min(nl);
        match mode {
            VOIP | EXACT | AOI => {
                if served == nl {
                    self.flag.iter_mut().for_each(|f| *f = DELIVERED);
                } else if served > 0 {
                    self.keys.select_nth_unstable(served - 1);
                    for &(_, i) in &self.keys[..served] {
                        self.flag[i as usize] = DELIVERED;
                    }
                }
                (served as u64, served as u64)
            }
            RR => {
                let _ = k;
                (served as u64, served as u64)
            }
            RANDOM => {
                if served == nl {
                    self.flag.iter_mut().for_each(|f| *f = DELIVERED);
                } else {
                    for j in 0..served {
                        let r = rng.random_range(j..nl);
                        self.perm.swap(j, r);
                        self.flag[self.perm[j] as usize] = DELIVERED;
                    }
                }
                (served as u64, served as u64)
            }
            _ => {
                self.attempters.clear();
                let score = &self.score;
                if nl < SERIAL_LOOPS {
                    self.attempters
                        .extend((0..nl as u32).filter(|&i| score[i as usize] > theta));
                } else {
                    self.attempters.par_extend(
                        (0..nl as u32)
                            .into_par_iter()
                            .filter(|&i| score[i as usize] > theta),
                    );
                }
                let na = self.attempters.len();
                let take = c.min(na);
                if take < na {
                    for j in 0..take {
                        let r = rng.random_range(j..na);
                        self.attempters.swap(j, r);
                    }
                }
                for (j, &i) in self.attempters.iter().enumerate() {
                    self.flag[i as usize] = if j < take { DELIVERED } else { DROPPED };
                }
                (na as u64, take as u64)
            }
        }
    }

    /// The fused per-loop update of one step, in parallel over chunks.
    fn update(&mut self, ctx: &Ctx) {
        let nl = self.ty.len();
        let threads = rayon::current_num_threads().max(1);
        // Small populations stay on one thread: a step of a few thousand
        // loops is shorter than waking the pool.
        let size = if nl < SERIAL_LOOPS {
            nl.max(1)
        } else {
            (nl / (8 * threads)).clamp(1024, 16384)
        };
        let count = nl.div_ceil(size);
        let mut chunks: Vec<Chunk<D>> = Vec::with_capacity(count);
        {
            let eta = split(&mut self.eta, size, count);
            let rng = split(&mut self.rng, size, count);
            let ty: Vec<&[u32]> = self.ty.chunks(size).collect();
            let cost = split(&mut self.cost, size, count);
            let att = split(&mut self.attempts, size, count);
            let del = split(&mut self.delivered, size, count);
            let score = split(&mut self.score, size, count);
            let flag = split(&mut self.flag, size, count);
            let keys = split(&mut self.keys, size, count);
            let age = split(&mut self.age, size, count);
            let iter = eta
                .into_iter()
                .zip(rng)
                .zip(ty)
                .zip(cost)
                .zip(att)
                .zip(del)
                .zip(score)
                .zip(flag)
                .zip(keys)
                .zip(age);
            for (j, (((((((((eta, rng), ty), cost), att), del), score), flag), keys), age)) in
                iter.enumerate()
            {
                chunks.push(Chunk {
                    start: j * size,
                    eta,
                    rng,
                    ty,
                    cost,
                    attempts: att,
                    delivered: del,
                    score,
                    flag,
                    keys,
                    age,
                });
            }
        }
        let fixed = &self.fixed;
        let run = |ch: Chunk<D>| match ctx.mode {
            VOIP => update_chunk::<D, VOIP>(ch, fixed, ctx, nl),
            EXACT => update_chunk::<D, EXACT>(ch, fixed, ctx, nl),
            AOI => update_chunk::<D, AOI>(ch, fixed, ctx, nl),
            RR => update_chunk::<D, RR>(ch, fixed, ctx, nl),
            RANDOM => update_chunk::<D, RANDOM>(ch, fixed, ctx, nl),
            _ => update_chunk::<D, PRICE>(ch, fixed, ctx, nl),
        };
        if chunks.len() == 1 {
            chunks.into_iter().for_each(run);
        } else {
            chunks.into_par_iter().for_each(run);
        }
    }
}

#[inline(always)]
fn update_chunk<const D: usize, const MODE: u8>(
    ch: Chunk<D>,
    fixed: &[Fixed<D>],
    ctx: &Ctx,
    nl: usize,
) {
    let served = ctx.capacity.min(nl) as u64;
    let rr_start = ((ctx.step as u64 % nl as u64) * (ctx.capacity as u64 % nl as u64)) % nl as u64;
    for j in 0..ch.eta.len() {
        let i = ch.start + j;
        let t = ch.ty[j] as usize;
        let f = &fixed[t];
        let st = if MODE == RR {
            let off = (i as u64 + nl as u64 - rr_start) % nl as u64;
            if off < served {
                DELIVERED
            } else {
                NONE
            }
        } else {
            let s = ch.flag[j];
            ch.flag[j] = NONE;
            s
        };
        ch.attempts[j] += u32::from(st != NONE);
        let eta = ch.eta[j];
        let mut next = [0.0; D];
        if st == DELIVERED {
            ch.delivered[j] += 1;
        } else {
            let q = if MODE == VOIP || MODE == PRICE {
                ch.score[j]
            } else {
                quad(&f.m, &eta)
            };
            ch.cost[j] += q;
            for r in 0..D {
                let mut s = 0.0;
                for c in 0..D {
                    s += f.a[r][c] * eta[c];
                }
                next[r] = s;
            }
        }
        let rng = &mut ch.rng[j];
        let mut z = [0.0; D];
        for zr in z.iter_mut() {
            *zr = rng.sample(StandardNormal);
        }
        for r in 0..D {
            let mut s = next[r];
            for c in 0..D {
                s += f.s[r][c] * z[c];
            }
            next[r] = s;
        }
        ch.eta[j] = next;
        let score = match MODE {
            VOIP | PRICE => quad(&f.m, &next),
            EXACT => (ctx.score_fn.expect("exact scheduler has a score function"))(t, &next),
            AOI => {
                let a = if st == DELIVERED { 1 } else { ch.age[j] + 1 };
                ch.age[j] = a;
                ctx.aoi[t][a as usize]
            }
            _ => 0.0,
        };
        if MODE != RR && MODE != RANDOM {
            ch.score[j] = score;
        }
        if MODE == VOIP || MODE == EXACT || MODE == AOI {
            ch.keys[j] = (key_of(score), i as u32);
        }
    }
}

/// Runs `steps` steps and returns the result.
pub fn simulate(
    types: &[LoopType],
    assignment: &[u32],
    capacity: usize,
    scheduler: Scheduler,
    steps: usize,
    seed: u64,
) -> Result<MultiResult> {
    check_steps(steps)?;
    let mut sim = Simulation::new(types, assignment, capacity, scheduler, seed)?;
    sim.run(steps);
    Ok(sim.result())
}

fn check_steps(steps: usize) -> Result<()> {
    if steps == 0 || steps > u32::MAX as usize {
        return Err(Error::param(
            "steps",
            steps,
            "must be between 1 and 2^32 − 1",
        ));
    }
    Ok(())
}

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
}

impl Default for PriceOptions {
    fn default() -> Self {
        PriceOptions {
            sample: None,
            tolerance: 1e-3,
            max_iterations: 60,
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
        let r = simulate(types, sub, c_sub, Scheduler::Price { theta }, steps, seed)?;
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

/// A family of random loop types (issue 7): K types of dimension n with
/// randomised parameters, and a random type per loop, all from one seed.
///
/// - n = 1: A = r;
/// - n = 2: A = r·Rot(φ);
/// - n = 3: A = diag(r·Rot(φ), r₂);
///
/// with r, r₂ uniform in `radius`, φ uniform in `angle` (radians), Q = I,
/// R = I, W = s² I with s uniform in `noise`, τ uniform in `delay` (both
/// ends included), and B = I (every state actuated). The default ranges
/// r ∈ [0.85, 1.15], φ ∈ [0.2, 1.2], s ∈ [0.5, 1.5], τ ∈ {0, …, 3} mix
/// stable and unstable open loops; every type is stabilisable.
///
/// With `single_input = true`, B = [0; 1] (n = 2) or [0 0; 1 0; 0 1]
/// (n = 3) instead: reachable since sin φ ≠ 0, but then Γ = L'ΛL has rank
/// m < n, M = (A^τ)'ΓA^τ is singular and the exact-VoI DP (which needs
/// M ≻ 0 to bound its no-send set) refuses the type; the other schedulers
/// are unaffected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilySpec {
    /// Number of types K.
    pub types: usize,
    /// Seed of the types' parameters and of the assignment.
    pub seed: u64,
    #[serde(default = "default_dim")]
    pub dim: usize,
    #[serde(default = "default_radius")]
    pub radius: [f64; 2],
    #[serde(default = "default_angle")]
    pub angle: [f64; 2],
    #[serde(default = "default_noise")]
    pub noise: [f64; 2],
    #[serde(default = "default_delay")]
    pub delay: [usize; 2],
    /// B = [0; 1]-like single (n = 2) or partial (n = 3) input instead of
    /// B = I.
    #[serde(default)]
    pub single_input: bool,
}

fn default_dim() -> usize {
    2
}
fn default_radius() -> [f64; 2] {
    [0.85, 1.15]
}
fn default_angle() -> [f64; 2] {
    [0.2, 1.2]
}
fn default_noise() -> [f64; 2] {
    [0.5, 1.5]
}
fn default_delay() -> [usize; 2] {
    [0, 3]
}

impl FamilySpec {
    /// A family with the default ranges.
    pub fn new(types: usize, seed: u64, dim: usize) -> FamilySpec {
        FamilySpec {
            types,
            seed,
            dim,
            radius: default_radius(),
            angle: default_angle(),
            noise: default_noise(),
            delay: default_delay(),
            single_input: false,
        }
    }

    /// Checks the ranges.
    pub fn check(&self) -> Result<()> {
        if self.types == 0 {
            return Err(Error::param("family.types", 0, "give at least one type"));
        }
        if self.types > u32::MAX as usize {
            return Err(Error::param("family.types", self.types, "too many types"));
        }
        if !(1..=MAX_DIM).contains(&self.dim) {
            return Err(Error::param("family.dim", self.dim, "must be 1, 2 or 3"));
        }
        let range = |name: &str, r: [f64; 2], lo_min: f64| -> Result<()> {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] && r[0] >= lo_min) {
                return Err(Error::param(
                    name,
                    format!("[{}, {}]", r[0], r[1]),
                    &format!("must be finite [low, high] with {lo_min} ≤ low ≤ high"),
                ));
            }
            Ok(())
        };
        range("family.radius", self.radius, 0.0)?;
        range("family.noise", self.noise, 0.0)?;
        range("family.angle", self.angle, 0.0)?;
        if self.dim >= 2 && self.single_input {
            let bad = |x: f64| x.sin().abs() < 1e-3;
            if self.angle[1] >= std::f64::consts::PI || bad(self.angle[0]) || bad(self.angle[1]) {
                return Err(Error::param(
                    "family.angle",
                    format!("[{}, {}]", self.angle[0], self.angle[1]),
                    "must lie inside (0, π): at φ = 0 the rotation is not reachable from B = [0; 1]",
                ));
            }
        }
        if self.noise[1] <= 0.0 {
            return Err(Error::param(
                "family.noise",
                format!("[{}, {}]", self.noise[0], self.noise[1]),
                "the upper noise level must be positive",
            ));
        }
        if self.delay[0] > self.delay[1] || self.delay[1] > 1000 {
            return Err(Error::param(
                "family.delay",
                format!("[{}, {}]", self.delay[0], self.delay[1]),
                "must be [low, high] with low ≤ high ≤ 1000",
            ));
        }
        Ok(())
    }

    /// The K systems (horizon 1; only the stationary data are used).
    pub fn systems(&self) -> Result<Vec<System>> {
        self.check()?;
        let n = self.dim;
        (0..self.types)
            .map(|t| {
                let mut rng = trial_rng(self.seed, t as u64);
                let mut u = |r: [f64; 2]| r[0] + (r[1] - r[0]) * rng.random::<f64>();
                let r = u(self.radius);
                let phi = u(self.angle);
                let r2 = u(self.radius);
                let s = u(self.noise);
                let tau = rng.random_range(self.delay[0]..=self.delay[1]);
                let (c, sn) = (phi.cos(), phi.sin());
                let eye = |k: usize, v: f64| -> Vec<Vec<f64>> {
                    (0..k)
                        .map(|i| (0..k).map(|j| if i == j { v } else { 0.0 }).collect())
                        .collect()
                };
                let a: Vec<Vec<f64>> = match n {
                    1 => vec![vec![r]],
                    2 => vec![vec![r * c, -r * sn], vec![r * sn, r * c]],
                    _ => vec![
                        vec![r * c, -r * sn, 0.0],
                        vec![r * sn, r * c, 0.0],
                        vec![0.0, 0.0, r2],
                    ],
                };
                let b = match (n, self.single_input) {
                    (2, true) => vec![vec![0.0], vec![1.0]],
                    (3, true) => vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.0, 1.0]],
                    _ => eye(n, 1.0),
                };
                let m = b[0].len();
                crate::model::SystemSpec {
                    a,
                    b,
                    w: eye(n, s * s),
                    q: eye(n, 1.0),
                    r: eye(m, 1.0),
                    qf: None,
                    r0: None,
                    delay: tau as i64,
                    horizon: 1,
                }
                .check()
            })
            .collect()
    }

    /// The loop types of the family.
    pub fn loop_types(&self) -> Result<Vec<LoopType>> {
        self.systems()?.iter().map(LoopType::from_system).collect()
    }

    /// A type index per loop, uniform over the K types, from the seed.
    pub fn assignment(&self, loops: usize) -> Vec<u32> {
        let mut rng = trial_rng(self.seed ^ ASSIGN_SALT, 0);
        (0..loops)
            .map(|_| rng.random_range(0..self.types as u32))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_order_scores_descending() {
        let xs = [
            -3.0,
            -0.0,
            0.0,
            1e-300,
            2.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for a in xs {
            for b in xs {
                if a > b {
                    assert!(key_of(a) < key_of(b), "{a} {b}");
                }
            }
        }
        assert!(key_of(f64::NAN) >= key_of(f64::NEG_INFINITY));
    }

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile_sorted(&v, 0.5), 3.0);
        assert_eq!(quantile_sorted(&v, 0.9), 4.6);
        assert_eq!(quantile_sorted(&v, 1.0), 5.0);
    }
}
