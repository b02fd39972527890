//! Where the error of the paper's proxy (VoIP) goes, in the grid's own
//! coordinates: a Monte Carlo of the triggering problem under VoIP, with
//! the error ξ = S⁻¹η read in the whitened, rotated axes of the grid that
//! `dp::prepare` builds, next to that grid's box. A grid can only value a
//! plant whose error its box holds at a spacing that resolves the
//! no-send band (docs/presets.md, cart_pole).
//!
//! `cargo run --release -p voi-solvers --example error_spread -- PRESET
//! THETA GRID [TRIALS]` (defaults cart_pole 0.01 9 4000).

use voi::linalg::{sym_eig, Matrix};
use voi_solvers::{dp, SolveOptions};

/// xorshift64 and Box–Muller: a dependency-free normal stream.
struct Normal(u64);
impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        (-2.0 * self.uniform().ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("cart_pole", |s| s.as_str());
    let num = |i: usize, default: f64| -> f64 {
        args.get(i)
            .map(|s| s.parse().expect("arguments: PRESET THETA GRID [TRIALS]"))
            .unwrap_or(default)
    };
    let (theta, grid, trials) = (num(1, 0.01), num(2, 9.0) as usize, num(3, 4000.0) as usize);
    let ncs = voi::NcsProblem::new(&voi::preset(name).expect("a preset name")).unwrap();
    let tp = &ncs.trigger;
    let opts = SolveOptions::on_grid(grid).unwrap();
    let prep = dp::prepare(tp, theta, &opts).unwrap();
    let (n, d, stages) = (tp.n(), prep.dim(), tp.stages());
    let (s, s_inv, a) = (&prep.whitening.s, &prep.whitening.s_inv, tp.a());
    let mut rng = Normal(0x9e3779b97f4a7c15);
    let mut sumsq = vec![vec![0.0f64; d]; stages];
    let mut cov = Matrix::zeros(d, d);
    let mut samples: Vec<Vec<f64>> = vec![Vec::with_capacity(trials * stages); d];
    let mut sends = 0usize;
    let (mut eta, mut next, mut z, mut xi) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; d], vec![0.0; d]);
    for _ in 0..trials {
        eta.iter_mut().for_each(|x| *x = 0.0);
        for k in 0..stages {
            let m = tp.m(k);
            let q: f64 = (0..n)
                .map(|i| (0..n).map(|j| eta[i] * m[(i, j)] * eta[j]).sum::<f64>())
                .sum();
            let send = q > theta;
            sends += usize::from(send);
            z.iter_mut().for_each(|x| *x = rng.next());
            for i in 0..n {
                let kept: f64 = if send {
                    0.0
                } else {
                    (0..n).map(|j| a[(i, j)] * eta[j]).sum()
                };
                next[i] = kept + (0..d).map(|j| s[(i, j)] * z[j]).sum::<f64>();
            }
            std::mem::swap(&mut eta, &mut next);
            for i in 0..d {
                xi[i] = (0..n).map(|j| s_inv[(i, j)] * eta[j]).sum();
                sumsq[k][i] += xi[i] * xi[i];
                samples[i].push(xi[i].abs());
            }
            for i in 0..d {
                for j in 0..d {
                    cov[(i, j)] += xi[i] * xi[j];
                }
            }
        }
    }
    let count = (trials * stages) as f64;
    println!(
        "{name}, theta = {theta}: VoIP sends at rate {:.4} ({trials} trials of {stages} stages); \
         grid {grid}, boxes of stage {}",
        sends as f64 / count,
        stages / 2
    );
    println!("axis | box half-width | VoIP error: largest sd over k | 1e-2 | 1e-4 | 1e-5 quantile of |xi| | max");
    for (i, sam) in samples.iter_mut().enumerate() {
        let sd = (0..stages)
            .map(|k| (sumsq[k][i] / trials as f64).sqrt())
            .fold(0.0, f64::max);
        sam.sort_by(|x, y| x.total_cmp(y));
        let q = |p: f64| sam[((1.0 - p) * sam.len() as f64) as usize];
        println!(
            "{i} | {:.2} | {sd:.2} | {:.2} | {:.2} | {:.2} | {:.2}",
            prep.grid(stages / 2).grid.half[i],
            q(1e-2),
            q(1e-4),
            q(1e-5),
            sam[sam.len() - 1]
        );
    }
    let m0 = prep.m(0);
    let band: Vec<String> = (0..d)
        .map(|i| {
            let l = m0[i * d + i];
            if l > 1e-12 * (0..d).map(|j| m0[j * d + j]).fold(0.0, f64::max) {
                format!("{:.2}", (theta / l).sqrt())
            } else {
                "unbounded".into()
            }
        })
        .collect();
    println!(
        "the band xi'M_0 xi <= theta along each axis (half-width): {}",
        band.join(", ")
    );
    let cov = cov * (1.0 / count);
    println!("correlation of the axes (pooled over stages):");
    for i in 0..d {
        let row: Vec<String> = (0..d)
            .map(|j| format!("{:+.3}", cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt()))
            .collect();
        println!("  {}", row.join(" "));
    }
    let (vals, _) = sym_eig("covariance", &cov).unwrap();
    let sds: Vec<String> = vals
        .iter()
        .map(|v| format!("{:.2}", v.max(0.0).sqrt()))
        .collect();
    println!("principal standard deviations (pooled): {}", sds.join(", "));
}
