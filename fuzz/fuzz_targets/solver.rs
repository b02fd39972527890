//! The solver entry point on small random triggering problems, with and
//! without acknowledged packet loss: the solve, the exact evaluation and
//! the age-only DP either succeed with finite, consistent numbers or
//! return an error; nothing panics or hangs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use voi::problem::TriggerSpec;
use voi_solvers::{age, dp, SolveParams};

/// A number in [lo, hi] from two bytes.
fn take(data: &mut &[u8], lo: f64, hi: f64) -> f64 {
    let (a, b) = match data {
        [a, b, rest @ ..] => {
            let v = (*a, *b);
            *data = rest;
            v
        }
        _ => (0, 0),
    };
    lo + (hi - lo) * f64::from(u16::from_le_bytes([a, b])) / 65535.0
}

fuzz_target!(|bytes: &[u8]| {
    let mut data = bytes;
    let n = 1 + (take(&mut data, 0.0, 1.99) as usize);
    let mat = |d: &mut &[u8], lo: f64, hi: f64| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| (0..n).map(|_| take(d, lo, hi)).collect())
            .collect()
    };
    let a = mat(&mut data, -2.0, 2.0);
    // W and M as L L' + small diagonal (valid, possibly ill-conditioned).
    let spd = |d: &mut &[u8], eps: f64| -> Vec<Vec<f64>> {
        let l = mat(d, -2.0, 2.0);
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        (0..n).map(|k| l[i][k] * l[j][k]).sum::<f64>()
                            + if i == j { eps } else { 0.0 }
                    })
                    .collect()
            })
            .collect()
    };
    let w = spd(&mut data, 1e-3);
    let m = spd(&mut data, 1e-3);
    let stages = 1 + take(&mut data, 0.0, 7.99) as i64;
    let theta = take(&mut data, -1.0, 20.0);
    let grid = 9 + 2 * (take(&mut data, 0.0, 8.99) as usize);
    let margin = take(&mut data, 0.5, 6.0);
    // Acknowledged loss: half the inputs lossless, the others up to 0.95.
    let loss = (take(&mut data, -0.95, 0.95)).max(0.0);
    let Ok(tp) = (TriggerSpec {
        a,
        w,
        m,
        stages,
        eta0_cov: None,
    })
    .check()
    .and_then(|t| t.with_loss(loss)) else {
        return;
    };
    let Ok(opts) = SolveParams {
        grid,
        margin,
        max_memory: 64 << 20,
        cancel: None,
        ..SolveParams::default()
    }
    .check() else {
        return;
    };
    if let Ok(sol) = dp::solve(&tp, theta, &opts) {
        assert!(sol.expected_cost.is_finite(), "non-finite optimal cost");
        if let Ok(ev) = sol.evaluate(&opts) {
            assert!(ev.cost.is_finite() && ev.sends.is_finite() && ev.mse_part.is_finite());
        }
    }
    if let Ok((ev, _)) = age::age_optimal(&tp, theta) {
        assert!(ev.cost.is_finite());
    }
});
