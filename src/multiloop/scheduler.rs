//! Who sends at each step: the schedulers and the memory a loop needs.

use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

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
    pub(super) fn mode(&self) -> u8 {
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

pub(super) const VOIP: u8 = 0;
pub(super) const EXACT: u8 = 1;
pub(super) const AOI: u8 = 2;
pub(super) const RR: u8 = 3;
pub(super) const RANDOM: u8 = 4;
pub(super) const PRICE: u8 = 5;

pub(super) fn is_top(mode: u8) -> bool {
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
