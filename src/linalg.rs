//! Small dense linear-algebra helpers over faer.
//!
//! All system matrices are `faer::Mat<f64>`. Hot loops (Monte Carlo, the
//! DP kernels) use plain row-major `Vec<f64>` made by [`to_row_major`], the
//! single conversion point between the two representations.

use crate::error::{Error, Result, MATRIX_TOL};
use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, Side};

/// Dense matrix type of the toolkit.
pub type Matrix = Mat<f64>;

/// Builds a matrix from rows, rejecting empty, ragged and non-finite input.
pub fn from_rows(field: &str, rows: &[Vec<f64>]) -> Result<Matrix> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(Error::EmptyMatrix {
            field: field.into(),
        });
    }
    let cols = rows[0].len();
    for (i, r) in rows.iter().enumerate() {
        if r.len() != cols {
            return Err(Error::Ragged {
                field: field.into(),
                row: i,
                expected: cols,
                found: r.len(),
            });
        }
        for (j, &v) in r.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NonFinite {
                    field: field.into(),
                    row: i,
                    col: j,
                    value: v,
                });
            }
        }
    }
    Ok(Mat::from_fn(rows.len(), cols, |i, j| rows[i][j]))
}

/// Rows of a matrix (for serialisation).
pub fn to_rows(m: &Matrix) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Row-major copy of a matrix, element (i, j) at `i * ncols + j`.
///
/// faer may pad column strides, so this copies element by element rather
/// than reinterpreting the buffer.
pub fn to_row_major(m: &Matrix) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.nrows() * m.ncols());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            v.push(m[(i, j)]);
        }
    }
    v
}

/// Checks the shape of a matrix.
pub fn check_shape(field: &str, m: &Matrix, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(Error::Shape {
            field: field.into(),
            expected_rows: rows,
            expected_cols: cols,
            rows: m.nrows(),
            cols: m.ncols(),
        });
    }
    Ok(())
}

/// Largest absolute entry.
pub fn max_abs(m: &Matrix) -> f64 {
    let mut x = 0.0f64;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            x = x.max(m[(i, j)].abs());
        }
    }
    x
}

/// True when every entry is finite.
pub fn all_finite(m: &Matrix) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()))
}

/// Checks symmetry within `MATRIX_TOL * max(1, max|entry|)`.
pub fn check_symmetric(field: &str, m: &Matrix) -> Result<()> {
    let tol = MATRIX_TOL * max_abs(m).max(1.0);
    for i in 0..m.nrows() {
        for j in (i + 1)..m.ncols() {
            let d = (m[(i, j)] - m[(j, i)]).abs();
            if d > tol {
                return Err(Error::NotSymmetric {
                    field: field.into(),
                    row: i,
                    col: j,
                    asymmetry: d,
                    tolerance: tol,
                });
            }
        }
    }
    Ok(())
}

/// (A + A') / 2.
pub fn symmetrize(m: &Matrix) -> Matrix {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| 0.5 * (m[(i, j)] + m[(j, i)]))
}

/// Eigen-decomposition of a symmetric matrix: eigenvalues ascending, and the
/// orthonormal eigenvectors as columns.
pub fn sym_eig(field: &str, m: &Matrix) -> Result<(Vec<f64>, Matrix)> {
    let s = symmetrize(m);
    let evd = s
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| Error::Eigen {
            field: field.into(),
        })?;
    let vals: Vec<f64> = (0..m.nrows()).map(|i| evd.S().column_vector()[i]).collect();
    Ok((vals, evd.U().to_owned()))
}

/// Smallest eigenvalue of a symmetric matrix.
pub fn min_eigenvalue(field: &str, m: &Matrix) -> Result<f64> {
    Ok(sym_eig(field, m)?.0[0])
}

/// Checks that a square matrix is symmetric positive semidefinite.
pub fn check_psd(field: &str, m: &Matrix) -> Result<()> {
    check_symmetric(field, m)?;
    let tol = MATRIX_TOL * max_abs(m).max(1.0);
    let lmin = min_eigenvalue(field, m)?;
    if lmin < -tol {
        return Err(Error::NotPsd {
            field: field.into(),
            min_eigenvalue: lmin,
            tolerance: tol,
        });
    }
    Ok(())
}

/// Checks that a square matrix is symmetric positive definite.
pub fn check_pd(field: &str, m: &Matrix) -> Result<()> {
    check_symmetric(field, m)?;
    let lmin = min_eigenvalue(field, m)?;
    let tol = MATRIX_TOL * max_abs(m).max(1.0);
    if lmin <= tol {
        return Err(Error::NotPositiveDefinite {
            field: field.into(),
            min_eigenvalue: lmin,
        });
    }
    Ok(())
}

/// A factor S with S S' = M for a symmetric PSD M (S = U sqrt(max(Λ, 0))).
pub fn psd_factor(field: &str, m: &Matrix) -> Result<Matrix> {
    let (vals, u) = sym_eig(field, m)?;
    let n = m.nrows();
    Ok(Mat::from_fn(n, n, |i, j| {
        u[(i, j)] * vals[j].max(0.0).sqrt()
    }))
}

/// Inverse of a square matrix (partial-pivoting LU).
pub fn inverse(m: &Matrix) -> Matrix {
    m.partial_piv_lu().inverse()
}

/// Inverse of a symmetric positive-definite matrix.
pub fn spd_inverse(field: &str, m: &Matrix) -> Result<Matrix> {
    let llt = symmetrize(m)
        .llt(Side::Lower)
        .map_err(|_| Error::NotPositiveDefinite {
            field: field.into(),
            min_eigenvalue: min_eigenvalue(field, m).unwrap_or(f64::NAN),
        })?;
    Ok(llt.inverse())
}

/// Identity matrix.
pub fn eye(n: usize) -> Matrix {
    Mat::identity(n, n)
}

/// Matrix power A^k by repeated multiplication (k is small: a delay).
pub fn mat_pow(a: &Matrix, k: usize) -> Matrix {
    let mut p = eye(a.nrows());
    for _ in 0..k {
        p = a * &p;
    }
    p
}

/// Trace.
pub fn trace(m: &Matrix) -> f64 {
    (0..m.nrows().min(m.ncols())).map(|i| m[(i, i)]).sum()
}

/// tr(A B) without forming the product.
pub fn trace_prod(a: &Matrix, b: &Matrix) -> f64 {
    let mut t = 0.0;
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            t += a[(i, j)] * b[(j, i)];
        }
    }
    t
}

/// Frobenius norm.
pub fn fro(m: &Matrix) -> f64 {
    m.norm_l2()
}

/// Quadratic form x' M x for a row-major M.
///
/// The small-vector helpers below dispatch on the length to fully unrolled
/// fixed-size kernels for the dimensions of [`crate::fixed`] (the Monte
/// Carlo hot loop); the branch is perfectly predicted, the generic loop
/// serves the others.
#[inline(always)]
pub fn quad_form(m: &[f64], x: &[f64]) -> f64 {
    crate::fixed_dim!(x.len(), N => quad_form_n::<N>(m, x), _ => quad_form_n_dyn(m, x, x.len()))
}

#[inline(always)]
fn quad_form_n<const N: usize>(m: &[f64], x: &[f64]) -> f64 {
    quad_form_n_dyn(&m[..N * N], &x[..N], N)
}

#[inline(always)]
fn quad_form_n_dyn(m: &[f64], x: &[f64], n: usize) -> f64 {
    let mut s = 0.0;
    for i in 0..n {
        let mut r = 0.0;
        for j in 0..n {
            r += m[i * n + j] * x[j];
        }
        s += x[i] * r;
    }
    s
}

/// y = M x for a row-major M with `x.len()` columns.
#[inline(always)]
pub fn mat_vec(m: &[f64], x: &[f64], y: &mut [f64]) {
    mat_vec_into::<false>(m, x, y)
}

/// y += M x for a row-major M with `x.len()` columns.
#[inline(always)]
pub fn mat_vec_add(m: &[f64], x: &[f64], y: &mut [f64]) {
    mat_vec_into::<true>(m, x, y)
}

#[inline(always)]
fn mat_vec_into<const ADD: bool>(m: &[f64], x: &[f64], y: &mut [f64]) {
    let (r, c) = (y.len(), x.len());
    crate::fixed_dims!((r, c), (R, C) => mat_vec_n::<R, C, ADD>(m, x, y), _ => mat_vec_dyn::<ADD>(m, x, y, r, c))
}

#[inline(always)]
fn mat_vec_n<const R: usize, const C: usize, const ADD: bool>(m: &[f64], x: &[f64], y: &mut [f64]) {
    mat_vec_dyn::<ADD>(&m[..R * C], &x[..C], &mut y[..R], R, C)
}

#[inline(always)]
fn mat_vec_dyn<const ADD: bool>(m: &[f64], x: &[f64], y: &mut [f64], r: usize, c: usize) {
    for i in 0..r {
        let mut s = 0.0;
        for j in 0..c {
            s += m[i * c + j] * x[j];
        }
        if ADD {
            y[i] += s;
        } else {
            y[i] = s;
        }
    }
}

/// `dst.copy_from_slice(src)` without the library call for short vectors.
#[inline(always)]
pub fn copy_small(dst: &mut [f64], src: &[f64]) {
    assert_eq!(dst.len(), src.len());
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psd_factor_reproduces_matrix() {
        let m = from_rows("M", &[vec![2.0, 0.5], vec![0.5, 1.0]]).unwrap();
        let s = psd_factor("M", &m).unwrap();
        let r = &s * s.transpose();
        assert!(fro(&(&r - &m)) < 1e-12);
    }

    #[test]
    fn row_major_layout() {
        let m = from_rows("M", &[vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]).unwrap();
        assert_eq!(to_row_major(&m), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let mut y = [0.0; 2];
        mat_vec(&to_row_major(&m), &[1.0, 0.0, -1.0], &mut y);
        assert_eq!(y, [-2.0, -2.0]);
    }
}
