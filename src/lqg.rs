//! Finite-horizon LQG with certainty equivalence, and the stationary DARE
//! (MODEL.md §3).
//!
//! ```text
//! P_{T+1} = Qf
//! Λ_k = R + B'P_{k+1}B,   L_k = −Λ_k^{−1} B'P_{k+1}A
//! P_k = Q + A'P_{k+1}A + A'P_{k+1}B L_k,   Γ_k = L_k'Λ_k L_k
//! ```
//!
//! The DARE `P = Q + A'PA − A'PB(R+B'PB)^{−1}B'PA` is solved by the
//! structure-preserving doubling algorithm (SDA; Chu, Fan, Lin 2005). It was
//! chosen over Newton–Kleinman because it needs no stabilising initial gain
//! (A may be unstable, as in the paper's example), converges quadratically,
//! and costs a handful of n×n products per step. Every answer is checked by
//! its residual ‖P − Ric(P)‖_F / ‖P‖_F before it is returned.

use crate::error::{Error, Result};
use crate::linalg::{all_finite, eye, fro, inverse, spd_inverse, symmetrize, Matrix};
use crate::model::System;
use faer::Mat;

/// Finite-horizon Riccati solution: `p[k]` for k = 0..=T+1 and `l`,
/// `lambda`, `gamma` for k = 0..=T.
#[derive(Debug, Clone)]
pub struct Lqg {
    pub p: Vec<Matrix>,
    pub l: Vec<Matrix>,
    pub lambda: Vec<Matrix>,
    pub gamma: Vec<Matrix>,
}

/// One backward Riccati step from P_{k+1}: returns (P_k, L_k, Λ_k, Γ_k).
fn riccati_step(
    a: &Matrix,
    b: &Matrix,
    q: &Matrix,
    r: &Matrix,
    p_next: &Matrix,
) -> Result<(Matrix, Matrix, Matrix, Matrix)> {
    let pb = p_next * b;
    let lambda = symmetrize(&(r + b.transpose() * &pb));
    let lam_inv = spd_inverse("R + B'P_{k+1}B", &lambda)?;
    let bpa = pb.transpose() * a;
    let l = -(&lam_inv * &bpa);
    let p = symmetrize(&(q + a.transpose() * p_next * a + bpa.transpose() * &l));
    let gamma = symmetrize(&(l.transpose() * &lambda * &l));
    Ok((p, l, lambda, gamma))
}

/// Bytes the reduction of a system takes at its peak (about): per step of
/// the horizon the LQG recursion's P_k, L_k, Λ_k and Γ_k, the noise
/// covariances Σ_j and the stage weights M_k, twice over for the
/// allocator's holes between them (the temporaries of each step; measured
/// 1180 bytes a step at n = m = 2 against 528 of matrices).
pub fn reduction_bytes(system: &System) -> u64 {
    use crate::memory::matrix_bytes;
    let (n, m) = (system.n(), system.b.ncols());
    let steps = (system.horizon as u64).saturating_add(2);
    let per_step = 4 * matrix_bytes(n, n) + matrix_bytes(m, n) + matrix_bytes(m, m);
    steps.saturating_mul(per_step).saturating_mul(2)
}

/// Refuses a horizon whose reduction ([`reduction_bytes`]) would not fit
/// in what the process can allocate, before any of it is built.
pub fn check_reduction_memory(system: &System) -> Result<()> {
    crate::memory::check_available(
        reduction_bytes(system),
        &format!(
            "horizon = {}: the LQG recursion and the reduction (P_k, L_k, Γ_k, Σ_k and M_k of every step)",
            system.horizon
        ),
        "shorten the horizon (the per-step figures of a long horizon approach the stationary ones: dp_solve --stationary)",
    )
}

/// How often (in steps) the long recursions of a reduction look at their
/// cancel flag: a few milliseconds of work at n = 2.
pub const CANCEL_EVERY: usize = 4096;

/// [`Error::Interrupted`] when step `k` is a multiple of [`CANCEL_EVERY`]
/// and `cancel` is set.
pub(crate) fn check_cancel(cancel: Option<&std::sync::atomic::AtomicBool>, k: usize) -> Result<()> {
    match cancel {
        Some(c)
            if k.is_multiple_of(CANCEL_EVERY) && c.load(std::sync::atomic::Ordering::Relaxed) =>
        {
            Err(Error::Interrupted)
        }
        _ => Ok(()),
    }
}

/// Drops `tables` on a thread of its own: millions of small matrices take
/// a good part of a second to free, which a stopped run need not wait for.
/// (Where no thread can be had, the failed spawn drops them here.)
pub(crate) fn drop_in_background<T: Send + 'static>(tables: T) {
    let _ = std::thread::Builder::new()
        .name("voi-drop".into())
        .spawn(move || drop(tables));
}

impl Lqg {
    /// Runs the recursion of MODEL.md §3 for k = T..0.
    pub fn finite_horizon(sys: &System) -> Result<Lqg> {
        Lqg::finite_horizon_cancellable(sys, None)
    }
    /// [`Lqg::finite_horizon`], stopping with [`Error::Interrupted`] soon
    /// after `cancel` is set (checked every [`CANCEL_EVERY`] steps).
    pub fn finite_horizon_cancellable(
        sys: &System,
        cancel: Option<&std::sync::atomic::AtomicBool>,
    ) -> Result<Lqg> {
        check_reduction_memory(sys)?;
        let t = sys.horizon;
        let mut p = vec![Matrix::zeros(0, 0); t + 2];
        let mut l = vec![Matrix::zeros(0, 0); t + 1];
        let mut lambda = vec![Matrix::zeros(0, 0); t + 1];
        let mut gamma = vec![Matrix::zeros(0, 0); t + 1];
        p[t + 1] = sys.qf.clone();
        for k in (0..=t).rev() {
            if let Err(e) = check_cancel(cancel, k) {
                drop_in_background((p, l, lambda, gamma));
                return Err(e);
            }
            let (pk, lk, lamk, gk) = riccati_step(&sys.a, &sys.b, &sys.q, &sys.r, &p[k + 1])?;
            if !all_finite(&pk) || !all_finite(&lk) {
                return Err(Error::Overflow {
                    what: "Riccati recursion P_k".into(),
                    stage: k,
                });
            }
            p[k] = pk;
            l[k] = lk;
            lambda[k] = lamk;
            gamma[k] = gk;
        }
        Ok(Lqg {
            p,
            l,
            lambda,
            gamma,
        })
    }
}

/// The Riccati map Ric(P) = Q + A'PA − A'PB(R+B'PB)^{−1}B'PA.
pub fn riccati_map(a: &Matrix, b: &Matrix, q: &Matrix, r: &Matrix, p: &Matrix) -> Result<Matrix> {
    Ok(riccati_step(a, b, q, r, p)?.0)
}

/// Relative DARE residual ‖P − Ric(P)‖_F / ‖P‖_F.
pub fn dare_residual(a: &Matrix, b: &Matrix, q: &Matrix, r: &Matrix, p: &Matrix) -> Result<f64> {
    let ric = riccati_map(a, b, q, r, p)?;
    Ok(fro(&(p - &ric)) / fro(p).max(f64::MIN_POSITIVE))
}

/// Stationary LQG solution.
#[derive(Debug, Clone)]
pub struct Dare {
    pub p: Matrix,
    pub l: Matrix,
    pub lambda: Matrix,
    pub gamma: Matrix,
    /// Doubling iterations used.
    pub iterations: usize,
    /// Relative residual of the returned P.
    pub residual: f64,
}

/// Residual tolerance of [`dare`].
pub const DARE_TOL: f64 = 1e-9;

/// PBH test: every eigenvalue λ of A with |λ| ≥ 1 must have
/// rank [A − λI, B] = n. The complex matrix is tested through its real
/// 2n × 2(n+m) representation, whose singular values are the complex
/// ones, each twice.
pub fn check_stabilisable(a: &Matrix, b: &Matrix) -> Result<()> {
    let n = a.nrows();
    let m = b.ncols();
    let eig = a
        .eigenvalues()
        .map_err(|_| Error::Eigen { field: "A".into() })?;
    let scale = fro(a).max(fro(b)).max(1.0);
    for lam in eig {
        let (re, im) = (lam.re, lam.im);
        let modulus = re.hypot(im);
        if modulus < 1.0 - 1e-12 {
            continue;
        }
        // M = [A − λI, B] = X + iY; real form [[X, −Y], [Y, X]].
        let x = Mat::from_fn(n, n + m, |i, j| {
            if j < n {
                a[(i, j)] - if i == j { re } else { 0.0 }
            } else {
                b[(i, j - n)]
            }
        });
        let y = Mat::from_fn(n, n + m, |i, j| if j < n && i == j { -im } else { 0.0 });
        let big = Mat::from_fn(2 * n, 2 * (n + m), |i, j| {
            let (bi, ii) = (i / n, i % n);
            let (bj, jj) = (j / (n + m), j % (n + m));
            match (bi, bj) {
                (0, 0) | (1, 1) => x[(ii, jj)],
                (0, 1) => -y[(ii, jj)],
                _ => y[(ii, jj)],
            }
        });
        let sv = big.singular_values().map_err(|_| Error::Eigen {
            field: "[A − λI, B]".into(),
        })?;
        let smin = sv[2 * n - 1];
        if smin <= 1e-10 * scale {
            return Err(Error::NotStabilisable { re, im, modulus });
        }
    }
    Ok(())
}

/// Solves the DARE by SDA, checks the residual, and returns the stationary
/// gain and Γ = L'ΛL.
pub fn dare(a: &Matrix, b: &Matrix, q: &Matrix, r: &Matrix) -> Result<Dare> {
    check_stabilisable(a, b)?;
    let n = a.nrows();
    let r_inv = spd_inverse("R", r)?;
    let mut ak = a.clone();
    let mut gk = symmetrize(&(b * &r_inv * b.transpose()));
    let mut hk = q.clone();
    let max_iter = 100;
    let mut change = f64::INFINITY;
    let mut iterations = 0;
    for it in 1..=max_iter {
        iterations = it;
        let wk = eye(n) + &gk * &hk;
        let w_inv = inverse(&wk);
        let a_w = &ak * &w_inv;
        let g_next = symmetrize(&(&gk + &a_w * &gk * ak.transpose()));
        let h_next = symmetrize(&(&hk + ak.transpose() * &hk * &w_inv * &ak));
        let a_next = &a_w * &ak;
        if !all_finite(&h_next) || !all_finite(&a_next) || !all_finite(&g_next) {
            return Err(Error::DareNotConverged {
                iterations: it,
                change,
            });
        }
        change = fro(&(&h_next - &hk)) / fro(&h_next).max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        // A_k = A^(2^k) (closed-loop-like); once it vanishes (nilpotent A,
        // e.g. a shift) H_k can no longer change: converged exactly.
        if fro(&ak) < 1e-300 {
            change = 0.0;
            break;
        }
        if change < 1e-15 {
            break;
        }
    }
    if change > 1e-10 {
        return Err(Error::DareNotConverged { iterations, change });
    }
    // One Riccati sweep polishes the last bits and gives L, Λ, Γ.
    let p = hk;
    let residual = dare_residual(a, b, q, r, &p)?;
    if residual.is_nan() || residual > DARE_TOL {
        return Err(Error::DareResidual {
            residual,
            tolerance: DARE_TOL,
        });
    }
    let (_, l, lambda, gamma) = riccati_step(a, b, q, r, &p)?;
    Ok(Dare {
        p,
        l,
        lambda,
        gamma,
        iterations,
        residual,
    })
}

/// Convenience: the DARE of a system's (A, B, Q, R).
pub fn dare_of(sys: &System) -> Result<Dare> {
    dare(&sys.a, &sys.b, &sys.q, &sys.r)
}
