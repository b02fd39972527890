//! The grid machinery of MODEL.md §7: whitening, the box, the Gaussian
//! blur kernel and the interpolation stencil.
//!
//! In whitened coordinates ξ = S^{−1}η (S S' = W on the axes W excites) the
//! noise is N(0, I), so E V(y + w) is a separable blur: one 1-D pass per
//! noisy axis. The kernel is exact for the piecewise-linear interpolant of
//! the nodal values: tap d is ∫ hat(z/h − d) φ(z) dz, so blur and
//! multilinear interpolation describe one and the same function.
//!
//! The parts: `whitening`, `lattice` (nodes, cells, interpolation),
//! `stage` (a stage's grid), `stencil`, `blur`, `projection`, and `par`
//! (parallel node loops).

mod blur;
mod lattice;
mod par;
mod projection;
mod stage;
mod stencil;
mod whitening;

pub use blur::{
    kernel, match_variance, no_send_support, Blur, Support, FFT_MIN_TAPS, VARIANCE_TOL,
};
pub(crate) use blur::{mirror_part, mirrored_from};
pub use lattice::{Cell, Grid, MAX_DIM};
pub(crate) use par::for_chunks;
pub use par::{fill_nodes, fill_nodes_many, Par, PAR_MIN_LIGHT, PAR_MIN_NODES};
pub use projection::{
    cell_curvature, find_crossings, find_crossings_par, lumped_cell, lumped_last_axis,
};
pub use stage::StageGrid;
pub use stencil::Stencil;
pub use whitening::{Whitening, NOISE_TOL};

#[cfg(test)]
mod tests {
    use super::blur::*;
    use super::lattice::*;
    use super::par::Par;
    use super::stencil::*;
    use super::whitening::*;
    use faer::Mat;

    /// The blocked blur equals the textbook convolution, summed in tap
    /// order, to the bit, along every axis of a 3-D array whose sizes are
    /// not multiples of the block.
    #[test]
    fn blocked_blur_matches_direct_convolution() {
        let nodes = 21;
        let total = nodes * nodes * nodes;
        let input: Vec<f64> = (0..total)
            .map(|i| ((i * 7919) % 1009) as f64 / 1009.0 - 0.3)
            .collect();
        for (h, lumped) in [(0.4, true), (1.1, false), (3.0, false)] {
            let k = kernel(h, lumped);
            let reach = (k.len() / 2) as isize;
            for inner in [1, nodes, nodes * nodes] {
                let mut out = vec![0.0; total];
                blur_axis(
                    Par::default(),
                    &input,
                    &mut out,
                    nodes,
                    inner,
                    &k,
                    &Lines::full(total, nodes, inner),
                    false,
                );
                for idx in 0..total {
                    let j = ((idx / inner) % nodes) as isize;
                    let mut want = 0.0;
                    for (t, &w) in k.iter().enumerate() {
                        let l = j + t as isize - reach;
                        if (0..nodes as isize).contains(&l) {
                            let src = (idx as isize + (l - j) * inner as isize) as usize;
                            want += w * input[src];
                        }
                    }
                    assert_eq!(
                        out[idx].to_bits(),
                        want.to_bits(),
                        "inner {inner} idx {idx}"
                    );
                }
            }
        }
    }

    /// The FFT convolution equals the direct sum up to rounding, on every
    /// axis of 1-, 2- and 3-D grids, for short and long kernels.
    #[test]
    fn fft_blur_matches_direct_blur() {
        for (dim, nodes, half) in [(1, 101, 8.0), (2, 33, 3.0), (2, 65, 7.5), (3, 17, 6.0)] {
            let g = Grid::new(nodes, vec![half; dim]);
            let wh = Whitening::new(&Mat::identity(dim, dim)).unwrap();
            let direct = Blur::with_fft_threshold(&g, &wh, usize::MAX);
            let fft = Blur::with_fft_threshold(&g, &wh, 0);
            assert_eq!(fft.taps(), 0);
            let u0: Vec<f64> = (0..g.total)
                .map(|i| ((i * 7919) % 1009) as f64 / 1009.0 + 0.5)
                .collect();
            let (mut a, mut b) = (u0.clone(), u0.clone());
            let mut scratch = vec![0.0; g.total];
            direct.apply(Par::default(), &g, &mut a, &mut scratch);
            fft.apply(Par::default(), &g, &mut b, &mut scratch);
            let max = a.iter().cloned().fold(0.0, f64::max);
            let err = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(
                err <= 1e-13 * max,
                "dim {dim} nodes {nodes}: {err:e} of {max}"
            );
            // Mass is conserved away from the edges; the blur changed u.
            assert!(a.iter().zip(&u0).any(|(x, y)| (x - y).abs() > 1e-3));
        }
    }

    /// The blur of an even table restricted to its support (lines outside
    /// skipped, passes reordered) and folded (half the lines, the others
    /// mirrored) equals the plain blur up to rounding and is exactly even,
    /// for the direct and the FFT kernels, in 1-, 2- and 3-D.
    #[test]
    fn support_and_fold_give_the_plain_blur() {
        for (dim, nodes, half) in [(1, 101, 8.0), (2, 33, 3.0), (2, 65, 7.5), (3, 17, 6.0)] {
            let g = Grid::new(nodes, vec![half; dim]);
            let wh = Whitening::new(&Mat::identity(dim, dim)).unwrap();
            for threshold in [usize::MAX, 0] {
                let blur = Blur::with_fft_threshold(&g, &wh, threshold);
                // Even, and zero outside an off-centre-shaped box: nonzero
                // where |coordinate offset| ≤ r_a on each axis.
                let radius = [nodes / 5, nodes / 3, nodes / 4];
                let c = (nodes / 2) as isize;
                let u0: Vec<f64> = (0..g.total)
                    .map(|i| {
                        let mut r = i;
                        let mut inside = true;
                        let mut key = 0usize;
                        for a in (0..dim).rev() {
                            let j = (r % nodes) as isize;
                            r /= nodes;
                            let off = j - c;
                            inside &= off.unsigned_abs() <= radius[a];
                            key = key * 31 + off.unsigned_abs() * (a + 3) + usize::from(off > 0);
                        }
                        if inside {
                            ((key * 7919) % 1009) as f64 / 1009.0 + 0.1
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let even: Vec<f64> = (0..g.total).map(|i| u0[i] + u0[g.total - 1 - i]).collect();
                let mut scratch = vec![0.0; g.total];
                let mut plain = even.clone();
                blur.apply(Par::default(), &g, &mut plain, &mut scratch);
                let b: Vec<(usize, usize)> = (0..dim)
                    .map(|a| (nodes / 2 - radius[a], nodes / 2 + radius[a]))
                    .collect();
                for fold in [false, true] {
                    let mut fast = even.clone();
                    blur.apply_on(
                        Par::default(),
                        &g,
                        &mut fast,
                        &mut scratch,
                        &Support::Box(b.clone()),
                        fold,
                    );
                    let max = plain.iter().cloned().fold(0.0, f64::max);
                    let err = plain
                        .iter()
                        .zip(&fast)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f64::max);
                    assert!(err <= 1e-13 * max, "dim {dim} fold {fold}: {err:e}");
                    if fold {
                        let bad = (0..g.total).find(|&i| fast[i] != fast[g.total - 1 - i]);
                        assert!(
                            bad.is_none(),
                            "dim {dim} threshold {threshold}: not even at {bad:?} of {}",
                            g.total
                        );
                    }
                }
                let mut empty = even.clone();
                blur.apply_on(
                    Par::default(),
                    &g,
                    &mut empty,
                    &mut scratch,
                    &Support::Empty,
                    false,
                );
                assert!(empty.iter().all(|&x| x == 0.0));
            }
        }
    }

    /// The boxed blur (dense arrays over the growing support box) gives
    /// the bits of the pass-by-pass blur over the whole grid, for even and
    /// general tables, centred and off-centre boxes, and a noiseless axis,
    /// in 1- to 4-D.
    #[test]
    fn boxed_blur_has_the_bits_of_the_line_blur() {
        for (dim, nodes, half) in [(1, 41, 8.0), (2, 33, 5.0), (3, 17, 6.0), (4, 13, 4.0)] {
            let g = Grid::new(nodes, vec![half; dim]);
            for noiseless in [None, Some(0)] {
                let mut w = Mat::<f64>::identity(dim, dim);
                if let Some(a) = noiseless.filter(|_| dim > 1) {
                    w[(a, a)] = 0.0;
                }
                let wh = Whitening::new(&w).unwrap();
                let blur = Blur::new(&g, &wh);
                // Every noisy axis a direct sum (the boxed path's case).
                let direct: usize = (0..dim)
                    .filter(|&a| wh.noisy[a])
                    .map(|a| kernel(g.h[a], a + 1 == dim).len())
                    .sum();
                assert_eq!(blur.taps(), direct, "dim {dim}");
                let c = nodes / 2;
                for (even, shift) in [(true, 0), (false, 0), (false, 1)] {
                    let radius: Vec<usize> = (0..dim).map(|a| 1 + (a * 3 + 2) % (c - 1)).collect();
                    let b: Vec<(usize, usize)> = (0..dim)
                        .map(|a| (c - radius[a] + shift, c + radius[a]))
                        .collect();
                    let inside = |i: usize| {
                        (0..dim).all(|a| {
                            let j = (i / g.stride[a]) % nodes;
                            (b[a].0..=b[a].1).contains(&j)
                        })
                    };
                    let raw: Vec<f64> = (0..g.total)
                        .map(|i| {
                            if inside(i) {
                                ((i * 7919) % 1009) as f64 / 1009.0 - 0.2
                            } else {
                                0.0
                            }
                        })
                        .collect();
                    let u0: Vec<f64> = if even {
                        (0..g.total)
                            .map(|i| raw[i] + raw[g.total - 1 - i])
                            .collect()
                    } else {
                        raw
                    };
                    let support = Support::Box(b.clone());
                    let mut scratch = vec![0.0; g.total];
                    let mut lines = u0.clone();
                    blur.apply_lines(Par::default(), &g, &mut lines, &mut scratch, &support, even);
                    let mut boxed = u0.clone();
                    let mut scratch = vec![1.0; g.total];
                    // The boxed arrays themselves (production takes them
                    // from 3-D on, `apply_on`).
                    assert!(blur.try_boxed(Par::default(), &g, &mut boxed, &mut scratch, &b, even));
                    let bad = (0..g.total).find(|&i| lines[i].to_bits() != boxed[i].to_bits());
                    assert!(
                        bad.is_none(),
                        "dim {dim} even {even} shift {shift} noiseless {noiseless:?}: {:?}",
                        bad.map(|i| (i, lines[i], boxed[i]))
                    );
                    assert!(boxed.iter().any(|&x| x != 0.0));
                }
            }
        }
    }

    /// The support of a send table covers every node that does not send
    /// and its neighbours along the last axis.
    #[test]
    fn no_send_support_covers_the_no_send_nodes() {
        let g = Grid::new(9, vec![1.0; 2]);
        let mut send = vec![true; g.total];
        assert_eq!(no_send_support(Par::default(), &g, &send), Support::Empty);
        send[3 * 9 + 4] = false;
        send[5 * 9 + 2] = false;
        assert_eq!(
            no_send_support(Par::default(), &g, &send),
            Support::Box(vec![(3, 5), (1, 5)])
        );
    }

    #[test]
    fn fft_lengths_are_smooth_and_large_enough() {
        for n in [2, 7, 96, 97, 200, 385, 1000] {
            let l = fft_len(n);
            assert!(l >= n && l.is_multiple_of(2), "{n} -> {l}");
            let mut r = l;
            for p in [2, 3] {
                while r.is_multiple_of(p) {
                    r /= p;
                }
            }
            assert_eq!(r, 1, "{n} -> {l}");
            assert!(l < 2 * n + 2, "{n} -> {l}");
        }
    }

    /// The stencil's fast interior path and its edge path give the bits
    /// of the general interpolation, in 1 to 4 dimensions, on uniform and
    /// graded grids, for points inside, at the edge of and outside the box.
    #[test]
    fn stencil_interpolation_matches_general_interpolation() {
        for (dim, grade) in (1..=MAX_DIM).flat_map(|d| [(d, 0.0), (d, 2.0)]) {
            let from = Grid::new(9, vec![2.0; dim]);
            let to = Grid::graded(11, vec![2.2; dim], vec![grade; dim]);
            let v: Vec<f64> = (0..to.total).map(|i| ((i * 31) % 17) as f64).collect();
            // A rotation-like map that sends the outer nodes off the box.
            let a: Vec<f64> = (0..dim * dim)
                .map(|k| if k % (dim + 1) == 0 { 1.2 } else { 0.1 })
                .collect();
            let st = Stencil::new(Par::default(), &from, &to, &a);
            let (mut xi, mut y) = (vec![0.0; dim], vec![0.0; dim]);
            let (mut inside, mut edge, mut outside) = (0, 0, 0);
            for idx in 0..from.total {
                from.point(idx, &mut xi);
                voi::linalg::mat_vec(&a, &xi, &mut y);
                let want = to.interp(&v, &y).unwrap_or(-1.0);
                assert_eq!(st.apply(&to, idx, &v, -1.0).to_bits(), want.to_bits());
                match st.base[idx] {
                    OUTSIDE => outside += 1,
                    b if b & EDGE != 0 => edge += 1,
                    _ => inside += 1,
                }
            }
            assert!(
                inside > 0 && edge > 0 && outside > 0,
                "{dim}: {inside} {edge} {outside}"
            );
        }
    }

    #[test]
    fn kernel_variance_plus_hat_variance_is_one() {
        // The effective kernel (the kernel plus the hat of the lumped
        // projection) must have the noise's unit variance.
        for h in [0.05, 0.3, 0.6] {
            let k = kernel(h, true);
            let r = (k.len() / 2) as f64;
            let sum: f64 = k.iter().sum();
            let var: f64 = k
                .iter()
                .enumerate()
                .map(|(i, w)| w * ((i as f64 - r) * h).powi(2))
                .sum();
            assert!((sum - 1.0).abs() < 1e-14);
            assert!((var + h * h / 6.0 - 1.0).abs() < 1e-7, "h {h}: var {var}");
        }
    }

    /// A graded axis: nodes antisymmetric about 0, the box's ends exact,
    /// spacing growing away from the centre (to about α/sinh α of the
    /// uniform spacing there); an axis with grade 0 keeps the uniform
    /// grid's bits.
    #[test]
    fn graded_nodes_are_symmetric_and_finer_at_the_centre() {
        let g = Grid::graded(21, vec![5.0, 3.0], vec![3.0, 0.0]);
        let u = Grid::new(21, vec![5.0, 3.0]);
        let x = &g.x[0];
        assert_eq!((x[0], x[20], x[10]), (-5.0, 5.0, 0.0));
        for j in 0..21 {
            assert_eq!(x[j], -x[20 - j]);
            assert_eq!(g.x[1][j].to_bits(), u.x[1][j].to_bits());
        }
        let w: Vec<f64> = (10..20).map(|j| x[j + 1] - x[j]).collect();
        assert!(w.windows(2).all(|p| p[1] > p[0]), "{w:?}");
        let ratio = w[0] / u.h[0];
        let al: f64 = 3.0;
        assert!((ratio - al / al.sinh()).abs() < 0.02, "{ratio}");
    }

    /// The matched kernel of a strip axis keeps the sum, the symmetry and
    /// the unit variance; once the sampled Gaussian is the identity it is
    /// the closed-form [1/(2h²), 1 − 1/h², 1/(2h²)]; a fine axis's kernel
    /// keeps its bits. So the blur of a quadratic along a coarse strip adds
    /// exactly the noise's variance, on uniform and graded grids, where the
    /// plain blur adds none.
    #[test]
    fn a_coarse_strip_blur_adds_the_noise_variance() {
        for h in [0.3, 0.9, 1.5, 2.5, 8.0, 40.0] {
            let plain = kernel(h, false);
            let mut k = plain.clone();
            match_variance(&mut k, h);
            let c = k.len() / 2;
            let sum: f64 = k.iter().sum();
            let var: f64 = (0..k.len())
                .map(|i| k[i] * ((i as f64 - c as f64) * h).powi(2))
                .sum();
            assert!(
                (sum - 1.0).abs() < 1e-14 && (var - 1.0).abs() < 1e-12,
                "h {h}: {sum} {var}"
            );
            assert!((0..k.len()).all(|i| k[i] == k[k.len() - 1 - i]), "h {h}");
            if h <= 0.3 {
                assert!(k
                    .iter()
                    .zip(&plain)
                    .all(|(a, b)| a.to_bits() == b.to_bits()));
            }
            if h >= 8.0 {
                let side = 0.5 / (h * h);
                assert!(
                    (k[c - 1] - side).abs() < 1e-15 && (k[c] - (1.0 - 2.0 * side)).abs() < 1e-15
                );
            }
        }
        for grade in [0.0, 2.0] {
            // Axis 1 noise-free: only the strip is blurred.
            let g = Grid::graded(21, vec![200.0, 12.0], vec![grade, 0.0]);
            let mut wh = Whitening::new(&Mat::identity(2, 2)).unwrap();
            wh.noisy = vec![true, false];
            for strip in [false, true] {
                wh.strip = vec![strip, false];
                let blur = Blur::new(&g, &wh);
                let mut u: Vec<f64> = (0..g.total).map(|i| g.coord(0, i / 21).powi(2)).collect();
                let mut scratch = vec![0.0; g.total];
                blur.apply(Par::default(), &g, &mut u, &mut scratch);
                // Interior nodes of axis 0 (to the rounding of x² up to
                // 4·10⁴).
                for j in 1..20 {
                    let x = g.coord(0, j);
                    let added = u[j * 21 + 10] - x * x;
                    let want = if strip { 1.0 } else { 0.0 };
                    assert!(
                        (added - want).abs() < 1e-9 + 1e-7 * x * x,
                        "grade {grade} strip {strip} node {j}: added {added}"
                    );
                }
            }
        }
    }

    /// On a graded grid, locate finds the cell holding y and the
    /// curvature-corrected interpolation reproduces every quadratic
    /// (MODEL.md §7's property of the uniform grid), in 1-4 dimensions.
    #[test]
    fn graded_interpolation_reproduces_quadratics() {
        for dim in 1..=4 {
            let half: Vec<f64> = (0..dim).map(|a| 4.0 + a as f64).collect();
            let grade: Vec<f64> = (0..dim).map(|a| [2.5, 0.0, 1.0, 2.0][a]).collect();
            let g = Grid::graded(17, half.clone(), grade);
            let q = |y: &[f64]| -> f64 {
                let mut v = 0.7;
                for i in 0..y.len() {
                    v += (0.3 + i as f64) * y[i] * y[i] - 0.4 * y[i];
                    for j in 0..i {
                        v += 0.25 * y[i] * y[j];
                    }
                }
                v
            };
            let mut p = vec![0.0; dim];
            let vals: Vec<f64> = (0..g.total)
                .map(|i| {
                    g.point(i, &mut p);
                    q(&p)
                })
                .collect();
            for s in 0..500 {
                let y: Vec<f64> = (0..dim)
                    .map(|a| half[a] * (((s * 7919 + a * 104_729) % 2001) as f64 / 1000.0 - 1.0))
                    .collect();
                let c = g.locate(&y).unwrap();
                for a in 0..dim {
                    let (b, t) = (c.b[a] as usize, c.t[a]);
                    let x = g.coord(a, b) + t * g.cell_width(a, b);
                    assert!((x - y[a]).abs() < 1e-12 && (0.0..=1.0).contains(&t));
                }
                let got = g.interp(&vals, &y).unwrap();
                assert!(
                    (got - q(&y)).abs() < 1e-10,
                    "{dim} {y:?}: {got} vs {}",
                    q(&y)
                );
            }
            assert!(g.locate(&vec![half[0] * 1.01; dim]).is_none());
        }
    }

    /// The axis-by-axis evaluation of the graded interpolation (the path
    /// of every graded stencil and query) equals the plain sum over the
    /// corners of the multilinear weight times value and second
    /// derivatives, up to rounding, on tables that are not quadratic, in
    /// cells at the box's edges (the edge rule) and inside, in 1-4
    /// dimensions, with 9 nodes (the least grid: the window of four nodes
    /// shifted at both ends).
    #[test]
    fn graded_cross_interpolation_is_the_corner_sum() {
        for dim in 1..=4 {
            let half: Vec<f64> = (0..dim).map(|a| 3.0 + a as f64).collect();
            let grade: Vec<f64> = (0..dim).map(|a| [2.0, 0.0, 3.0, 1.0][a]).collect();
            let g = Grid::graded(9, half.clone(), grade);
            let vals: Vec<f64> = (0..g.total)
                .map(|i| ((i * 7919) % 1009) as f64 / 1009.0 - 0.4)
                .collect();
            let mut edges = 0;
            for s in 0..400 {
                let y: Vec<f64> = (0..dim)
                    .map(|a| half[a] * (((s * 7919 + a * 104_729) % 2001) as f64 / 1000.0 - 1.0))
                    .collect();
                let c = g.locate(&y).unwrap();
                edges += usize::from((0..dim).any(|a| c.b[a] == 0 || c.b[a] == 7));
                let want = g.interp_graded(&vals, &c);
                let got = voi::fixed_dim!(
                    dim, D => g.interp_graded_fixed::<D, 1>([&vals], &c)[0],
                    _ => unreachable!(),
                );
                assert!(
                    (got - want).abs() <= 1e-13 * (1.0 + want.abs()),
                    "{dim} {y:?}: {got} vs {want}"
                );
            }
            assert!(edges > 40 && edges < 400, "{dim}: {edges} edge cells");
        }
    }

    /// ∫ f over [a, b] by composite Simpson with 2000 panels (the
    /// reference the closed forms are checked against).
    fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
        let n = 2000;
        let h = (b - a) / n as f64;
        (0..=n)
            .map(|i| {
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                w * f(a + i as f64 * h)
            })
            .sum::<f64>()
            * h
            / 3.0
    }

    /// The lumped blur of a graded axis is exact for a piecewise-linear f
    /// on the box (zero outside): fed the moments m_l = ∫ f hat_l, it
    /// returns ∫ f(x) φ(x − x_i) dx at every node, both by quadrature.
    #[test]
    fn graded_lumped_blur_is_exact_for_piecewise_linear_functions() {
        let g = Grid::graded(15, vec![6.0], vec![2.0]);
        let x = &g.x[0];
        let n = x.len();
        let v: Vec<f64> = (0..n).map(|j| ((j * 37) % 11) as f64 / 5.0 - 1.0).collect();
        // f and the hats, cell by cell.
        let f = |y: f64| -> f64 {
            let c = g.locate(&[y]).unwrap();
            let (b, t) = (c.b[0] as usize, c.t[0]);
            v[b] * (1.0 - t) + v[b + 1] * t
        };
        let hat = |l: usize, y: f64| -> f64 {
            if l > 0 && y >= x[l - 1] && y <= x[l] {
                (y - x[l - 1]) / (x[l] - x[l - 1])
            } else if l + 1 < n && y >= x[l] && y <= x[l + 1] {
                (x[l + 1] - y) / (x[l + 1] - x[l])
            } else {
                0.0
            }
        };
        // m_l = ∫ f hat_l, cell by cell by Simpson.
        let moment = |l: usize| -> f64 {
            (l.saturating_sub(1)..(l + 1).min(n - 1))
                .map(|cell| simpson(|y| f(y) * hat(l, y), x[cell], x[cell + 1]))
                .sum()
        };
        let mut u: Vec<f64> = (0..n).map(moment).collect();
        let wh = Whitening::new(&Mat::identity(1, 1)).unwrap();
        let blur = Blur::new(&g, &wh);
        let mut scratch = vec![0.0; n];
        blur.apply(Par::default(), &g, &mut u, &mut scratch);
        for i in 0..n {
            let want: f64 = (0..n - 1)
                .map(|cell| {
                    let phi = |y: f64| {
                        (-0.5 * (y - x[i]).powi(2)).exp() / (2.0 * std::f64::consts::PI).sqrt()
                    };
                    simpson(|y| f(y) * phi(y), x[cell], x[cell + 1])
                })
                .sum();
            assert!((u[i] - want).abs() < 1e-9, "node {i}: {} vs {want}", u[i]);
        }
    }

    /// The dense pass of a graded axis (contiguous lines eight at a time,
    /// strided rows in column blocks, vectorised for the CPU) gives, to
    /// the bit, the plain sum Σ_j m_ij u_j over each row's range in the
    /// order of j: along each axis of a 3-D array of 67 nodes an axis (more
    /// than the transpose's 64-node stack buffer; 67² lines, so a last
    /// chunk of one line; strided rows of 67 and 67² values, the latter in
    /// several column blocks), for the value and the mass matrices.
    #[test]
    fn dense_passes_are_the_plain_row_sums() {
        let nn = 67;
        let x = Grid::graded(nn, vec![10.0], vec![3.0]).x[0].clone();
        let d = DenseAxis::new(&x, 3.0, false, false);
        let total = nn * nn * nn;
        let u: Vec<f64> = (0..total)
            .map(|i| ((i * 7919) % 1013) as f64 / 97.0 - 5.0)
            .collect();
        for inner in [1, nn, nn * nn] {
            for masses in [false, true] {
                let mut out = vec![f64::NAN; total];
                dense_axis(Par::default(), &u, &mut out, nn, inner, &d, masses);
                let (m, range) = if masses {
                    (&d.mass, &d.mass_range)
                } else {
                    (&d.value, &d.value_range)
                };
                for (idx, &got) in out.iter().enumerate() {
                    let (o, i, r) = (idx / (nn * inner), (idx / inner) % nn, idx % inner);
                    let (lo, hi) = range[i];
                    let mut want = 0.0;
                    for j in lo..=hi {
                        want += m[i * nn + j] * u[o * nn * inner + j * inner + r];
                    }
                    assert_eq!(
                        got.to_bits(),
                        want.to_bits(),
                        "inner {inner}, masses {masses}, node {idx}"
                    );
                }
            }
        }
    }

    /// The nodal blur of a graded axis is the Gaussian expectation of a
    /// smooth function at the nodes well inside the box (x² + 1 for x²,
    /// e^{−1/2} cos x for cos x), and its mass matrix moves each interior
    /// node's mass without loss.
    #[test]
    fn graded_nodal_blur_is_the_gaussian_expectation() {
        let g = Grid::graded(41, vec![14.0], vec![2.0]);
        let x = &g.x[0];
        let nn = g.nodes;
        let d = DenseAxis::new(x, 2.0, false, false);
        type Case = (fn(f64) -> f64, fn(f64) -> f64);
        let cases: [Case; 2] = [
            (|y| y * y, |y| y * y + 1.0),
            (|y| y.cos(), |y| (-0.5f64).exp() * y.cos()),
        ];
        for (f, ef) in cases {
            let v: Vec<f64> = x.iter().map(|&y| f(y)).collect();
            for i in 0..nn {
                if x[i].abs() > 6.0 {
                    continue;
                }
                let got: f64 = (0..nn).map(|j| d.value[i * nn + j] * v[j]).sum();
                assert!(
                    (got - ef(x[i])).abs() < 1e-6,
                    "x {}: {got} vs {}",
                    x[i],
                    ef(x[i])
                );
            }
        }
        // Mass: a unit mass at an interior node stays whole.
        for j in 0..nn {
            if x[j].abs() > 6.0 {
                continue;
            }
            let col: f64 = (0..nn).map(|i| d.mass[i * nn + j]).sum();
            assert!((col - 1.0).abs() < 1e-9, "node {j}: {col}");
        }
    }
}
