//! Where the error goes on a graded grid with a singular stage weight: a
//! pilot Monte Carlo of the paper's proxy (VoIP) in the grid's whitened
//! axes, which orients and sizes the boxes of the strip (MODEL.md §5b,
//! docs/graded.md).
//!
//! The box of a singular stage must hold the error's distribution, not the
//! no-send set. Measured on a grid (the uniform path, [`super::adapt`]),
//! that distribution is smeared by the interpolation of the forward pass
//! over cells tens of σ wide; simulated, it is not. VoIP's error is the
//! wider one of the two rules every solve values (it sends less than the
//! optimum), so its reach bounds the optimum's.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use voi::linalg::{sym_eig, Matrix};

/// Trials of the pilot.
pub const PILOT_TRIALS: usize = 4000;

/// The pilot's seed (fixed: a solve is deterministic).
pub const PILOT_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

/// What the pilot saw, in the axes it ran in.
#[derive(Debug, Clone)]
pub(super) struct Spread {
    /// Per axis, the largest |ξ_a| over every trial and stage.
    pub reach: Vec<f64>,
    /// The second moment E ξξ', pooled over trials and stages.
    pub second: Matrix,
    /// Per axis, the quantiles [`QUANTILES`] of |ξ_a|, pooled.
    pub quantiles: Vec<Vec<f64>>,
}

/// The quantiles of |ξ_a| the pilot reports.
pub const QUANTILES: [f64; 5] = [0.5, 0.9, 0.99, 0.999, 0.9999];

/// The index of the 99 % quantile in [`QUANTILES`].
pub const Q99: usize = 2;

/// The most samples an axis keeps for its quantiles.
const QUANTILE_SAMPLES: usize = 1 << 20;

/// The problem the pilot simulates, in whitened coordinates.
pub(super) struct PilotProblem<'a> {
    /// Ã = S⁻¹AS.
    pub a_t: &'a Matrix,
    /// M̃_k: one, or one per stage.
    pub m_t: &'a [Matrix],
    /// Which axes the noise excites (N(0, 1) there, 0 elsewhere).
    pub noisy: &'a [bool],
    /// Cov ξ_0 (None: ξ_0 = 0).
    pub xi0_cov: Option<Matrix>,
    /// VoIP's price: send iff ξ'M̃_kξ > θ.
    pub theta: f64,
    /// Probability that a send is lost (the error then goes on).
    pub loss: f64,
    pub stages: usize,
}

/// Runs [`PILOT_TRIALS`] trials of VoIP: ξ_{k+1} = (1 − δ_k)Ãξ_k + z_k,
/// δ_k = [ξ_k'M̃_kξ_k > θ] (delivered with probability 1 − loss), and
/// records ξ_{k+1} for k = 0..K−1.
pub(super) fn spread(p: &PilotProblem) -> voi::Result<Spread> {
    let n = p.a_t.nrows();
    let a: Vec<f64> = (0..n * n).map(|i| p.a_t[(i / n, i % n)]).collect();
    let ms: Vec<Vec<f64>> = p
        .m_t
        .iter()
        .map(|m| (0..n * n).map(|i| m[(i / n, i % n)]).collect())
        .collect();
    // A square root of Cov ξ_0 (eigen-factor: it may be singular).
    let root = match &p.xi0_cov {
        None => None,
        Some(c) => {
            let (vals, u) = sym_eig("Cov xi_0", c)?;
            Some(
                (0..n * n)
                    .map(|i| u[(i / n, i % n)] * vals[i % n].max(0.0).sqrt())
                    .collect::<Vec<f64>>(),
            )
        }
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(PILOT_SEED);
    let mut reach = vec![0.0f64; n];
    let mut second = vec![0.0f64; n * n];
    // The quantiles come from every `every`-th sample (at most
    // QUANTILE_SAMPLES an axis, whatever the horizon).
    let total = PILOT_TRIALS * p.stages;
    let every = total.div_ceil(QUANTILE_SAMPLES).max(1);
    let mut samples: Vec<Vec<f64>> = vec![Vec::with_capacity(total.div_ceil(every)); n];
    let mut seen = 0usize;
    let (mut xi, mut next, mut z) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for _ in 0..PILOT_TRIALS {
        match &root {
            None => xi.iter_mut().for_each(|x| *x = 0.0),
            Some(r) => {
                z.iter_mut()
                    .for_each(|x| *x = StandardNormal.sample(&mut rng));
                for (i, x) in xi.iter_mut().enumerate() {
                    *x = (0..n).map(|j| r[i * n + j] * z[j]).sum();
                }
            }
        }
        for k in 0..p.stages {
            let m = &ms[if ms.len() == 1 { 0 } else { k }];
            let q: f64 = (0..n)
                .map(|i| xi[i] * (0..n).map(|j| m[i * n + j] * xi[j]).sum::<f64>())
                .sum();
            let sent = q > p.theta && !(p.loss > 0.0 && rng.random::<f64>() < p.loss);
            for (zi, &noisy) in z.iter_mut().zip(p.noisy) {
                *zi = if noisy {
                    StandardNormal.sample(&mut rng)
                } else {
                    0.0
                };
            }
            for i in 0..n {
                let kept: f64 = if sent {
                    0.0
                } else {
                    (0..n).map(|j| a[i * n + j] * xi[j]).sum()
                };
                next[i] = kept + z[i];
            }
            std::mem::swap(&mut xi, &mut next);
            let keep = seen.is_multiple_of(every);
            seen += 1;
            for i in 0..n {
                reach[i] = reach[i].max(xi[i].abs());
                if keep {
                    samples[i].push(xi[i].abs());
                }
                for j in 0..n {
                    second[i * n + j] += xi[i] * xi[j];
                }
            }
        }
    }
    let count = (PILOT_TRIALS * p.stages.max(1)) as f64;
    if reach.iter().any(|r| !r.is_finite()) {
        return Err(voi::Error::Overflow {
            what: "the pilot's error (VoIP never brings it back)".into(),
            stage: p.stages,
        });
    }
    let quantiles = samples
        .iter_mut()
        .map(|s| {
            s.sort_unstable_by(f64::total_cmp);
            QUANTILES
                .iter()
                .map(|&q| s.get((q * s.len() as f64) as usize).copied().unwrap_or(0.0))
                .collect()
        })
        .collect();
    Ok(Spread {
        reach,
        quantiles,
        second: Matrix::from_fn(n, n, |i, j| second[i * n + j] / count),
    })
}

/// The rotation of the strip onto the principal axes of the error: on the
/// axes `strip` (those M̃_0 does not see, after its eigen-rotation), the
/// eigenvectors of that block of the error's second moment, in ascending
/// order; the identity elsewhere. It keeps the noise N(0, I) and M̃_0
/// diagonal. None when the strip has fewer than two axes.
pub(super) fn strip_rotation(second: &Matrix, strip: &[usize]) -> voi::Result<Option<Matrix>> {
    let q = strip.len();
    if q < 2 {
        return Ok(None);
    }
    let blk = Matrix::from_fn(q, q, |a, b| second[(strip[a], strip[b])]);
    let (_, u) = sym_eig("the strip's error moment", &blk)?;
    let n = second.nrows();
    let mut r = Matrix::identity(n, n);
    for (a, &i) in strip.iter().enumerate() {
        for (b, &j) in strip.iter().enumerate() {
            r[(i, j)] = u[(a, b)];
        }
    }
    Ok(Some(r))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat(rows: &[&[f64]]) -> Matrix {
        Matrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    }

    /// Never sent (θ = ∞), the error after k steps from ξ_0 = 0 has the
    /// covariance Σ_k = Σ_{j<k} Ã^j Ã^j' (N(0, I) noise): the pooled second
    /// moment is their mean over k = 1..K, within the Monte Carlo error.
    #[test]
    fn the_never_sent_error_has_the_closed_form_covariance() {
        let a = mat(&[&[0.9, 0.3], &[-0.1, 0.8]]);
        let m = [Matrix::zeros(2, 2)];
        let stages = 12;
        let sp = spread(&PilotProblem {
            a_t: &a,
            m_t: &m,
            noisy: &[true, true],
            xi0_cov: None,
            theta: f64::INFINITY,
            loss: 0.0,
            stages,
        })
        .unwrap();
        let (mut sigma, mut mean) = (Matrix::zeros(2, 2), Matrix::zeros(2, 2));
        for _ in 0..stages {
            sigma = &a * &sigma * a.transpose() + Matrix::identity(2, 2);
            mean += &sigma;
        }
        let mean = mean * (1.0 / stages as f64);
        for i in 0..2 {
            for j in 0..2 {
                // The se of one stage's second moment is about
                // sqrt(2/trials) of its scale; the pooled one is no worse.
                let tol = 5.0 * (2.0 / PILOT_TRIALS as f64).sqrt() * mean[(i, i)].max(mean[(j, j)]);
                let (got, want) = (sp.second[(i, j)], mean[(i, j)]);
                assert!(
                    (got - want).abs() <= tol,
                    "({i}, {j}): {got} against {want} ± {tol}"
                );
            }
        }
        // The quantiles are ordered and below the largest |ξ|.
        for (q, &r) in sp.quantiles.iter().zip(&sp.reach) {
            assert!(q.windows(2).all(|w| w[0] <= w[1]) && q[q.len() - 1] <= r);
        }
    }

    /// Always sent (θ = 0): ξ_{k+1} is the noise alone, N(0, 1) on the
    /// noisy axes and exactly 0 on a noise-free one, whose reach is 0.
    #[test]
    fn a_sent_error_is_the_noise_and_noise_free_axes_stay_at_zero() {
        let a = mat(&[&[1.2, 0.5], &[0.4, 1.1]]);
        let m = [Matrix::identity(2, 2)];
        let sp = spread(&PilotProblem {
            a_t: &a,
            m_t: &m,
            noisy: &[true, false],
            xi0_cov: Some(Matrix::identity(2, 2)),
            theta: 0.0,
            loss: 0.0,
            stages: 5,
        })
        .unwrap();
        let count = (PILOT_TRIALS * 5) as f64;
        assert!((sp.second[(0, 0)] - 1.0).abs() <= 5.0 * (2.0 / count).sqrt());
        assert_eq!(
            (sp.second[(1, 1)], sp.second[(0, 1)], sp.reach[1]),
            (0.0, 0.0, 0.0)
        );
    }

    /// A lost send leaves the error to grow: under loss 0.5 the second
    /// moment of an error sent at every stage is well above the noise's
    /// (what every delivered send leaves).
    #[test]
    fn loss_keeps_the_error() {
        let a = mat(&[&[1.0, 0.1], &[0.0, 1.0]]);
        let m = [Matrix::identity(2, 2)];
        let run = |loss| {
            spread(&PilotProblem {
                a_t: &a,
                m_t: &m,
                noisy: &[true, true],
                xi0_cov: None,
                theta: 0.0,
                loss,
                stages: 20,
            })
            .unwrap()
        };
        let (sent, lossy) = (run(0.0), run(0.5));
        assert!(lossy.second[(0, 0)] > 1.5 * sent.second[(0, 0)]);
    }

    /// The strip rotation is orthogonal, the identity off the strip, and
    /// diagonalises the strip's block of the moment (ascending).
    #[test]
    fn the_strip_rotation_diagonalises_the_strips_block() {
        let c = mat(&[&[4.0, 1.5, 0.3], &[1.5, 9.0, 0.7], &[0.3, 0.7, 2.0]]);
        let r = strip_rotation(&c, &[0, 1]).unwrap().unwrap();
        let id = r.transpose() * &r;
        let rotated = r.transpose() * &c * &r;
        for i in 0..3 {
            for j in 0..3 {
                assert!((id[(i, j)] - f64::from(u8::from(i == j))).abs() < 1e-12);
            }
        }
        assert_eq!((r[(2, 2)], r[(0, 2)], r[(2, 0)]), (1.0, 0.0, 0.0));
        assert!(rotated[(0, 1)].abs() < 1e-12 && rotated[(0, 0)] <= rotated[(1, 1)]);
        let trace = rotated[(0, 0)] + rotated[(1, 1)];
        assert!((trace - 13.0).abs() < 1e-12);
        assert!(strip_rotation(&c, &[2]).unwrap().is_none());
    }
}
