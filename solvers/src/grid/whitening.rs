//! Whitening (MODEL.md §7): η = Sξ with SS' = W on the axes W excites,
//! so the noise becomes N(0, I) there and the blur is separable.

use crate::error::Result;
use faer::Mat;
use voi::linalg::{inverse, sym_eig, Matrix};

/// Relative eigenvalue below which an axis of W counts as noise-free.
pub const NOISE_TOL: f64 = 1e-12;

/// η = S ξ with S S' = W on the noisy axes; noise-free axes keep unit scale
/// and get no blur.
#[derive(Debug, Clone)]
pub struct Whitening {
    pub s: Matrix,
    pub s_inv: Matrix,
    pub noisy: Vec<bool>,
    /// The axes of a singular weight's strip on a graded grid (no stage-0
    /// weight on them; set by the DP's plan, all false here): their cells
    /// are typically many σ wide, and their point-sample blur is held to
    /// the noise's unit variance exactly ([`crate::grid::match_variance`]).
    pub strip: Vec<bool>,
}

impl Whitening {
    pub fn new(w: &Matrix) -> Result<Whitening> {
        let (vals, u) = sym_eig("W", w)?;
        let n = w.nrows();
        let vmax = vals.iter().cloned().fold(0.0, f64::max);
        let noisy: Vec<bool> = vals
            .iter()
            .map(|&v| v > NOISE_TOL * vmax.max(f64::MIN_POSITIVE))
            .collect();
        let scale: Vec<f64> = vals
            .iter()
            .zip(&noisy)
            .map(|(&v, &z)| if z { v.sqrt() } else { 1.0 })
            .collect();
        let s = Mat::from_fn(n, n, |i, j| u[(i, j)] * scale[j]);
        let s_inv = inverse(&s);
        Ok(Whitening {
            s,
            s_inv,
            strip: vec![false; n],
            noisy,
        })
    }
}
