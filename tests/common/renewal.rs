//! An oracle for the scalar stationary triggering problem that shares no
//! code with the grid solver: renewal theory plus a Nyström solve.
//!
//! For η_{k+1} = (1−δ_k) a η_k + w_k, w ~ N(0, σ²), stage cost
//! θδ + (1−δ) m η², the optimal stationary policy is a symmetric threshold
//! (Lipsa & Martins 2011): send iff |η| > β. A send starts a cycle whose
//! next state is η = w. With c(x) the expected cost and n(x) the expected
//! number of steps until the next send from state x,
//!
//! ```text
//! c(x) = m x² + ∫_{−β}^{β} φ_σ(y − a x) c(y) dy,   n(x) = 1 + ∫ φ_σ(y − a x) n(y) dy   (|x| ≤ β)
//! g(β) = (θ + E c(w)) / (1 + E n(w))
//! ```
//!
//! (renewal–reward), and the optimal average cost is min_β g(β). The
//! integral equations have a smooth kernel on [−β, β], so Gauss–Legendre
//! Nyström converges spectrally.
#![allow(dead_code)]

/// P_n(z) and P_n'(z) by the three-term recurrence.
fn legendre(n: usize, z: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, z);
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    // p1 = P_n(z), p0 = P_{n−1}(z).
    (p1, n as f64 * (z * p1 - p0) / (z * z - 1.0))
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n from the
/// Chebyshev-like first guesses).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (p, dp) = legendre(n, z);
            let dz = p / dp;
            z -= dz;
            if dz.abs() < 1e-15 {
                break;
            }
        }
        let (_, dp) = legendre(n, z);
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// Solves A u = b for N right-hand sides at once (Gaussian elimination,
/// partial pivoting: each column of b undergoes what a solve of it alone
/// would).
fn solve<const N: usize>(mut a: Vec<Vec<f64>>, mut b: Vec<[f64; N]>) -> Vec<[f64; N]> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= f * a[c][k];
            }
            let bc = b[c];
            for (x, y) in b[r].iter_mut().zip(bc) {
                *x -= f * y;
            }
        }
    }
    let mut u = vec![[0.0; N]; n];
    for r in (0..n).rev() {
        for q in 0..N {
            let s: f64 = (r + 1..n).map(|k| a[r][k] * u[k][q]).sum();
            u[r][q] = (b[r][q] - s) / a[r][r];
        }
    }
    u
}

fn phi(x: f64, sigma: f64) -> f64 {
    (-(x * x) / (2.0 * sigma * sigma)).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt())
}

/// The scalar problem (a, σ², m, θ).
#[derive(Debug, Clone, Copy)]
pub struct Scalar {
    pub a: f64,
    pub w: f64,
    pub m: f64,
    pub theta: f64,
}

impl Scalar {
    /// g(β): the average cost per stage of "send iff |η| > β" (on 96
    /// Gauss–Legendre nodes).
    pub fn average_cost(&self, beta: f64) -> f64 {
        self.average_cost_on(beta, 96)
    }
    /// g(β) on `nodes` Gauss–Legendre nodes of [−β, β].
    pub fn average_cost_on(&self, beta: f64, nodes: usize) -> f64 {
        let sigma = self.w.sqrt();
        let (z, wz) = gauss_legendre(nodes);
        let y: Vec<f64> = z.iter().map(|z| beta * z).collect();
        let wy: Vec<f64> = wz.iter().map(|w| beta * w).collect();
        let n = y.len();
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| f64::from(i == j) - phi(y[j] - self.a * y[i], sigma) * wy[j])
                    .collect()
            })
            .collect();
        let u = solve(a, y.iter().map(|x| [self.m * x * x, 1.0]).collect());
        let start = |q: usize| -> f64 { (0..n).map(|j| phi(y[j], sigma) * wy[j] * u[j][q]).sum() };
        (self.theta + start(0)) / (1.0 + start(1))
    }
    /// The optimal average cost over every threshold, never and always
    /// sending included, for any ratio of θ/m to σ² (the thresholds of a
    /// high price reach many σ): g(β) with nodes a third of σ apart (at
    /// least 64, at most 900: beyond, β > 150 σ, is not resolved here and
    /// left out), scanned log-spaced from σ/2 to 4·max(√(θ/m), σ), then
    /// golden section about the best scan point; against θ (send every
    /// step) and, for a stable loop, m σ²/(1 − a²) (never send, the limit
    /// of g as β → ∞).
    pub fn optimal_average_cost(&self) -> f64 {
        let sigma = self.w.sqrt();
        let g = |beta: f64| -> f64 {
            let nodes = ((6.0 * beta / sigma).ceil() as usize).max(64);
            if nodes > 900 {
                return f64::INFINITY;
            }
            let v = self.average_cost_on(beta, nodes);
            if v.is_nan() || v < 0.0 {
                f64::INFINITY
            } else {
                v
            }
        };
        let (t_min, t_max) = (0.5 * sigma, 4.0 * (self.theta / self.m).sqrt().max(sigma));
        let ts: Vec<f64> = (0..40)
            .map(|i| t_min * (t_max / t_min).powf(i as f64 / 39.0))
            .collect();
        let best = (0..ts.len())
            .min_by(|&i, &j| g(ts[i]).total_cmp(&g(ts[j])))
            .unwrap();
        let (mut lo, mut hi) = (ts[best.saturating_sub(1)], ts[(best + 1).min(ts.len() - 1)]);
        let r = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..40 {
            let (x1, x2) = (hi - r * (hi - lo), lo + r * (hi - lo));
            if g(x1) < g(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        let never = if self.a.abs() < 1.0 {
            self.m * self.w / (1.0 - self.a * self.a)
        } else {
            f64::INFINITY
        };
        g(0.5 * (lo + hi)).min(never).min(self.theta)
    }
    /// min_β g(β) and its argmin: a scan over (0, β_max], then golden
    /// section around the best scan point.
    pub fn optimum(&self, beta_max: f64) -> (f64, f64) {
        let scan = 200;
        let mut best = (f64::INFINITY, 0.0);
        for i in 1..=scan {
            let b = beta_max * i as f64 / scan as f64;
            let g = self.average_cost(b);
            if g < best.0 {
                best = (g, b);
            }
        }
        let h = beta_max / scan as f64;
        let (mut lo, mut hi) = ((best.1 - h).max(1e-9), best.1 + h);
        let r = (5f64.sqrt() - 1.0) / 2.0;
        let (mut x1, mut x2) = (hi - r * (hi - lo), lo + r * (hi - lo));
        let (mut f1, mut f2) = (self.average_cost(x1), self.average_cost(x2));
        for _ in 0..80 {
            if f1 < f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - r * (hi - lo);
                f1 = self.average_cost(x1);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + r * (hi - lo);
                f2 = self.average_cost(x2);
            }
        }
        let b = 0.5 * (lo + hi);
        (self.average_cost(b), b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let (x, w) = gauss_legendre(10);
        // ∫_{−1}^{1} z^18 dz = 2/19 (degree 2n − 2 = 18 is within 2n − 1).
        let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(18)).sum();
        assert!((s - 2.0 / 19.0).abs() < 1e-14, "{s}");
    }
}
