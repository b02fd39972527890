//! Continuous-time plants, as users have them, sampled by the exact
//! zero-order hold (the input held constant over each period h):
//!
//! ```text
//! dx = (A_c x + B_c u) dt + dβ,   E dβ dβ' = W_c dt
//! x_{k+1} = A x_k + B u_k + w_k,  A = e^{A_c h},  B = ∫_0^h e^{A_c s} ds B_c,
//! w_k ~ N(0, W),                  W = ∫_0^h e^{A_c s} W_c e^{A_c' s} ds
//! ```
//!
//! A and B come from one matrix exponential of the block matrix
//! [[A_c, B_c], [0, 0]]·h, and W by Van Loan's method (C. F. Van Loan,
//! "Computing integrals involving the matrix exponential", IEEE TAC 23,
//! 1978): e^{[[−A_c, W_c], [0, A_c']]·h} = [[·, F₁₂], [0, F₂₂]] and
//! W = F₂₂'F₁₂. The exponentials are nalgebra's (Padé with scaling and
//! squaring). Q and R weight the sampled state and input of each step, as
//! in a `[system]` table; `ContinuousSpec::check` (in [`crate::model`],
//! which owns the validation of systems) samples and validates.

use crate::error::{Error, Result};
use crate::linalg::{from_rows, Matrix};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The `[continuous]` table of a config, as written (unchecked).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContinuousSpec {
    /// A_c (n×n).
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    /// B_c (n×m).
    #[serde(rename = "B")]
    pub b: Vec<Vec<f64>>,
    /// Noise intensity W_c (n×n, PSD): E dβ dβ' = W_c dt.
    #[serde(rename = "W")]
    pub w: Vec<Vec<f64>>,
    /// Stage weights of the sampled state and input.
    #[serde(rename = "Q")]
    pub q: Vec<Vec<f64>>,
    #[serde(rename = "R")]
    pub r: Vec<Vec<f64>>,
    #[serde(rename = "Qf", default, skip_serializing_if = "Option::is_none")]
    pub qf: Option<Vec<Vec<f64>>>,
    #[serde(rename = "R0", default, skip_serializing_if = "Option::is_none")]
    pub r0: Option<Vec<Vec<f64>>>,
    /// Sampling period h (seconds, > 0).
    pub h: f64,
    /// Network delay τ in sampling periods.
    pub delay: i64,
    /// Horizon T in sampling periods.
    pub horizon: i64,
}

/// The sampled (A, B, W) of a continuous-time plant.
#[derive(Debug, Clone)]
pub struct Sampled {
    pub a: Matrix,
    pub b: Matrix,
    pub w: Matrix,
}

fn to_na(m: &Matrix) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

fn rows_of(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Exact zero-order hold of (A_c, B_c) and Van Loan's sampled noise
/// covariance of W_c over a period h.
pub fn sample(a_c: &Matrix, b_c: &Matrix, w_c: &Matrix, h: f64) -> Result<Sampled> {
    if !(h.is_finite() && h > 0.0) {
        return Err(Error::param("h", h, "must be a positive finite period"));
    }
    let n = a_c.nrows();
    let m = b_c.ncols();
    let (a, b, w) = (to_na(a_c), to_na(b_c), to_na(w_c));
    // [[A_c, B_c], [0, 0]] h.
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(&a * h));
    big.view_mut((0, n), (n, m)).copy_from(&(&b * h));
    let e = big.exp();
    let ad = e.view((0, 0), (n, n)).into_owned();
    let bd = e.view((0, n), (n, m)).into_owned();
    // Van Loan: [[−A_c, W_c], [0, A_c']] h.
    let mut vl = DMatrix::zeros(2 * n, 2 * n);
    vl.view_mut((0, 0), (n, n)).copy_from(&(-&a * h));
    vl.view_mut((0, n), (n, n)).copy_from(&(&w * h));
    vl.view_mut((n, n), (n, n)).copy_from(&(a.transpose() * h));
    let f = vl.exp();
    let f12 = f.view((0, n), (n, n)).into_owned();
    let f22 = f.view((n, n), (n, n)).into_owned();
    let wd = f22.transpose() * f12;
    let wd = (&wd + wd.transpose()) * 0.5;
    if [&ad, &bd, &wd]
        .iter()
        .any(|x| x.iter().any(|v| !v.is_finite()))
    {
        return Err(Error::param(
            "h",
            h,
            "the sampled matrices overflow: use a shorter period",
        ));
    }
    let conv = |name: &str, x: &DMatrix<f64>| from_rows(name, &rows_of(x));
    Ok(Sampled {
        a: conv("A", &ad)?,
        b: conv("B", &bd)?,
        w: conv("W", &wd)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat(r: &[&[f64]]) -> Matrix {
        from_rows("M", &r.iter().map(|x| x.to_vec()).collect::<Vec<_>>()).unwrap()
    }

    /// The double integrator ẍ = u + noise: A = [[1, h], [0, 1]],
    /// B = [h²/2, h]', and with W_c = diag(0, q) the closed form
    /// W = q [[h³/3, h²/2], [h²/2, h]].
    #[test]
    fn double_integrator_matches_its_closed_forms() {
        let (h, q) = (0.1, 2.5);
        let s = sample(
            &mat(&[&[0.0, 1.0], &[0.0, 0.0]]),
            &mat(&[&[0.0], &[1.0]]),
            &mat(&[&[0.0, 0.0], &[0.0, q]]),
            h,
        )
        .unwrap();
        let want_a = [[1.0, h], [0.0, 1.0]];
        let want_b = [h * h / 2.0, h];
        let want_w = [
            [q * h.powi(3) / 3.0, q * h * h / 2.0],
            [q * h * h / 2.0, q * h],
        ];
        for i in 0..2 {
            assert!((s.b[(i, 0)] - want_b[i]).abs() < 1e-15, "B {i}");
            for j in 0..2 {
                assert!((s.a[(i, j)] - want_a[i][j]).abs() < 1e-15, "A {i}{j}");
                assert!(
                    (s.w[(i, j)] - want_w[i][j]).abs() < 1e-14 * q,
                    "W {i}{j}: {:?}",
                    s.w
                );
            }
        }
    }

    /// A scalar ẋ = a x + b u + noise: A = e^{ah}, B = b (e^{ah} − 1)/a,
    /// W = w (e^{2ah} − 1)/(2a).
    #[test]
    fn scalar_matches_its_closed_forms() {
        let (a, b, w, h) = (-1.7, 0.4, 0.3, 0.25);
        let s = sample(&mat(&[&[a]]), &mat(&[&[b]]), &mat(&[&[w]]), h).unwrap();
        let e = (a * h).exp();
        assert!((s.a[(0, 0)] - e).abs() < 1e-15);
        assert!((s.b[(0, 0)] - b * (e - 1.0) / a).abs() < 1e-15);
        assert!((s.w[(0, 0)] - w * ((2.0 * a * h).exp() - 1.0) / (2.0 * a)).abs() < 1e-15);
    }

    #[test]
    fn a_bad_period_is_refused() {
        let one = mat(&[&[1.0]]);
        for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = sample(&one, &one, &one, h).unwrap_err().to_string();
            assert!(e.contains('h'), "{e}");
        }
    }
}
