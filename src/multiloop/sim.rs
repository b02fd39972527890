//! The simulation of many loops on one channel: state, steps, results.

use super::*;
use crate::error::{Error, Result};
use crate::linalg::{trace_prod, Matrix};
use crate::montecarlo::trial_rng;
use rand::Rng;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Below this many loops a step runs on one thread.
const SERIAL_LOOPS: usize = 1 << 14;

/// Salt of the scheduler's per-step streams (kept away from the loops').
const SCHED_SALT: u64 = 0x7363_6865_6475_6c65;

/// tr(M Σ_a), extended one age at a time (Σ_{a+1} = A Σ_a A' + W).
#[derive(Debug, Clone)]
pub(super) struct AoiTable {
    sigma: Matrix,
    pub(super) values: Vec<f64>,
}

impl AoiTable {
    pub(super) fn new(t: &LoopType) -> AoiTable {
        AoiTable {
            sigma: Matrix::zeros(t.n, t.n),
            values: vec![0.0],
        }
    }
    pub(super) fn extend(&mut self, t: &LoopType) {
        let a = from_row_major(t.n, &t.a);
        self.sigma = &a * &self.sigma * a.transpose() + from_row_major(t.n, &t.w);
        let m = from_row_major(t.n, &t.m);
        let v = trace_prod(&m, &self.sigma);
        // An unstable type's value leaves the range after many steps: it
        // stays the largest score, which is all a top-c choice needs.
        self.values.push(if v.is_finite() { v } else { f64::MAX });
    }
}

/// NaN written as null and read back from it (JSON has no NaN).
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_nan() {
            s.serialize_none()
        } else {
            s.serialize_f64(*x)
        }
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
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
    /// Mean over loops of J_i (NaN, null in JSON: no finite long-run
    /// value, as a study may mark it).
    #[serde(with = "nan_as_null")]
    pub mean_cost: f64,
    /// Standard error of that mean over loops.
    #[serde(with = "nan_as_null")]
    pub cost_se: f64,
    #[serde(with = "nan_as_null")]
    pub p50: f64,
    #[serde(with = "nan_as_null")]
    pub p90: f64,
    #[serde(with = "nan_as_null")]
    pub p99: f64,
    #[serde(with = "nan_as_null")]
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
pub(super) struct Fixed<const D: usize> {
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
pub(super) fn quad<const D: usize>(m: &[[f64; D]; D], x: &[f64; D]) -> f64 {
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
pub(super) fn key_of(s: f64) -> u64 {
    let s = if s.is_nan() { f64::NEG_INFINITY } else { s };
    let b = s.to_bits();
    let ord = if b >> 63 == 1 { !b } else { b | (1 << 63) };
    !ord
}

/// Delivery flags.
pub(super) const NONE: u8 = 0;
pub(super) const DROPPED: u8 = 1;
pub(super) const DELIVERED: u8 = 2;

/// The state of one run in dimension D.
pub(super) struct State<const D: usize> {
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
pub(super) struct Chunk<'s, const D: usize> {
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
pub(super) fn split<T>(v: &mut [T], size: usize, count: usize) -> Vec<&mut [T]> {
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
    /// The step from which the averages run ([`Simulation::restart_averages`]).
    start: usize,
    attempts_total: u64,
    delivered_total: u64,
    aoi: Vec<AoiTable>,
    state: StateDim,
}

pub(super) enum StateDim {
    D1(State<1>),
    D2(State<2>),
    D3(State<3>),
    D4(State<4>),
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
impl_from_state!(1 => D1, 2 => D2, 3 => D3, 4 => D4);

macro_rules! with_state {
    ($s:expr, $st:ident => $body:expr) => {
        match $s {
            StateDim::D1($st) => $body,
            StateDim::D2($st) => $body,
            StateDim::D3($st) => $body,
            StateDim::D4($st) => $body,
        }
    };
}

/// Checks the types and the assignment of a run; returns n.
pub(super) fn check_inputs(types: &[LoopType], assignment: &[u32]) -> Result<usize> {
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
        return Err(Error::param(
            "state dimension",
            n,
            &format!("must be 1 to {MAX_DIM}"),
        ));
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
            start: 0,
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

    /// Forgets the costs, attempts and deliveries so far (the state, the
    /// scores and the step count stay): the averages of [`Simulation::result`]
    /// then run over the steps after this one, e.g. after a burn-in that
    /// carries every loop from η = 0 into the stationary regime.
    pub fn restart_averages(&mut self) {
        self.start = self.step;
        self.attempts_total = 0;
        self.delivered_total = 0;
        with_state!(&mut self.state, st => {
            st.cost.iter_mut().for_each(|c| *c = 0.0);
            st.attempts.iter_mut().for_each(|a| *a = 0);
            st.delivered.iter_mut().for_each(|d| *d = 0);
        });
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
        let steps = (self.step - self.start).max(1) as f64;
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
            steps: self.step - self.start,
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
pub(super) struct Ctx<'a> {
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
pub(super) fn update_chunk<const D: usize, const MODE: u8>(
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

/// Runs `burn_in` steps, forgets their costs, runs `steps` more and
/// returns the averages over those.
pub fn simulate_after_burn_in(
    types: &[LoopType],
    assignment: &[u32],
    capacity: usize,
    scheduler: Scheduler,
    burn_in: usize,
    steps: usize,
    seed: u64,
) -> Result<MultiResult> {
    check_steps(steps)?;
    check_steps(burn_in.saturating_add(steps))?;
    let mut sim = Simulation::new(types, assignment, capacity, scheduler, seed)?;
    sim.run(burn_in);
    sim.restart_averages();
    sim.run(steps);
    Ok(sim.result())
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
    simulate_after_burn_in(types, assignment, capacity, scheduler, 0, steps, seed)
}

pub(super) fn check_steps(steps: usize) -> Result<()> {
    if steps == 0 || steps > u32::MAX as usize {
        return Err(Error::param(
            "steps",
            steps,
            "must be between 1 and 2^32 − 1",
        ));
    }
    Ok(())
}
