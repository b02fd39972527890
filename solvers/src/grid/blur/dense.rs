//! The blur of a graded axis: dense nodes × nodes matrices, exact for
//! the piecewise-linear interpolant on the axis's nodes, applied over each
//! row's nonzero range.

use super::*;

/// The blur of one graded axis as dense matrices.
pub(in crate::grid) struct DenseAxis {
    pub(in crate::grid) nodes: usize,
    pub(in crate::grid) value: Vec<f64>,
    pub(in crate::grid) mass: Vec<f64>,
    /// Per row, the inclusive range of its nonzero entries.
    pub(in crate::grid) value_range: Vec<(usize, usize)>,
    pub(in crate::grid) mass_range: Vec<(usize, usize)>,
}

/// Φ(hi) − Φ(lo) for the standard normal, without cancellation in the
/// tails.
fn normal_mass(lo: f64, hi: f64) -> f64 {
    use statrs::function::erf::erfc;
    let q = |x: f64| 0.5 * erfc(x / std::f64::consts::SQRT_2);
    if lo > 0.0 {
        q(lo) - q(hi)
    } else if hi < 0.0 {
        q(-hi) - q(-lo)
    } else {
        1.0 - q(hi) - q(-lo)
    }
}

fn normal_pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// ∫ hat_j(x) φ(x − c) dx for the hat of node j on the nodes `x` (the
/// edge hats halves: f is zero outside the box).
fn hat_gauss(x: &[f64], j: usize, c: f64) -> f64 {
    let mut sum = 0.0;
    // Rising piece [a, b] (0 at a, 1 at b = x_j).
    if j > 0 {
        let (a, b) = (x[j - 1], x[j]);
        let (lo, hi) = (a - c, b - c);
        sum += ((c - a) * normal_mass(lo, hi) - (normal_pdf(hi) - normal_pdf(lo))) / (b - a);
    }
    // Falling piece [a = x_j, b].
    if j + 1 < x.len() {
        let (a, b) = (x[j], x[j + 1]);
        let (lo, hi) = (a - c, b - c);
        sum += ((b - c) * normal_mass(lo, hi) + (normal_pdf(hi) - normal_pdf(lo))) / (b - a);
    }
    sum
}

impl DenseAxis {
    /// The blur matrices of an axis with nodes `x` (grade `alpha`): for
    /// point samples the trapezoid rule in u, each row normalised; for
    /// lumped values m_l = ∫ f hat_l (`lumped`) K M⁻¹, with K_il =
    /// ∫ hat_l φ(· − x_i) and M the mass matrix of the box's hats, exact
    /// for every piecewise-linear f on the box. The mass matrix is the
    /// transpose of the point-sample one.
    pub(in crate::grid) fn new(x: &[f64], alpha: f64, lumped: bool, matched: bool) -> DenseAxis {
        let n = x.len();
        // Nodal values are point samples of a continuous function: the
        // trapezoid rule in the uniform coordinate u (x = L sinh(αu)/sinh α),
        // weights x'(u_j)Δu, spectrally accurate for smooth integrands as
        // the uniform grid's sampled kernel is.
        let (l, du) = (x[n - 1], 2.0 / (n - 1) as f64);
        let c = (n - 1) / 2;
        // Node j of the axis extended beyond the box, and its weight.
        // Each row normalised over the axis extended beyond the box (as
        // the uniform grid's kernel is normalised before it is cut at the
        // edges), so that a spacing far above the noise's gives the
        // identity.
        let at = |j: i64| -> (f64, f64) {
            let u = (j as f64 - c as f64) / c as f64;
            if alpha == 0.0 {
                let h = x[1] - x[0];
                (u * c as f64 * h, h)
            } else {
                (
                    l * (alpha * u).sinh() / alpha.sinh(),
                    l * alpha * (alpha * u).cosh() / alpha.sinh() * du,
                )
            }
        };
        let norm: Vec<f64> = (0..n)
            .map(|i| {
                (-(n as i64)..2 * n as i64)
                    .map(|j| {
                        let (xj, wj) = at(j);
                        wj * normal_pdf(xj - x[i])
                    })
                    .sum()
            })
            .collect();
        let omega: Vec<f64> = (0..n as i64).map(|j| at(j).1).collect();
        let mut k_full: Vec<f64> = (0..n * n)
            .map(|e| {
                let (i, j) = (e / n, e % n);
                omega[j] * normal_pdf(x[j] - x[i]) / norm[i]
            })
            .collect();
        // A strip axis (`matched`): each interior row's second moment over
        // the extended axis (the box's cut is the zero padding, not a lack
        // of variance) restored to 1 where the cells are coarse (see
        // `match_variance`; a point-sample axis only, as on uniform grids).
        if matched && !lumped {
            for i in 1..n - 1 {
                let var: f64 = (-(n as i64)..2 * n as i64)
                    .map(|j| {
                        let (xj, wj) = at(j);
                        wj * normal_pdf(xj - x[i]) * (xj - x[i]).powi(2)
                    })
                    .sum::<f64>()
                    / norm[i];
                if let Some(t) = unit_variance(var, x[i] - x[i - 1], x[i + 1] - x[i]) {
                    for (d, tap) in t.into_iter().enumerate() {
                        k_full[i * n + i + d - 1] += tap;
                    }
                }
            }
        }
        let mut mass = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                mass[j * n + i] = k_full[i * n + j];
            }
        }
        let value = if !lumped {
            k_full
        } else {
            let k_half: Vec<f64> = (0..n * n).map(|e| hat_gauss(x, e % n, x[e / n])).collect();
            // B = K M⁻¹, row i of B solves M bᵢ = kᵢ (M symmetric
            // tridiagonal): the Thomas algorithm per row.
            let w: Vec<f64> = (0..n - 1).map(|j| x[j + 1] - x[j]).collect();
            let diag: Vec<f64> = (0..n)
                .map(|j| {
                    let l = if j > 0 { w[j - 1] } else { 0.0 };
                    let r = if j + 1 < n { w[j] } else { 0.0 };
                    (l + r) / 3.0
                })
                .collect();
            let off: Vec<f64> = w.iter().map(|&w| w / 6.0).collect();
            let mut out = vec![0.0; n * n];
            let mut cp = vec![0.0; n];
            let mut dp = vec![0.0; n];
            for i in 0..n {
                let r = &k_half[i * n..(i + 1) * n];
                cp[0] = off[0] / diag[0];
                dp[0] = r[0] / diag[0];
                for j in 1..n {
                    let m = diag[j] - off[j - 1] * cp[j - 1];
                    cp[j] = if j + 1 < n { off[j] / m } else { 0.0 };
                    dp[j] = (r[j] - off[j - 1] * dp[j - 1]) / m;
                }
                let o = &mut out[i * n..(i + 1) * n];
                o[n - 1] = dp[n - 1];
                for j in (0..n - 1).rev() {
                    o[j] = dp[j] - cp[j] * o[j + 1];
                }
            }
            out
        };
        // Entries below 1e-16 of their row's largest are dropped (the
        // uniform kernels' reach of 7σ drops 3e-12 of the mass).
        let prune = |m: &mut Vec<f64>, rows: bool| {
            for i in 0..n {
                let at = |j: usize| if rows { i * n + j } else { j * n + i };
                let big = (0..n).map(|j| m[at(j)].abs()).fold(0.0, f64::max);
                for j in 0..n {
                    if m[at(j)].abs() < 1e-16 * big {
                        m[at(j)] = 0.0;
                    }
                }
            }
        };
        let (mut value, mut mass) = (value, mass);
        prune(&mut value, true);
        prune(&mut mass, false);
        let ranges = |m: &[f64]| -> Vec<(usize, usize)> {
            (0..n)
                .map(|i| {
                    let r = &m[i * n..(i + 1) * n];
                    let lo = r.iter().position(|&x| x != 0.0).unwrap_or(0);
                    let hi = r.iter().rposition(|&x| x != 0.0).unwrap_or(0);
                    (lo, hi.max(lo))
                })
                .collect()
        };
        DenseAxis {
            nodes: n,
            value_range: ranges(&value),
            mass_range: ranges(&mass),
            value,
            mass,
        }
    }
}

/// out = the matrix applied along one axis of `input` ([outer][nodes][inner]),
/// each row over its nonzero range only.
pub(in crate::grid) fn dense_axis(
    par: Par,
    input: &[f64],
    out: &mut [f64],
    nodes: usize,
    inner: usize,
    d: &DenseAxis,
    masses: bool,
) {
    let (m, range) = if masses {
        (&d.mass, &d.mass_range)
    } else {
        (&d.value, &d.value_range)
    };
    let block = nodes * inner;
    let split = par.nodes(out.len());
    if inner == 1 {
        // Contiguous lines, LINES at a time (`dense_lines`).
        let lines = |first: usize, ch: &mut [f64]| {
            let count = ch.len() / nodes;
            dense_lines(
                &input[first * nodes..(first + count) * nodes],
                ch,
                m,
                range,
                nodes,
            );
        };
        if split {
            out.par_chunks_mut(nodes * LINES)
                .enumerate()
                .for_each(|(c, ch)| lines(c * LINES, ch));
        } else {
            for (c, ch) in out.chunks_mut(nodes * LINES).enumerate() {
                lines(c * LINES, ch);
            }
        }
        return;
    }
    // One output row (outer o, node i) is `inner` contiguous values: a sum
    // of axpys of the input rows j of the same outer block (`dense_row`).
    let row = |q: usize, dst: &mut [f64]| {
        let (o, i) = (q / nodes, q % nodes);
        let (lo, hi) = range[i];
        let w = &m[i * nodes + lo..=i * nodes + hi];
        dense_row(dst, input, w, o * block + lo * inner, inner);
    };
    if split {
        out.par_chunks_mut(inner)
            .enumerate()
            .for_each(|(q, dst)| row(q, dst));
    } else {
        for (q, dst) in out.chunks_mut(inner).enumerate() {
            row(q, dst);
        }
    }
}

/// Lines of a dense pass at a time (contiguous lines).
const LINES: usize = 8;

/// Columns of a strided dense pass summed at a time (they stay in the
/// first-level cache across the input rows).
const COLS: usize = 512;

/// The dense pass on up to [`LINES`] contiguous lines `src` into `ch`:
/// the lines transposed (node-major, LINES lanes), so that each output's
/// sum over j, in the order of a single line's, runs in LINES independent
/// lanes instead of one latency-bound chain. Vectorised ([`vectorized`]);
/// separate multiplies and adds in the same order on every path, so the
/// same bits.
fn dense_lines(src: &[f64], ch: &mut [f64], m: &[f64], range: &[(usize, usize)], nodes: usize) {
    struct K<'a>(
        &'a [f64],
        &'a mut [f64],
        &'a [f64],
        &'a [(usize, usize)],
        usize,
    );
    impl Kernel for K<'_> {
        type Output = ();
        #[inline(always)]
        fn run(self) {
            dense_lines_body(self.0, self.1, self.2, self.3, self.4)
        }
    }
    vectorized(K(src, ch, m, range, nodes))
}

#[inline(always)]
fn dense_lines_body(
    src: &[f64],
    ch: &mut [f64],
    m: &[f64],
    range: &[(usize, usize)],
    nodes: usize,
) {
    let count = ch.len() / nodes;
    let mut tr = [0.0; 64 * LINES];
    let mut heap = Vec::new();
    let tr: &mut [f64] = if nodes <= 64 {
        &mut tr[..nodes * LINES]
    } else {
        heap.resize(nodes * LINES, 0.0);
        &mut heap
    };
    for (k, line) in src.chunks(nodes).enumerate() {
        for (j, &v) in line.iter().enumerate() {
            tr[j * LINES + k] = v;
        }
    }
    for i in 0..nodes {
        let (lo, hi) = range[i];
        let row = &m[i * nodes..(i + 1) * nodes];
        let mut acc = [0.0; LINES];
        for j in lo..=hi {
            let (w, t) = (row[j], &tr[j * LINES..(j + 1) * LINES]);
            for k in 0..LINES {
                acc[k] += w * t[k];
            }
        }
        for (k, &a) in acc.iter().enumerate().take(count) {
            ch[k * nodes + i] = a;
        }
    }
}

/// One output row of a strided dense pass: dst = Σ_j w_j · (the input row
/// j, `inner` values from `first + j·inner`), each value summed in the
/// order of j, in blocks of [`COLS`] columns (so the bits do not depend on
/// the blocking). Vectorised ([`vectorized`]; the same bits).
fn dense_row(dst: &mut [f64], input: &[f64], w: &[f64], first: usize, inner: usize) {
    struct K<'a>(&'a mut [f64], &'a [f64], &'a [f64], usize, usize);
    impl Kernel for K<'_> {
        type Output = ();
        #[inline(always)]
        fn run(self) {
            dense_row_body(self.0, self.1, self.2, self.3, self.4)
        }
    }
    vectorized(K(dst, input, w, first, inner))
}

#[inline(always)]
fn dense_row_body(dst: &mut [f64], input: &[f64], w: &[f64], first: usize, inner: usize) {
    for c0 in (0..dst.len()).step_by(COLS) {
        let c1 = (c0 + COLS).min(dst.len());
        let d = &mut dst[c0..c1];
        d.iter_mut().for_each(|x| *x = 0.0);
        for (j, &wj) in w.iter().enumerate() {
            let at = first + j * inner;
            for (x, &v) in d.iter_mut().zip(&input[at + c0..at + c1]) {
                *x += wj * v;
            }
        }
    }
}
