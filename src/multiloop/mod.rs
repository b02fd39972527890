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
//! its accumulators ([`bytes_per_loop`]). The state dimension n ≤ [`MAX_DIM`] is
//! common to all loops of a run and dispatched to fixed-size code.
//!
//! Determinism: loop i draws its noise from its own stream seeded from
//! (seed, i) (as [`trial_rng`](crate::montecarlo::trial_rng)), the scheduler's randomness comes from a
//! stream per (seed, step); every per-loop update is independent of the
//! others and every total is reduced in loop order, so results are
//! bit-for-bit identical for any number of rayon threads. The noise of a
//! loop does not depend on the scheduler: comparisons between schedulers
//! use common random numbers.
//!
//! The parts: `loop_type` ([`LoopType`]: a loop's matrices from a
//! [`System`](crate::System)), `scheduler` ([`Scheduler`], the memory a
//! loop needs), `sim` ([`Simulation`], [`simulate`], results), `price`
//! ([`calibrate_price`]), `family` ([`FamilySpec`]: random types from one
//! seed).

/// Largest supported state dimension: the many-loop simulation runs only
/// on the fixed-size paths of [`crate::fixed`].
pub const MAX_DIM: usize = crate::fixed::FIXED_MAX;

mod family;
mod loop_type;
mod price;
mod scheduler;
mod sim;

pub use family::*;
pub use loop_type::*;
pub use price::*;
pub use scheduler::*;
pub use sim::*;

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
